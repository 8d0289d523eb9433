import sys, numpy as np
from runtime import poincare as pc
fg = float(sys.argv[1])
rm, x0, rep = pc.complex_setup("leashed_matched_lift", 0.1, 40, lambda *a: None, True, None, start_gap=-0.27, follow_gain=fg)
print("discrete", [(n, len(o.state())) for n, o, _ in rm.discrete], "extra at x0", rm.split(x0)["_extra"])
x = x0
for k in range(12):
    x1, T = rm(x)
    r = np.abs(rm.reduce(x1, x) - x)
    names = pc.state_names(rm)
    i = int(np.argmax(r))
    o = pc.observables(rm, x1)
    print(f"{k} T {T:.5f} |P-x| {r.max():.3e} at {names[i]}  r {o['r']:.4f} theta {o['theta']:+.4f} extra {np.round(rm.split(x1)['_extra'], 5)}", flush=True)
    x = rm.reduce(x1, x)
