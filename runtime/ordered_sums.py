"""Matrix products with every sum in a fixed order: the first term, then += the next ones in index
order, each product and sum one IEEE operation.  The reference path's QP (runtime/safety.py,
qp_cost.py, qp_exact.py) uses these instead of numpy's BLAS products, which round differently
from one shape to the next (OpenBLAS' kernels block and vectorise by shape), so that the fast
path's compiled twins (codegen/library/qp_kernels.c: the same loops) give the same bits."""
from __future__ import annotations

import numpy as np


def matvec(A: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A z, sum over the columns in order (np.add.accumulate adds term by term: a prefix sum)."""
    return np.add.accumulate(A * z, axis=1)[:, -1]


def matmul(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """X Y (X: r x k, Y: k x c), sum over k in order."""
    return np.add.accumulate(X.T[:, :, None] * Y[:, None, :], axis=0)[-1]


def row_abs_sum(G: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out_i = sum_j |G_ij|, in column order."""
    if G.shape[1]:
        out[...] = np.add.accumulate(np.abs(G), axis=1)[:, -1]
    return out
