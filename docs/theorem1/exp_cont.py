"""The same LM at kappa, with the stride synchronisation's phase error made continuous in the state:
phi_d from the dog's own phase at the same sample instant as the person's (instead of the designed
entry phase of the domain)."""
import sys, json, time, numpy as np
from runtime import poincare as pc
from runtime import sync as syncmod

def call(self, domains, x):
    dd = domains[self.dog]
    if dd == self._last:
        return
    self._last = dd
    if dd not in self._buf:
        return
    dh = domains[self.human]
    tau = float(self.hh.evaluate(dh, x[self.human])["tau"][0])
    phi_h = (self.human_index[dh] + min(max(tau, 0.0), 1.0)) / self.n_h
    tau_d = float(self.hd.evaluate(dd, x[self.dog])["tau"][0])
    g = self.hd.gait; j = g.domain_names().index(dd)
    phi_d = self.phase_d[dd] + tau_d * g.domains[j].duration / g.period
    e = (self.p.ratio * phi_h - phi_d - self.p.offset + 0.5) % 1.0 - 0.5
    self.errors.append(float(e))
    self.s_i = float(np.clip(self.s_i - self.p.gain_i * e, self.p.s_lo, self.p.s_hi))
    self._apply(dd, float(np.clip(self.s_i - self.p.gain * e, self.p.s_lo, self.p.s_hi)))
syncmod.StrideSync.__call__ = call

kappa = float(sys.argv[1]); steps = int(sys.argv[2]); tag = sys.argv[3]; warm = float(sys.argv[4]) if len(sys.argv) > 4 else 20
t0 = time.time()
rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, warm, lambda *a: None, True, None, start_gap=-0.27)
print("drift", rep["relative_phase_drift_per_human_stride"], pc.observables(rm, x0), flush=True)
import os
start = os.environ.get("START")
if start:
    x = np.load(start + "_x.npy"); rm.grid_offset = json.load(open(start + ".json"))["grid_offset"]
else:
    x = pc.auto_grid_offset(rm, x0, log=print)
out = pc.solve_lm(rm, x, steps=steps, log=lambda *a: print(*a, flush=True))
phys = pc.physical_reading(rm, out["chart"], out["jacobian"], count=8)
print(f"kappa {kappa}: residual {out['residual']:.2e} state {out['state_residual']:.2e} rho {out['spectral_radius']:.4f} wall {time.time()-t0:.0f}")
for p in phys:
    print("   ", round(p["abs"], 4), np.round(p["multiplier"], 4), {k: round(v, 3) for k, v in p["d_observables"].items() if abs(v) > 1e-3})
json.dump({"kappa": kappa, "residual": out["residual"], "state_residual": out["state_residual"], "spectral_radius": out["spectral_radius"],
           "multipliers": [[z.real, z.imag] for z in out["multipliers"]], "history": out["history"], "physical": phys,
           "grid_offset": rm.grid_offset, "observables": pc.observables(rm, out["x"])}, open(f"out/cont_{tag}.json", "w"), indent=1, default=float)
np.save(f"out/cont_{tag}_x.npy", out["x"])
