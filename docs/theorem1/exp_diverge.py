"""From the LM's best point: iterate P^c (the actual closed loop, one human stride per map) and
record the pair coordinates: does the lateral offset grow like the Jacobian's multiplier says?"""
import sys, json, numpy as np
patched = sys.argv[3] == "cont" if len(sys.argv) > 3 else False
if patched:
    exec(open("out/exp_cont.py").read().split("kappa = float(sys.argv[1])")[0])
from runtime import poincare as pc
kappa = float(sys.argv[1]); start = sys.argv[2]
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, 20, lambda *a: None, True, None, start_gap=-0.27)
rm.grid_offset = json.load(open(start + ".json"))["grid_offset"]
x = np.load(start + "_x.npy"); ref = pc.observables(rm, x)
for k in range(60):
    try:
        x1, T = rm(x)
    except RuntimeError as exc:
        print("stopped", k, exc); break
    x = rm.reduce(x1, x)
    o = pc.observables(rm, x)
    if k % 3 == 0 or k < 6:
        print(f"{k+1:3d} T {T:.5f} d_rel_y {o['relative_y']-ref['relative_y']:+.3e} d_theta {o['theta']-ref['theta']:+.3e} "
              f"d_r {o['r']-ref['r']:+.3e} d_yaw_h {o['human_yaw']-ref['human_yaw']:+.3e} d_dog_tau {o['dog_tau']-ref['dog_tau']:+.3e}", flush=True)
