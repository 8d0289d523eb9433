"""The cost of the safety QP (paper eq. QP_otptimization), P and c of 1/2 z^T P z + c^T z, with every
sum written out in a fixed order, so that the compiled twin (codegen/library/qp_kernels.c:
gd_qp_cost, called by runtime/qp_kernels.py) gives the same bits (tests/test_qp_kernels.py).

With z = (u^d, F_polar), S = [I, -G1E] and e = S z - Gamma0 (runtime/safety.py), the cost
e^T M e + w_F |F - F_b|^2 is, up to a constant,

    P = 2 [M, -M G1E; -(M G1E)^T, G1E^T M G1E + w_F I],   c = [-2 M g0; 2 G1E^T M g0 - 2 w_F F_b],
    M = A_v^T diag(W) A_v + eps I   ("output"),   M = I   ("paper").

M_ij = sum_k (W_k A_ki) A_kj and the F block are computed for i <= j and mirrored (P is exactly
symmetric); each sum starts from its first term and adds the next ones in index order (numpy's
BLAS products round differently from one shape to the next, which is why they are not used).
"""
from __future__ import annotations

import numpy as np

from .ordered_sums import matmul, matvec


def _mirror_upper(S: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(S.shape[0], 1)
    S[j, i] = S[i, j]
    return S


def metric(A: np.ndarray, W: np.ndarray, eps: float, paper: bool) -> np.ndarray:
    """M of the module docstring (m x m)."""
    m = A.shape[1]
    if paper:
        return np.eye(m)
    M = _mirror_upper(matmul((W[:, None] * A).T, A))
    M[np.diag_indices(m)] += eps
    return M


def cost(A: np.ndarray, W: np.ndarray, eps: float, paper: bool, G1E: np.ndarray, g0: np.ndarray, Fb: np.ndarray,
         w2: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, c) of the module docstring; G1E is m x nF (nF = 0: a dog alone), w2 = 2 w_F."""
    m, nF = G1E.shape
    M = metric(A, W, eps, paper)
    Mg = matvec(M, g0)
    P = np.empty((m + nF, m + nF))
    c = np.empty(m + nF)
    P[:m, :m] = 2.0 * M
    c[:m] = -(2.0 * Mg)
    if nF:
        N = matmul(M, G1E)
        P[:m, m:] = -(2.0 * N)
        P[m:, :m] = P[:m, m:].T
        T = _mirror_upper(matmul(G1E.T, N))
        T = 2.0 * T
        T[np.diag_indices(nF)] += w2
        P[m:, m:] = T
        c[m:] = 2.0 * matvec(G1E.T, Mg) - w2 * Fb
    return P, c
