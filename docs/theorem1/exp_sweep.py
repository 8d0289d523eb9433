import sys, json, time, numpy as np
from runtime import poincare as pc
gap = float(sys.argv[1]); steps = int(sys.argv[2]); kappas = [float(k) for k in sys.argv[3:]]
for kappa in kappas:
    t0 = time.time()
    rm, x0, rep = pc.complex_setup("leashed_matched_lift", kappa, 20, lambda *a: None, True, None, start_gap=gap)
    x = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
    out = pc.solve_lm(rm, x, steps=steps, log=lambda *a: print(f"k={kappa}", *a, flush=True))
    phys = pc.physical_reading(rm, out["chart"], out["jacobian"])
    js = {"kappa": kappa, "report": rep, "residual": out["residual"], "state_residual": out["state_residual"],
          "spectral_radius": out["spectral_radius"], "period": out["period"],
          "multipliers": [[z.real, z.imag] for z in out["multipliers"]], "history": out["history"],
          "grid_offset": rm.grid_offset, "physical": phys, "observables": pc.observables(rm, out["x"])}
    json.dump(js, open(f"out/sweep_k{kappa}.json", "w"), indent=1, default=float)
    np.save(f"out/sweep_k{kappa}_x.npy", out["x"])
    print(f"kappa {kappa}: residual {out['residual']:.2e} state {out['state_residual']:.2e} rho {out['spectral_radius']:.4f} "
          f"mult {[round(abs(z), 4) for z in out['multipliers'][:6]]} wall {time.time() - t0:.0f}", flush=True)
    for p in phys[:4]:
        print("   ", round(p["abs"], 4), np.round(p["multiplier"], 4), {k: round(v, 3) for k, v in p["d_observables"].items()}, flush=True)
