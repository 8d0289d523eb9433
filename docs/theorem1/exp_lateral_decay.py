"""The lateral mode's contraction at the pair's settled orbit, by simulation alone (issue 9): from the
state at the end of a long warm-up, P^c iterated N times without Jacobians twice, unperturbed and with
the person moved DY metres sideways (a relative translation: only the leash sees it); the difference
of the two, per stride, in theta and the relative y, and its per-stride multiplier(s) (AR(2) fit).

usage: python docs/theorem1/exp_lateral_decay.py SCENARIO_FILE WARMUP N DY[,DY...] TAG"""
import json, sys
import numpy as np
from runtime import poincare as pc

scen, warm, N, tag = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[5]
dys = [float(v) for v in sys.argv[4].split(",")]  # several shifts: one unperturbed run for all
rm, x0, rep = pc.complex_setup(scen, 1.0, warm, lambda *a: None)
x0 = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
human = rm.agent
iy = rm.plants[human].model.coordinate_index("y")


def run(x):
    obs, stat = [pc.observables(rm, x)], "ok"
    for _ in range(N):
        try:
            x1, _ = rm(x)
        except RuntimeError as exc:
            stat = str(exc)[:200]
            break
        x = rm.reduce(x1, x)
        obs.append(pc.observables(rm, x))
    return obs, stat


xs = rm.split(x0)
base, s0 = run(x0)
out = {"scenario": scen, "warmup": warm, "base_status": s0, "r": base[-1]["r"], "human_yaw": base[-1]["human_yaw"],
       "base_theta_first_last": [base[0]["theta"], base[-1]["theta"]],
       "base_rel_y_first_last": [base[0]["relative_y"], base[-1]["relative_y"]],
       "base_step_theta": [round(float(base[k + 1]["theta"] - base[k]["theta"]), 7) for k in range(len(base) - 1)]}


def ar2(s):
    if len(s) < 8:
        return None
    A = np.column_stack([s[1:-1], s[:-2]])
    (a1, a2), *_ = np.linalg.lstsq(A, s[2:], rcond=None)
    z = np.roots([1.0, -a1, -a2])
    return [f"{abs(v):.4f}" + (f" at {np.degrees(np.angle(v)):+.1f} deg" if abs(v.imag) > 1e-12 else "") for v in z]


for dy in dys:
    xp = {k: v.copy() for k, v in xs.items()}
    xp[human][iy] += dy
    pert, s1 = run(rm.join(xp))
    n = min(len(base), len(pert))
    d_th = np.array([pert[k]["theta"] - base[k]["theta"] for k in range(n)])
    d_y = np.array([pert[k]["relative_y"] - base[k]["relative_y"] for k in range(n)])
    out[f"dy={dy:g}"] = {"status": s1, "strides": n - 1, "d_theta_over_dy": [round(float(v / dy), 4) for v in d_th],
                         "d_rel_y_over_dy": [round(float(v / dy), 4) for v in d_y],
                         "ar2_d_theta": ar2(d_th), "ar2_d_rel_y": ar2(d_y)}
print(json.dumps(out, indent=1))
json.dump(out, open(f"out/decay_{tag}.json", "w"), indent=1)
