"""The stride synchronisation's span-scale bounds (runtime/sync.py; `[leash] sync_scale_min` /
`sync_scale_max`): at the person's follow reflex 0.007 rad/N the lock first overshoots, the dog's
two-leg domains stretch to 1.10 of their designed span, a front foot lands at 0.95 m/s and the dog
trips at 5.09 s (README "Theorem 1"); with the span held to 1.05 the dog trots on and the lock
settles."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.scenario import ScenarioError, build, load_scenario


def _scenario(tmp_path, extra: str = ""):
    f = tmp_path / "s.toml"
    f.write_text('extends = "leashed_matched_lift"\nduration = 6.0\n[leash]\nfollow_gain = 0.007\n' + extra)
    return load_scenario(str(f))


def _sync(ctrl):
    while getattr(ctrl, "inner", None) is not None and getattr(ctrl, "sync", None) is None:
        ctrl = ctrl.inner
    return ctrl.sync


def test_every_controller_wrapper_shows_the_synchronisation(tmp_path):
    """The follow reflex's and the mass estimate's wrappers pass `sync` on (Following did not)."""
    b = build(_scenario(tmp_path))
    c = b.simulator.controller
    assert type(c).__name__ in ("Following", "MassAdaptive") and c.sync is not None and c.sync is _sync(c.inner)


def test_the_span_scale_bounds_are_scenario_keys(tmp_path):
    sc = _scenario(tmp_path, "sync_scale_min = 0.8\nsync_scale_max = 1.05\n")
    assert (sc.leash.sync.s_lo, sc.leash.sync.s_hi) == (0.8, 1.05)
    with pytest.raises(ScenarioError, match="sync_scale_min < sync_scale_max"):
        _scenario(tmp_path, "sync_scale_min = 1.1\nsync_scale_max = 1.05\n")
    with pytest.raises(ScenarioError, match="sync_scale_max"):
        _scenario(tmp_path, "sync_scale_max = -1.0\n")


def test_a_bounded_span_keeps_the_dog_trotting_where_the_default_bound_trips_it(tmp_path):
    runs = {}
    for cap, T in (("", 6.0), ("sync_scale_max = 1.05\n", 25.0)):
        b = build(_scenario(tmp_path, cap))
        b.simulator.opt.progress = False
        log = b.simulator.run(b.initial, T)
        runs[cap] = (log, _sync(b.simulator.controller))
    log, sync = runs[""]
    assert log.status != "ok" and "dog" in log.reason and 4.5 < log.t[-1] < 5.5
    assert max(sync.scales.values()) > 1.08  # the overshoot
    log, sync = runs["sync_scale_max = 1.05\n"]
    assert log.status == "ok", log.reason
    assert max(sync.scales.values()) <= 1.05 + 1e-12
    assert abs(np.mean(sync.errors[-6:])) < 0.05  # the lock settles (at 5 s: -0.13 stride and falling)


def test_the_span_changes_by_at_most_sync_rate_per_stride(tmp_path):
    """`sync_rate`: a domain's span scale moves by at most this per update (a jump of the span, e.g.
    when the phase error wraps through half a stride, trips the trot: README "Theorem 1")."""
    sc = _scenario(tmp_path, "sync_rate = 0.01\nsync_scale_max = 1.05\n")
    assert sc.leash.sync.rate == 0.01
    b = build(sc)
    b.simulator.opt.progress = False
    sync = _sync(b.simulator.controller)
    seen = {nm: [s] for nm, s in sync.scales.items()}
    orig = sync._apply

    def apply(nm, s):
        seen[nm].append(s)
        orig(nm, s)

    sync._apply = apply
    log = b.simulator.run(b.initial, 6.0)
    assert log.status == "ok", log.reason
    steps = np.concatenate([np.abs(np.diff(v)) for v in seen.values()])
    assert len(steps) >= 20 and steps.max() <= 0.01 + 1e-12
    assert steps.max() > 0.009  # the bound acts (the unbounded law moves faster here)
