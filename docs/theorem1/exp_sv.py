import sys, json, numpy as np
exec(open("out/exp_cont.py").read().split("kappa = float(sys.argv[1])")[0])  # the patch
from runtime import poincare as pc
kappa = float(sys.argv[1]); tag = sys.argv[2]
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, 20, lambda *a: None, True, None, start_gap=-0.27)
d = json.load(open(f"out/cont_{tag}.json")); rm.grid_offset = d["grid_offset"]
x = np.load(f"out/cont_{tag}_x.npy"); ch = rm.chart(x)
P0, D = pc.jacobian(rm, ch, np.zeros(ch.dim), 1e-6)
U, S, Vt = np.linalg.svd(D - np.eye(ch.dim))
h = 1e-6
def obs(v):
    o1 = pc.observables(rm, ch.point(h * v)); o0 = pc.observables(rm, ch.point(-h * v))
    return {k: round((o1[k] - o0[k]) / (2 * h), 4) for k in o1 if abs(o1[k] - o0[k]) / (2 * h) > 1e-3}
for j in range(1, 4):
    v = Vt[-j]; print("sv", S[-j], obs(v), "E along u:", float(U[:, -j] @ P0))
    print("     ", pc.named_vector(rm, ch, v, 6))
w, V = np.linalg.eig(D)
for i in np.argsort(-np.abs(w))[:12]:
    v = V[:, i]; v = (v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))).real; v /= np.linalg.norm(v)
    print(f"eig {abs(w[i]):.4f} {w[i]:.4f}", obs(v))
# the extra (sync) coordinates' share in the eigenvectors
ne = rm.n_extra
print("extra dims", ne, "names", pc.state_names(rm)[-ne:])
