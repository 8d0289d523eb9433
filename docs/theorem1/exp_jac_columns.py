"""Which chart coordinates make the finite-difference DP^c wrong: each column at two steps
(eps and eps / 10); a smooth map gives the same column (issue 9).

usage: python docs/theorem1/exp_jac_columns.py SCENARIO_FILE WARMUP EPS"""
import sys
import numpy as np
from runtime import poincare as pc

scen, warm, eps = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rm, x0, rep = pc.complex_setup(scen, 1.0, warm, lambda *a: None)
x0 = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
ch = rm.chart(x0)
_, D1 = pc.jacobian(rm, ch, np.zeros(ch.dim), eps)
_, D2 = pc.jacobian(rm, ch, np.zeros(ch.dim), eps / 10)
n1, n2 = np.linalg.norm(D1, axis=0), np.linalg.norm(D2, axis=0)
dd = np.linalg.norm(D1 - D2, axis=0)
for i in np.argsort(-np.maximum(n1, n2))[:14]:
    e = np.zeros(ch.dim); e[i] = 1.0
    name = ", ".join(f"{k} {v:+.2f}" for k, v in pc.named_vector(rm, ch, e, terms=2).items())
    print(f"col {i:2d} |D(eps)| {n1[i]:9.3f} |D(eps/10)| {n2[i]:9.3f} |diff| {dd[i]:9.3f}  ({name})")
for D, tag in ((D1, "eps"), (D2, "eps/10")):
    w = np.linalg.eigvals(D)
    print(tag, "leading |multipliers|", np.round(np.sort(np.abs(w))[::-1][:5], 4))
# the same without the columns whose two steps disagree by more than 10 % (those coordinates held)
bad = dd > 0.1 * np.maximum(np.maximum(n1, n2), 1e-3)
print("columns disagreeing > 10 %:", int(bad.sum()), "of", ch.dim)
