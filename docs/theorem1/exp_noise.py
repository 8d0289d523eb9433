import sys, json, numpy as np
from runtime import poincare as pc
kappa=float(sys.argv[1]); tag=sys.argv[2]; qp = sys.argv[3] == "qp"
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, 20, lambda *a: None, qp, None, start_gap=-0.27)
d = json.load(open(f"out/lm_{tag}.json")); rm.grid_offset = d["grid_offset"]
x = np.load(f"out/lm_{tag}_x.npy")
ch = rm.chart(x)
rng = np.random.default_rng(0)
for name, v in [("random", rng.standard_normal(ch.dim)), ("coord0", np.eye(ch.dim)[0]), ("last-vel", np.eye(ch.dim)[ch.dim - 6])]:
    v = v / np.linalg.norm(v)
    for h in [1e-6, 1e-5, 1e-4]:
        ts = h * np.arange(-4, 5)
        Es = np.array([ch.coords(rm(ch.point(t * v))[0]) for t in ts])
        A = np.vstack([np.ones_like(ts), ts, ts ** 2]).T
        coef, *_ = np.linalg.lstsq(A, Es, rcond=None)
        dev = Es - A @ coef
        print(f"{'qp' if qp else 'noqp'} {name:8s} h {h:.0e}: max deviation from a quadratic fit {np.abs(dev).max():.2e}; "
              f"slope norm {np.linalg.norm(coef[1]):.3e}", flush=True)
