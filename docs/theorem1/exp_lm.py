import sys, json, time, numpy as np
from runtime import poincare as pc
kappa = float(sys.argv[1]); warm = float(sys.argv[2]); gap = float(sys.argv[3]); steps = int(sys.argv[4]); tag = sys.argv[5]
t0 = time.time()
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, warm, print, True, None, start_gap=gap)
print("setup", time.time() - t0, rep["dog_domain_at_section"], rep["relative_phase_drift_per_human_stride"], pc.pair_coordinates(rm, x0), flush=True)
t1 = time.time(); x1, T = rm(x0); print("one map", time.time() - t1, "T", T, "dim", rm.chart(x0).dim, flush=True)
x = pc.auto_grid_offset(rm, x0, log=print)
out = pc.solve_lm(rm, x, steps=steps, log=lambda *a: print(*a, flush=True))
print("residual", out["residual"], "state", out["state_residual"], "rho", out["spectral_radius"])
print("mult", [f"{abs(z):.4f}" for z in out["multipliers"][:8]])
js = {"kappa": kappa, "report": rep, "residual": out["residual"], "state_residual": out["state_residual"],
      "multipliers": [[z.real, z.imag] for z in out["multipliers"]], "history": out["history"], "grid_offset": rm.grid_offset,
      "eig": pc.eigen_directions(rm, out["chart"], out["jacobian"], count=6)}
json.dump(js, open(f"out/lm_{tag}.json", "w"), indent=1, default=float)
np.save(f"out/lm_{tag}_x.npy", out["x"])
print("wall", time.time() - t0)
