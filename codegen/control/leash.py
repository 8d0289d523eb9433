"""The actuated leash: its cylindrical coordinates and the leash baseline controller F_b (paper
section "Leash Baseline Controller", Assumption 3, and its remark; DESIGN section 3).

The leash is rigid, massless and ball-jointed between the dog's head point p_head and the
human's hand point p_hand.  With d = p_head - p_hand (the hand-to-head vector) and the
reference heading psi_ref (the direction of travel; theta is measured from it):

    r = |d_xy|,   theta = atan2(d_y, d_x) - psi_ref (wrapped to (-pi, pi]),   z = d_z,
    dr = d_xy . dd_xy / r,    dtheta = (d_x dd_y - d_y dd_x) / r^2 - dpsi_ref,
    e_r = (d_x, d_y, 0) / r,  e_theta = (-d_y, d_x, 0) / r                (world frame)

F (the force on the hand; the dog's head feels -F, eq. coupled_dyn) has two actuated
components, F = F_r e_r + F_theta e_theta, F_z = 0 (m^l = 2).  The baseline controller, with
the distances outside the safe zone e_hi = max(r - r_max, 0), e_lo = max(r_min - r, 0), the
C^2 ramps (delta: the length over which the spring and the damper fade in)

    sigma(e) = e^3 / (e^2 + delta^2)   (~ e for e >> delta),   w(e) = e^3 / (e^3 + delta^3)   (0 -> 1)

and the gains kappa = s (k_r, c_r, k_theta, c_theta) (s in [0, 1]: the continuation of Theorem 1):

    F_r     = k_r (sigma(e_hi) - sigma(e_lo)) + c_r (w(e_hi) + w(e_lo)) dr
    F_theta = k_theta theta + c_theta dtheta
    F_b     = sat(F_r e_r + F_theta e_theta),   sat(F) = F tanh(|F| / F_max) / (|F| / F_max)

F_r vanishes identically on the safe zone [r_min, r_max] and is C^2 at both corners (sigma, w
and their first two derivatives vanish at e = 0); beyond the band it is a spring k_r (N/m)
with damping c_r (N s/m) on the leash rate: above r_max it pulls the hand toward the head
(F_r > 0 along e_r), below r_min it pushes it away.  A force on the hand along +e_theta turns
d clockwise, so F_theta > 0 drives theta back to 0.  The saturation is analytic (|F_b| <
F_max, F_b = F (1 - |F|^2 / (3 F_max^2) + ...) for small F), so F_b is smooth in (r, dr, theta,
dtheta, kappa) except at the C^2 corners, and kappa = 0 (s = 0) gives F_b = 0 identically, as
Assumption 3 asks.

Cable leash (`leash_cable_baseline`; issue 13 part 4, the taut / slack cable of Xiao et al.
2021): a cable of length r_max acts only along the hand-to-head line and can only pull, so
F = T e_r with one actuator T >= 0 (tension), zero when slack (r <= r_max).  Its baseline is
the radial law above without the push below r_min (which a cable cannot give) and without F_theta,
with the tension made one-sided by the same C^2 ramp and bounded by F_max:

    T_raw = k_r sigma(e_hi) + c_r w(e_hi) dr,   T = sigma_T(max(T_raw, 0)),   sigma_T(x) = x^3 / (x^2 + eps_T^2)
    F_b = T_sat e_r,   T_sat = F_max tanh(T / F_max)

(eps_T = 0.5 N: a damper that would push, T_raw < 0, gives T = 0 exactly; T ~ T_raw for T_raw >> eps_T).
On the band and below it T = 0 identically, so kappa = 0 gives F_b = 0 (Assumption 3).
"""
from __future__ import annotations

import casadi as ca

from ..model.cse import compose, exact_symbolics

COORDINATES = ("r", "theta", "z", "dr", "dtheta")
GAINS = ("k_r", "c_r", "k_theta", "c_theta")


def coordinates(p_head: ca.SX, v_head: ca.SX, p_hand: ca.SX, v_hand: ca.SX, psi: ca.SX, dpsi: ca.SX) \
        -> tuple[ca.SX, ca.SX, ca.SX]:
    """(c = (r, theta, z, dr, dtheta), e_r, e_theta) of the hand-to-head vector."""
    d = p_head - p_hand
    dd = v_head - v_hand
    r = ca.sqrt(d[0] ** 2 + d[1] ** 2)
    # angle of d relative to psi: rotate d by -psi, then atan2 (wraps to (-pi, pi])
    cs, sn = ca.cos(psi), ca.sin(psi)
    theta = ca.atan2(-sn * d[0] + cs * d[1], cs * d[0] + sn * d[1])
    dr = (d[0] * dd[0] + d[1] * dd[1]) / r
    dtheta = (d[0] * dd[1] - d[1] * dd[0]) / r ** 2 - dpsi
    e_r = ca.vertcat(d[0] / r, d[1] / r, 0)
    e_t = ca.vertcat(-d[1] / r, d[0] / r, 0)
    return ca.vertcat(r, theta, d[2], dr, dtheta), e_r, e_t


