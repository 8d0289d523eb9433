import sys, json, numpy as np
from runtime import poincare as pc
kappa=float(sys.argv[1]); tag=sys.argv[2]
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, 20, lambda *a: None, True, None, start_gap=-0.27)
d = json.load(open(f"out/lm_{tag}.json")); rm.grid_offset = d["grid_offset"]
x = np.load(f"out/lm_{tag}_x.npy")
ch = rm.chart(x)
P0, D = pc.jacobian(rm, ch, np.zeros(ch.dim), 1e-6)
U, S, Vt = np.linalg.svd(D - np.eye(ch.dim))
v = Vt[-1]
print("smallest sv", S[-3:], "direction", pc.named_vector(rm, ch, v))
ss = []
for t in np.linspace(-2e-3, 2e-3, 41):
    xt = ch.point(t * v); x1, T = rm(xt)
    E = rm.chart(xt).coords(x1)
    ss.append((t, float(U[:, -1] @ E), float(np.linalg.norm(E, np.inf)), T, rm.sync.errors[-6:] if rm.sync else None))
for t, a, r, T, errs in ss:
    print(f"{t:+.4e}  u_min.E {a:+.4e}  |E| {r:.3e}  T {T:.7f}  sync e {np.round(errs, 5) if errs else ''}")
