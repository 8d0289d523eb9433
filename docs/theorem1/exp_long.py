"""Long leashed run: per human touchdown, the relative state of the pair."""
import sys, json, time
import numpy as np
from runtime.scenario import build, load_scenario
from runtime.poincare import relative_phase

kappa = float(sys.argv[1]); T = float(sys.argv[2]); tag = sys.argv[3]
sync = (sys.argv[4] != "off") if len(sys.argv) > 4 else None
sc = load_scenario("leashed_matched_lift")
sc.leash.kappa_scale = kappa
import os
if os.environ.get("GAP"): sc.agents["human"].q0 = {**sc.agents["human"].q0, "x": sc.agents["human"].q0.get("x", 0.0) - float(os.environ["GAP"])}
if sync is not None:
    sc.leash.sync.enabled = sync
import os
if os.environ.get("FOLLOW"): sc.leash.follow_gain = float(os.environ["FOLLOW"])
if sc.safety is not None:
    sc.safety.obstacles = []
b = build(sc); b.simulator.opt.progress = False
t0 = time.time()
log = b.simulator.run(b.initial, T)
print("status", log.status, log.reason, "wall", time.time() - t0, flush=True)
ev = log.events
hum, dog = "human", "dog"
ph = b.plants[hum]; pd = b.plants[dog]
dog_edge = pd.graph.edges[-1].name
t = log.t
rows = []
for e in ev:
    if e["agent"] != hum or not e.get("impact", True):
        continue
    if e["edge"] not in [g.name for g in ph.graph.edges if g.impact]:
        continue
    k = int(np.searchsorted(t, e["time"]))
    if k >= len(t): break
    xh = log.agents[hum].x[k]; xd = log.agents[dog].x[k]
    ci = lambda p, n: p.model.coordinate_index(n)
    rows.append(dict(t=float(e["time"]), edge=e["edge"],
        r=float(log.channels["leash/r"][k].ravel()[0]), theta=float(log.channels["leash/theta"][k].ravel()[0]),
        dx=float(xh[ci(ph, "x")] - xd[ci(pd, "x")]), dy=float(xh[ci(ph, "y")] - xd[ci(pd, "y")]),
        yaw_h=float(xh[ci(ph, "yaw")]), yaw_d=float(xd[ci(pd, "yaw")]),
        F=np.asarray(log.F[k]).tolist()))
for edge in sorted({r["edge"] for r in rows}):
    rel = relative_phase(ev, dog, hum, edge, dog_edge)
    for r in rows:
        if r["edge"] == edge:
            m = np.flatnonzero(np.abs(rel[:, 0] - r["t"]) < 1e-9) if len(rel) else []
            r["dog_phase"] = float(rel[m[0], 1]) if len(m) else None
json.dump({"kappa": kappa, "status": log.status, "reason": log.reason, "rows": rows,
           "channels": list(log.channels)}, open(f"out/long_{tag}.json", "w"))
rr = [r for r in rows if r["edge"] == rows[-1]["edge"]]
for r in rr[::max(1, len(rr)//25)] + rr[-3:]:
    print(f"{r['t']:8.3f} r {r['r']:.4f} th {r['theta']*1e3:+7.2f}mrad dx {r['dx']:+.4f} dy {r['dy']:+.4f} yaw_h {r['yaw_h']*1e3:+7.2f} phase {r['dog_phase']} |F| {np.linalg.norm(r['F']):.3f}")
