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


def derivative_coefficients(alpha: np.ndarray) -> np.ndarray:
    """Coefficients (degree M-1) of db/dtau."""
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


def fit(tau: np.ndarray, values: np.ndarray, M: int, fix_ends: bool = True) -> np.ndarray:
    """Least-squares Bezier coefficients (rows x (M+1)) of samples values (rows x len(tau)).

    With `fix_ends` the first and last coefficients equal the samples at the smallest and the
    largest tau (which must be 0 and 1), so that b(0) and b(1) reproduce the domain's
    boundary states exactly (impact invariance of the fitted outputs).
    """
    tau = np.asarray(tau, float).reshape(-1)
    Y = np.atleast_2d(np.asarray(values, float))
    if Y.shape[1] != tau.size:
        raise ValueError(f"values has {Y.shape[1]} samples, tau has {tau.size}")
    Bm = basis_matrix(tau, M)
    if not fix_ends:
        return np.linalg.lstsq(Bm, Y.T, rcond=None)[0].T
    i0, i1 = int(np.argmin(tau)), int(np.argmax(tau))
    if abs(tau[i0]) > 1e-12 or abs(tau[i1] - 1.0) > 1e-12:
        raise ValueError("fix_ends needs samples at tau = 0 and tau = 1")
    a0, a1 = Y[:, i0], Y[:, i1]
    rhs = Y.T - np.outer(Bm[:, 0], a0) - np.outer(Bm[:, -1], a1)
    inner = np.linalg.lstsq(Bm[:, 1:-1], rhs, rcond=None)[0].T if M > 1 else np.zeros((Y.shape[0], 0))
    return np.hstack([a0[:, None], inner, a1[:, None]])


def _is_casadi(x) -> bool:
    return type(x).__module__.startswith("casadi")