def baseline(c: ca.SX, kappa: ca.SX, band: ca.SX, F_max: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(F_polar = (F_r, F_theta) before saturation, the saturation factor) of the module docstring;
    band = (r_min, r_max, delta)."""
    r, theta, _, dr, dtheta = (c[i] for i in range(5))
    e_hi = ca.fmax(r - band[1], 0)
    e_lo = ca.fmax(band[0] - r, 0)
    d = band[2]

    def sigma(e):
        return e ** 3 / (e ** 2 + d ** 2)

    def w(e):
        return e ** 3 / (e ** 3 + d ** 3)

    F_r = kappa[0] * (sigma(e_hi) - sigma(e_lo)) + kappa[1] * (w(e_hi) + w(e_lo)) * dr
    F_t = kappa[2] * theta + kappa[3] * dtheta
    x = ca.fmax(ca.sqrt(F_r ** 2 + F_t ** 2) / F_max, 1e-12)  # tanh(x) / x = 1 to double precision below
    return ca.vertcat(F_r, F_t), ca.tanh(x) / x


CABLE_EPS = 0.5  # N, eps_T of the one-sided tension ramp


def cable_baseline(c: ca.SX, kappa: ca.SX, band: ca.SX, F_max: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(T_raw, T_sat) of the cable leash (module docstring); band = (r_min, r_max, delta)."""
    r, dr = c[0], c[3]
    e_hi = ca.fmax(r - band[1], 0)
    d = band[2]
    T_raw = kappa[0] * e_hi ** 3 / (e_hi ** 2 + d ** 2) + kappa[1] * e_hi ** 3 / (e_hi ** 3 + d ** 3) * dr
    x = ca.fmax(T_raw, 0)
    T = x ** 3 / (x ** 2 + CABLE_EPS ** 2)
    return T_raw, F_max * ca.tanh(T / F_max)


def leash_functions() -> list[tuple[str, ca.Function, str]]:
    """The generated functions of the `leash` library: (name, function, doc)."""
    ph, vh, pa, va = (ca.SX.sym(n, 3) for n in ("p_head", "v_head", "p_hand", "v_hand"))
    psi = ca.SX.sym("psi_ref", 2)  # (psi_ref, dpsi_ref / dt)
    kappa = ca.SX.sym("kappa", 4)  # s * (k_r, c_r, k_theta, c_theta)
    band = ca.SX.sym("band", 3)  # (r_min, r_max, delta)
    F_max = ca.SX.sym("F_max")
    c, e_r, e_t = coordinates(ph, vh, pa, va, psi[0], psi[1])
    E = ca.horzcat(e_r, e_t)
    geometry = ca.Function("leash_coordinates", [ph, vh, pa, va, psi], [c, E],
                           ["p_head", "v_head", "p_hand", "v_hand", "psi_ref"], ["c", "E"])
    cs = ca.SX.sym("c", 5)
    Es = ca.SX.sym("E", 3, 2)
    F_pol, g = baseline(cs, kappa, band, F_max)
    F_pol_sat = g * F_pol
    force = ca.Function("leash_baseline", [cs, Es, kappa, band, F_max], [Es @ F_pol_sat, F_pol_sat, F_pol],
                        ["c", "E", "kappa", "band", "F_max"], ["F_b", "F_polar", "F_polar_raw"])
    T_raw, T_sat = cable_baseline(cs, kappa, band, F_max)
    zero = ca.SX(1, 1)
    cable = ca.Function("leash_cable_baseline", [cs, Es, kappa, band, F_max],
                        [Es[:, 0] * T_sat, ca.vertcat(T_sat, zero), ca.vertcat(T_raw, zero)],
                        ["c", "E", "kappa", "band", "F_max"], ["F_b", "F_polar", "F_polar_raw"])
    with exact_symbolics():  # the two in one call, bitwise equal to them (codegen/model/cse.py)
        cc, EE = geometry.call([ph, vh, pa, va, psi])
        Fo = force.call([cc, EE, kappa, band, F_max])
    both = compose("leash_terms", [("p_head", ph), ("v_head", vh), ("p_hand", pa), ("v_hand", va), ("psi_ref", psi),
                                   ("kappa", kappa), ("band", band), ("F_max", F_max)],
                   [("c", cc), ("E", EE), ("F_b", Fo[0]), ("F_polar", Fo[1]), ("F_polar_raw", Fo[2])])
    # the same with F_b at a noisy measurement (runtime/variations.py: NoisyBaseline): r and theta read as
    # (r + b_r) + n_r and (theta + b_theta) + n_theta, noise = (b_r, n_r, b_theta, n_theta); c stays the true one
    noise = ca.SX.sym("noise", 4)
    with exact_symbolics():
        cc, EE = geometry.call([ph, vh, pa, va, psi])
        cn = ca.vertcat((cc[0] + noise[0]) + noise[1], (cc[1] + noise[2]) + noise[3], cc[2:])
        Fn = force.call([cn, EE, kappa, band, F_max])
    noisy = compose("leash_terms_noisy", [("p_head", ph), ("v_head", vh), ("p_hand", pa), ("v_hand", va),
                                          ("psi_ref", psi), ("kappa", kappa), ("band", band), ("F_max", F_max),
                                          ("noise", noise)],
                    [("c", cc), ("E", EE), ("F_b", Fn[0]), ("F_polar", Fn[1]), ("F_polar_raw", Fn[2])])
    return [
        ("leash_terms", both, "leash_coordinates and leash_baseline in one call (the runtime's fast path)"),
        ("leash_terms_noisy", noisy, "leash_terms with F_b at (r + b_r) + n_r, (theta + b_theta) + n_theta "
                                     "(the campaign's measurement noise; the runtime's fast path)"),
        ("leash_cable_baseline", cable,
         "cable leash baseline F_b = T e_r, T >= 0 (zero when slack), F_polar = (T, 0) and (T_raw, 0)"),
        ("leash_coordinates", geometry,
         "hand-to-head vector in cylindrical coordinates c = (r, theta, z, dr, dtheta) from psi_ref, and E = [e_r e_theta]"),
        ("leash_baseline", force,
         "leash baseline controller F_b = E sat(F_r, F_theta) (Assumption 3), F_polar (saturated) and its raw value"),
    ]
