"""The slow lateral mode in simulation (issue 9): leashed_matched_lift with the follow reflex and the
stride-scale lateral action (runtime/lateral.py), per same-foot human touchdown the leash angle and
the relative y; the per-stride multipliers of the slow mode from an AR(2) fit of the stride-mean theta.

usage: python docs/theorem1/exp_slow_lateral.py DURATION TAG [key=value ...]   ([leash] keys, and
       y0=M: the person started M metres to the side, to excite the mode)"""
import json, sys, time
import numpy as np
from runtime.scenario import build, load_scenario

T, tag = float(sys.argv[1]), sys.argv[2]
kv = dict(a.split("=") for a in sys.argv[3:])
sc = load_scenario("leashed_matched_lift")
sc.leash.follow_gain = 0.005
y0 = float(kv.pop("y0", 0.0))
SKIP = float(kv.pop("skip", 20.0))  # s of the start left out of the fits
for k, v in kv.items():
    if k.startswith("sync_"):
        setattr(sc.leash.sync, {"sync_scale_max": "s_hi", "sync_gain": "gain", "sync_gain_i": "gain_i"}[k], float(v))
    else:
        assert hasattr(sc.leash, k), k
        setattr(sc.leash, k, float(v))
if y0:
    sc.agents["human"].q0 = {**sc.agents["human"].q0, "y": y0}
b = build(sc); b.simulator.opt.progress = False
t0 = time.time()
log = b.simulator.run(b.initial, T)
ph, pd = b.plants["human"], b.plants["dog"]
t, th = log.t, log.channels["leash/theta"].ravel()
iyh, iyd, iyaw = ph.model.coordinate_index("y"), pd.model.coordinate_index("y"), ph.model.coordinate_index("yaw")
tds = [e for e in log.events if e["agent"] == "human" and e["kind"] == "touchdown"]
rows = []
for e in tds:
    k = int(np.searchsorted(t, e["time"]))
    if k >= len(t) or not np.isfinite(t[k]):
        break
    rows.append((e["time"], e["edge"], th[k], log.agents["human"].x[k, iyh] - log.agents["dog"].x[k, iyd],
                 log.agents["human"].x[k, iyaw]))
edge = rows[0][1] if rows else None
same = [r for r in rows if r[1] == edge]
# stride mean of theta: the mean of the two touchdowns of one stride
thb = np.array([0.5 * (rows[i][2] + rows[i + 1][2]) for i in range(0, len(rows) - 1, 2)])
dy = np.array([r[3] for r in same])
out = {"keys": {**kv, "y0": y0}, "status": log.status, "reason": log.reason, "wall": time.time() - t0,
       "t_end": float(np.nanmax(t)), "strides": len(same)}


def ar2(s):
    """Per-stride multipliers of s_{k+1} = a1 s_k + a2 s_{k-1} + b (least squares)."""
    if len(s) < 12:
        return None
    A = np.column_stack([s[1:-1], s[:-2], np.ones(len(s) - 2)])
    (a1, a2, _), *_ = np.linalg.lstsq(A, s[2:], rcond=None)
    z = np.roots([1.0, -a1, -a2])
    return [f"{abs(v):.4f}" + (f" at {np.degrees(np.angle(v)):+.1f} deg" if abs(v.imag) > 1e-12 else "") for v in z]


skip = int(SKIP / 1.2)  # the start's transient
out["ar2_theta_bar"] = ar2(thb[skip:])
out["ar2_rel_y"] = ar2(dy[skip:])
out["ar2_theta_bar_second_half"] = ar2(thb[len(thb) // 2:])
out["theta_bar_every_5_strides"] = [round(float(v), 5) for v in thb[::5]]
out["rel_y_every_5_strides"] = [round(float(v), 4) for v in dy[::5]]
out["theta_bar_range_last_half"] = [float(thb[len(thb) // 2:].min()), float(thb[len(thb) // 2:].max())] if len(thb) else None
print(json.dumps(out, indent=1))
np.save(f"out/slow_{tag}.npy", np.array(rows, dtype=object), allow_pickle=True)
json.dump(out, open(f"out/slow_{tag}.json", "w"), indent=1)
