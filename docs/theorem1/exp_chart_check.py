"""The complex chart's consistency (issue 9): M = d(coords o point) at the chart's centre should be
the identity; it is not (coords() shifts the pair to the person's stance foot, point() does not), so
the finite-difference D = d(coords o P o point) is not DP^c in one coordinate system.  Here: M, the
eigenvalues of D and of M^-1 D, and which one predicts the iterated response to a sideways shift
of the person.

usage: python docs/theorem1/exp_chart_check.py SCENARIO_FILE WARMUP EPS DY K"""
import sys
import numpy as np
from runtime import poincare as pc

scen, warm, eps, dy, K = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
rm, x0, rep = pc.complex_setup(scen, 1.0, warm, lambda *a: None)
x0 = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
ch = rm.chart(x0)
M = np.zeros((ch.dim, ch.dim))
for i in range(ch.dim):
    e = np.zeros(ch.dim); e[i] = eps
    M[:, i] = (ch.coords(ch.point(e)) - ch.coords(ch.point(-e))) / (2 * eps)
print("max |M - I|:", np.abs(M - np.eye(ch.dim)).max(), " rank of M - I (sv > 1e-6):",
      int((np.linalg.svd(M - np.eye(ch.dim), compute_uv=False) > 1e-6).sum()))
_, D = pc.jacobian(rm, ch, np.zeros(ch.dim), eps)
A = np.linalg.solve(M, D)


def lead(B):
    w = np.linalg.eigvals(B)
    w = w[np.argsort(-np.abs(w))]
    return [f"{abs(v):.4f}" + ("" if abs(v.imag) < 1e-12 else f" ({np.degrees(np.angle(v)):+.0f} deg)") for v in w[:6]]


print("eig D      :", lead(D))
print("eig M^-1 D :", lead(A))
human = rm.agent
iy = rm.plants[human].model.coordinate_index("y")
xs = rm.split(x0)
xp = {k: v.copy() for k, v in xs.items()}
xp[human][iy] += dy
xa, xb = x0.copy(), rm.join(xp)
v = np.linalg.solve(M, ch.coords(xb) / dy)  # the shift in the chart's own coordinates (point's)
pD, pA = ch.coords(xb) / dy, v.copy()
for k in range(1, K + 1):
    ya, _ = rm(xa)
    yb, _ = rm(xb)
    xa, xb = rm.reduce(ya, xa), rm.reduce(yb, xa)
    d = (ch.coords(xb) - ch.coords(xa)) / dy
    pD = D @ pD
    qA = D @ pA  # coords of P^k: D (M^-1 D)^(k-1) M^-1 v
    pA = A @ pA
    cos = lambda a, b: a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-300)
    print(f"stride {k:2d}: |iterated| {np.linalg.norm(d):8.4f}  |D^k v| {np.linalg.norm(pD):9.4f} (cos {cos(d, pD):+.3f})"
          f"  |D (M^-1 D)^(k-1) M^-1 v| {np.linalg.norm(qA):8.4f} (cos {cos(d, qA):+.3f})", flush=True)
