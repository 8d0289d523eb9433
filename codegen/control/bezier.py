"""Bezier polynomials for virtual constraints (paper eq. virtual_constraint_outputs, y2 = H0 q - b(tau)).

A degree-M Bezier curve with coefficient matrix alpha (rows: outputs, M+1 columns) is

    b(tau) = sum_k alpha[:, k] * C(M, k) tau^k (1 - tau)^(M-k),        tau in [0, 1],
    db/dtau = M sum_k (alpha[:, k+1] - alpha[:, k]) * C(M-1, k) tau^k (1 - tau)^(M-1-k).

`basis`, `evaluate` and `derivative` work on numpy arrays and on casadi SX/MX scalars (so the
same code is used by the optimiser, the generated controller code and the runtime); `fit`
is a numpy least-squares fit with optional exact end points.
"""
from __future__ import annotations

from math import comb

import numpy as np


def basis(tau, M: int) -> list:
    """The M+1 Bernstein polynomials at tau (a float, numpy array or casadi expression)."""
    return [comb(M, k) * tau**k * (1 - tau) ** (M - k) for k in range(M + 1)]


def basis_matrix(tau: np.ndarray, M: int) -> np.ndarray:
    """len(tau) x (M+1) matrix of Bernstein polynomials (numpy)."""
    tau = np.asarray(tau, float).reshape(-1)
    return np.stack(basis(tau, M), axis=1)


def evaluate(alpha, tau):
    """b(tau) for coefficients alpha (rows x (M+1)); numpy (tau scalar or 1-D -> rows x len) or casadi."""
    if isinstance(alpha, np.ndarray) and not _is_casadi(tau):
        alpha = np.atleast_2d(alpha)
        out = alpha @ basis_matrix(np.atleast_1d(tau), alpha.shape[1] - 1).T
        return out[:, 0] if np.ndim(tau) == 0 else out
    if isinstance(alpha, np.ndarray):
        import casadi as ca

        alpha = ca.DM(np.atleast_2d(alpha))
    M = alpha.shape[1] - 1
    b = basis(tau, M)
    return sum(alpha[:, k] * b[k] for k in range(M + 1))


def derivative_coefficients(alpha):
    """Coefficients (degree M-1) of db/dtau (numpy, or a casadi matrix of M+1 >= 2 columns)."""
    if not _is_casadi(alpha):
        alpha = np.atleast_2d(np.asarray(alpha, float))
    M = alpha.shape[1] - 1
    return M * (alpha[:, 1:] - alpha[:, :-1])


def derivative(alpha, tau, order: int = 1):
    """d^order b / dtau^order at tau (numpy or casadi tau; alpha numpy)."""
    a = np.atleast_2d(np.asarray(alpha, float))
    for _ in range(order):
        if a.shape[1] == 1:
            a = np.zeros_like(a)
        else:
            a = derivative_coefficients(a)
    return evaluate(a, tau)


def derivative_basis_matrix(tau: np.ndarray, M: int) -> np.ndarray:
    """len(tau) x (M+1): d b_k / d tau, so that db/dtau = alpha @ derivative_basis_matrix(tau, M).T."""
    tau = np.asarray(tau, float).reshape(-1)
    out = np.zeros((tau.size, M + 1))
    if M == 0:
        return out
    Bm1 = basis_matrix(tau, M - 1)
    out[:, 1:] += M * Bm1
    out[:, :-1] -= M * Bm1
    return out


def end_coefficients(derivs: list, M: int) -> np.ndarray:
    """Coefficients alpha_0..alpha_{k-1} fixed by b(0), b'(0), ..., b^(k-1)(0) (`derivs`, rows each).

    b^(j)(0) = M!/(M-j)! sum_i (-1)^(j-i) C(j, i) alpha_i, solved for alpha_j in turn.  For the
    end tau = 1 pass (-1)^j b^(j)(1) and read the result backwards (alpha_M, alpha_{M-1}, ...).
    """
    out = []
    for j, d in enumerate(derivs):
        scale = float(np.prod(np.arange(M - j + 1, M + 1))) if j else 1.0
        a = np.asarray(d, float) / scale - sum((-1) ** (j - i) * comb(j, i) * out[i] for i in range(j))
        out.append(a)
    return np.stack(out, axis=1)


def fit(tau: np.ndarray, values: np.ndarray, M: int, fix_ends: bool = True,
        dvalues: np.ndarray | None = None, dweight: float = 0.0,
        ends: tuple[list, list] | None = None) -> np.ndarray:
    """Least-squares Bezier coefficients (rows x (M+1)) of samples values (rows x len(tau)).

    With `fix_ends` the first and last coefficients equal the samples at the smallest and the
    largest tau (which must be 0 and 1), so that b(0) and b(1) reproduce the domain's
    boundary states exactly (impact invariance of the fitted outputs).  `ends` =
    ([b(0), b'(0), b''(0), ...], [b(1), b'(1), ...]) fixes as many end derivatives exactly
    instead (each entry one value per row): an output that vanishes on the orbit then also
    has vanishing derivatives at the domain ends, where the impact / liftoff map starts and
    ends.  With `dvalues` (samples of d values / d tau at the same tau) the derivative
    residuals, weighted by `dweight`, join the least-squares problem (Hermite-type fit).
    """
    tau = np.asarray(tau, float).reshape(-1)
    Y = np.atleast_2d(np.asarray(values, float))
    if Y.shape[1] != tau.size:
        raise ValueError(f"values has {Y.shape[1]} samples, tau has {tau.size}")
    A, R = basis_matrix(tau, M), Y.T
    if dvalues is not None and dweight > 0:
        dY = np.atleast_2d(np.asarray(dvalues, float))
        A = np.vstack([A, dweight * derivative_basis_matrix(tau, M)])
        R = np.vstack([R, dweight * dY.T])
    if ends is None and not fix_ends:
        return np.linalg.lstsq(A, R, rcond=None)[0].T
    if ends is None:
        i0, i1 = int(np.argmin(tau)), int(np.argmax(tau))
        if abs(tau[i0]) > 1e-12 or abs(tau[i1] - 1.0) > 1e-12:
            raise ValueError("fix_ends needs samples at tau = 0 and tau = 1")
        ends = ([Y[:, i0]], [Y[:, i1]])
    k0, k1 = len(ends[0]), len(ends[1])
    if k0 + k1 > M + 1:
        raise ValueError(f"degree {M} cannot match {k0} + {k1} end conditions")
    alpha = np.zeros((Y.shape[0], M + 1))
    alpha[:, :k0] = end_coefficients(ends[0], M)
    alpha[:, M - k1 + 1:] = end_coefficients([(-1) ** j * np.asarray(d, float) for j, d in enumerate(ends[1])],
                                             M)[:, ::-1]
    free = list(range(k0, M - k1 + 1))
    if free:
        fixed = [k for k in range(M + 1) if k not in free]
        rhs = R - A[:, fixed] @ alpha[:, fixed].T
        alpha[:, free] = np.linalg.lstsq(A[:, free], rhs, rcond=None)[0].T
    return alpha


def _is_casadi(x) -> bool:
    return type(x).__module__.startswith("casadi")
