"""kappa 0.1 with the follow reflex (follow_gain 0.002): LM on P^c from the 40 s warm-up, then P^c
iterated 40 times from the best point (simulation only): does the lateral offset grow as the
Jacobian's 1.020 says?"""
import json, numpy as np
from runtime import poincare as pc
rm, x0, rep = pc.complex_setup("leashed_matched_lift", 0.1, 40, lambda *a: None, True, None, start_gap=-0.27, follow_gain=0.002)
x = pc.auto_grid_offset(rm, x0, log=print)
res = pc.solve_lm(rm, x, steps=4, log=lambda *a: print(*a, flush=True))
lat = [p for p in pc.physical_reading(rm, res["chart"], res["jacobian"]) if abs(p["multiplier"][1]) < 1e-12]
print("residual", res["residual"], "rho", res["spectral_radius"], "real multipliers", [round(p["abs"], 4) for p in lat], flush=True)
np.save("out/follow_lm_x.npy", res["x"]); json.dump({"grid_offset": rm.grid_offset}, open("out/follow_lm.json", "w"))
x, ref = res["x"], pc.observables(rm, res["x"])
for k in range(40):
    x1, T = rm(x); x = rm.reduce(x1, x); o = pc.observables(rm, x)
    if k % 3 == 0:
        print(f"{k+1:3d} T {T:.5f} d_rel_y {o['relative_y']-ref['relative_y']:+.3e} d_theta {o['theta']-ref['theta']:+.3e} "
              f"d_r {o['r']-ref['r']:+.3e} d_dog_tau {o['dog_tau']-ref['dog_tau']:+.3e}", flush=True)
