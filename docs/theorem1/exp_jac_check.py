"""Does the finite-difference DP^c predict what iterating P^c does to a sideways shift of the person?
(issue 9: the Jacobian reports a real lateral multiplier 1.145 where the iteration contracts at 0.92)

usage: python docs/theorem1/exp_jac_check.py SCENARIO_FILE WARMUP EPS DY K"""
import sys
import numpy as np
from runtime import poincare as pc

scen, warm, eps, dy, K = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
rm, x0, rep = pc.complex_setup(scen, 1.0, warm, lambda *a: None)
x0 = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
ch = rm.chart(x0)
P0, D = pc.jacobian(rm, ch, np.zeros(ch.dim), eps)
w, V = np.linalg.eig(D)
o = np.argsort(-np.abs(w))
print("leading multipliers of DP at the warm-up state:", [f"{abs(w[i]):.4f}{'' if abs(w[i].imag) < 1e-12 else f' ({np.degrees(np.angle(w[i])):+.0f} deg)'}" for i in o[:6]])
print("|P(x0) - x0| (chart):", np.abs(P0).max())
human = rm.agent
iy = rm.plants[human].model.coordinate_index("y")
xs = rm.split(x0)
xp = {k: v.copy() for k, v in xs.items()}
xp[human][iy] += dy
xa, xb = x0.copy(), rm.join(xp)
v = ch.coords(xb) / dy
print("chart direction of the shift, |v| =", np.linalg.norm(v))
pred = v.copy()
for k in range(1, K + 1):
    ya, _ = rm(xa)
    yb, _ = rm(xb)
    xa, xb = rm.reduce(ya, xa), rm.reduce(yb, xa)
    d = (ch.coords(xb) - ch.coords(xa)) / dy
    pred = D @ pred
    oa, ob = pc.observables(rm, xa), pc.observables(rm, xb)
    print(f"stride {k:2d}: |iterated| {np.linalg.norm(d):9.4f}  |D^k v| {np.linalg.norm(pred):9.4f}  "
          f"cos {d @ pred / (np.linalg.norm(d) * np.linalg.norm(pred) + 1e-300):+.3f}  "
          f"d_rel_y/dy {(ob['relative_y'] - oa['relative_y']) / dy:+.4f}", flush=True)
