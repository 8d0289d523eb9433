import sys, numpy as np
from runtime.scenario import build, load_scenario
for Fy in [0.0, 1.0, -1.0]:
    sc = load_scenario("human"); sp = sc.agents["human"]
    sp.gait = "human_walk_matched_lift"; sp.perturb_q = {}; sp.perturb_dq = {}
    b = build(sc); b.simulator.opt.progress = False
    b.simulator.controller.F = np.array([0.0, Fy, 0.0])
    log = b.simulator.run(b.initial, 16.0)
    p = b.plants["human"]; X = log.agents["human"].x
    iy, iyaw = p.model.coordinate_index("y"), p.model.coordinate_index("yaw")
    t = log.t; ok = ~np.isnan(t)
    out = []
    for T in [2, 4, 6, 8, 10, 12, 14, 15.9]:
        m = ok & (t > T - 1.2) & (t <= T)
        out.append(f"t{T:4.1f}: y {X[m, iy].mean():+.3f} yaw {X[m, iyaw].mean():+.4f}")
    print(f"Fy {Fy:+.1f} N  {log.status} {log.reason[:60]}\n   " + "\n   ".join(out), flush=True)
