"""Matrix products with every sum in a fixed order: the first term, then += the next ones in index
order, each product and sum one IEEE operation.  The reference path's QP (runtime/safety.py,
qp_cost.py, qp_exact.py) uses these instead of numpy's BLAS products, which round differently
from one shape to the next (OpenBLAS' kernels block and vectorise by shape), so that the fast
path's compiled twins (codegen/library/qp_kernels.c: the same loops) give the same bits."""
from __future__ import annotations

import numpy as np


def matvec(A: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A z, sum over the columns in order."""
    v = A[:, 0] * z[0]
    for j in range(1, z.size):
        v += A[:, j] * z[j]
    return v


def matmul(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """X Y (X: r x k, Y: k x c), sum over k in order."""
    S = np.multiply.outer(X[:, 0], Y[0])
    for k in range(1, X.shape[1]):
        S += np.multiply.outer(X[:, k], Y[k])
    return S


def row_abs_sum(G: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out_i = sum_j |G_ij|, in column order."""
    if G.shape[1]:
        np.abs(G[:, 0], out=out)
        for j in range(1, G.shape[1]):
            out += np.abs(G[:, j])
    return out
