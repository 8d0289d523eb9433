"""The leash at run time: its measured coordinates (r, theta, z, dr, dtheta) and the leash
baseline controller F_b (paper section "Leash Baseline Controller", Assumption 3).

The equations are in codegen/control/leash.py and run as the generated `leash` library; each agent's
leash point (position, velocity) comes from its model's generated `leash_point(q, dq)`.  F is
the force on the hand (`hand` agent); the head (`head` agent) feels -F through its generated
dynamics (eq. coupled_dyn), so one F goes to both plants and both HZD controllers.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

COORDINATES = ("r", "theta", "z", "dr", "dtheta")


@dataclass
class LeashParams:
    """Leash parameters (scenario table [leash]; defaults: README "Leash", gains from
    `python -m runtime.leash_gains`)."""

    head: str = "dog"  # agent whose leash point is the head (feels -F)
    hand: str = "human"  # agent whose leash point is the hand (feels +F)
    r_min: float = 1.25  # m, safe zone [r_min, r_max] (paper)
    r_max: float = 1.75
    delta: float = 0.02  # m, length over which the spring / damper fade in beyond the band (C^2 ramps)
    # gains: chosen by `python -m runtime.leash_gains` (README "Leash"): the grid point with the
    # smallest mean |F| among those meeting the leashed scenario's acceptance numbers
    k_r: float = 800.0  # N/m, radial spring beyond the band
    c_r: float = 30.0  # N s/m, radial damping beyond the band
    k_theta: float = 5.0  # N/rad, PD on theta -> 0
    c_theta: float = 15.0  # N s/rad
    F_max: float = 20.0  # N, |F| < F_max (smooth saturation): a firm tug at the hand
    kappa_scale: float = 1.0  # s in kappa = s (k_r, c_r, k_theta, c_theta); 0 gives F_b = 0 (Assumption 3)
    psi_ref: float = 0.0  # rad, reference heading theta is measured from (0 = +x, the direction of travel)
    follow_gain: float = 0.0  # rad/N, the person steps into a sideways pull (runtime/follow.py); 0: off
    follow_tau: float = 0.3  # s, its time constant
    lateral_damping: float = 0.0  # N s/rad, F_theta += s c_slow w, w the touchdown-sampled slow rate of theta (runtime/lateral.py); 0: off
    lateral_steer: float = 0.0  # rad/rad, the dog's yaw reference psi_ref + g (stride-mean theta) (runtime/lateral.py); 0: off
    kind: str = "rigid"  # "rigid": actuated (F_r, F_theta), pushes and pulls; "cable": F = T e_r, 0 <= T (pulls only,
    #                      zero when slack: r <= r_max), one actuator (codegen/control/leash.py: cable_baseline)

    @property
    def n_actuators(self) -> int:
        return 1 if self.kind == "cable" else 2

    @property
    def kappa(self) -> np.ndarray:
        return self.kappa_scale * np.array([self.k_r, self.c_r, self.k_theta, self.c_theta])

    def as_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k != "sync"}
        sync = getattr(self, "sync", None)
        if sync is not None:
            d["stride_sync"] = sync.as_dict()
        return d


class Leash:
    """Leash measurement and F_b on pre-allocated generated-function buffers (one tick: three
    compiled calls, no allocation).  A cable leash (`kind = "cable"`) has F_b = T e_r, T >= 0."""

    def __init__(self, head_model, hand_model, params: LeashParams) -> None:
        import generated

        for role, model in (("head", head_model), ("hand", hand_model)):
            if not model.leash:
                raise ValueError(f"leash {role} agent '{getattr(params, role)}': model '{model.name}' has no leash "
                                 "frame (add a [leash] table to its robot spec and run `make codegen`)")
        if head_model.leash["sign"] >= 0 or hand_model.leash["sign"] <= 0:
            raise ValueError(f"leash: the head agent's model must feel -F and the hand agent's +F (eq. coupled_dyn); "
                             f"got signs {head_model.leash['sign']} ({head_model.name}) and "
                             f"{hand_model.leash['sign']} ({hand_model.name})")
        self.params = params
        self.n_head, self.n_hand = head_model.n, hand_model.n
        self._head = head_model.function("leash_point", private=True)
        self._hand = hand_model.function("leash_point", private=True)
        lib = generated.load_library("leash")
        self._geo = lib.function("leash_coordinates", private=True)
        self._base = lib.function("leash_cable_baseline" if params.kind == "cable" else "leash_baseline", private=True)
        g = self._geo.inputs
        self._head_out, self._hand_out = self._head.outputs, self._hand.outputs
        # the geometry reads the two points straight from the leash_point output buffers
        self._geo_in = g
        g[4][...] = (params.psi_ref, 0.0)
        b = self._base.inputs
        b[2][...] = params.kappa
        b[3][...] = (params.r_min, params.r_max, params.delta)
        b[4][...] = params.F_max
        self.c = self._geo.outputs[0]  # (r, theta, z, dr, dtheta) of the last measure()
        self.E = self._geo.outputs[1]  # [e_r e_theta] (3 x 2)
        self.F_b = self._base.outputs[0]
        self.F_polar = self._base.outputs[1]
        # the actuated directions and components (views): rigid [e_r e_theta], (F_r, F_theta); cable e_r, T
        self.n_act = params.n_actuators
        self.E_act = self.E[:, :self.n_act]
        self.F_act = self.F_polar[:self.n_act]

    def channels(self) -> tuple[dict[str, int], dict[str, np.ndarray]]:
        """What a controller with this leash logs per tick: (name -> width, name -> view)."""
        chan = {f"leash/{n}": 1 for n in COORDINATES}
        vals = {f"leash/{n}": self.c[k:k + 1] for k, n in enumerate(COORDINATES)}
        chan["leash/F_b"], vals["leash/F_b"] = 3, self.F_b
        return chan, vals

    def measure(self, x_head: np.ndarray, x_hand: np.ndarray) -> np.ndarray:
        """(r, theta, z, dr, dtheta) from the two agents' states; also sets E."""
        h, a, g = self._head, self._hand, self._geo_in
        h.inputs[0][...] = x_head[:self.n_head]
        h.inputs[1][...] = x_head[self.n_head:]
        a.inputs[0][...] = x_hand[:self.n_hand]
        a.inputs[1][...] = x_hand[self.n_hand:]
        h.eval()
        a.eval()
        g[0][...] = self._head_out[0]
        g[1][...] = self._head_out[1]
        g[2][...] = self._hand_out[0]
        g[3][...] = self._hand_out[1]
        self._geo.eval()
        return self.c

    def baseline(self) -> np.ndarray:
        """F_b at the last measure() (a view, valid until the next call)."""
        b = self._base.inputs
        b[0][...] = self.c
        b[1][...] = self.E
        self._base.eval()
        return self.F_b

    def tension_bound(self) -> float:
        """Largest tension a cable can carry at the last measure(): F_max taut, 0 slack (r <= r_max),
        with the baseline's ramp w(e_hi) = e^3 / (e^3 + delta^3) between (the QP's bound on T)."""
        p = self.params
        e = max(float(self.c[0]) - p.r_max, 0.0)
        return p.F_max * e ** 3 / (e ** 3 + p.delta ** 3)

    def attach(self, head_model, hand_model) -> None:
        """Measure at these models' leash points from now on (plant variants whose attachment
        moved, runtime/model_variants.py: the leash's sensors see the real geometry)."""
        self._head = head_model.function("leash_point", private=True)
        self._hand = hand_model.function("leash_point", private=True)
        self._head_out, self._hand_out = self._head.outputs, self._hand.outputs

    def set_heading(self, psi: float, dpsi: float = 0.0) -> None:
        """Measure theta from the reference heading psi (rate dpsi)."""
        self._geo_in[4][...] = (psi, dpsi)

    def set_kappa_scale(self, s: float) -> None:
        self.params.kappa_scale = float(s)
        self._base.inputs[2][...] = self.params.kappa

    def points(self, x_head: np.ndarray, x_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_head, p_hand), world positions (copies)."""
        self.measure(x_head, x_hand)
        return self._head_out[0].copy(), self._hand_out[0].copy()


def summarize(log, params: LeashParams) -> dict:
    """Leash statistics of a run: r range, time outside the band, |F| max / mean, and the
    same over the last 5 s (summary.json: `leash`)."""
    t = log.t
    r = log.channels["leash/r"]
    if not len(t):  # the run stopped before its first tick was logged (summary.json: reason)
        return {"band": [params.r_min, params.r_max], "whole_run": None, "last_5s": None,
                "first_time_outside_band": None}
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    Fn = np.linalg.norm(log.F, axis=1)
    out = np.flatnonzero((r < params.r_min) | (r > params.r_max))
    last = t >= t[-1] - 5.0

    def stats(m):
        rr = r[m]
        return {"r_min": float(rr.min()), "r_max": float(rr.max()),
                "time_outside_band": float(np.count_nonzero((rr < params.r_min) | (rr > params.r_max)) * dt),
                "distance_outside_band_max": float(max(params.r_min - rr.min(), rr.max() - params.r_max, 0.0)),
                "F_max": float(Fn[m].max()), "F_mean": float(Fn[m].mean()),
                "theta_mean_deg": float(np.degrees(log.channels["leash/theta"][m].mean()))}

    return {"band": [params.r_min, params.r_max], "whole_run": stats(np.ones_like(r, dtype=bool)),
            "last_5s": stats(last), "first_time_outside_band": float(t[out[0]]) if len(out) else None}
