/* The safety QP's arithmetic (paper eq. QP_otptimization) in C: the cost (P, c), the canonical
 * inequality rows, and the exact optimum from a working set (KKT solve by LU with partial pivoting,
 * KKT verification, add/drop steps).  Hand-written; `make codegen` compiles it into
 * generated/libqp_kernels.so (codegen/library/kernels.py).
 *
 * Every sum is an explicit loop in a fixed order (first term, then += the next ones), every product
 * and difference a single IEEE operation, so the numpy twins in runtime/qp_cost.py and
 * runtime/qp_exact.py, which perform the same operations elementwise, give the same bits
 * (tests/test_qp_kernels.py).  Compiled with the project's portable flags (x86-64 baseline: no FMA,
 * so no contraction of a*b+c).
 *
 * Layout: matrices are addressed as X[i*rs + j*cs] (strides in doubles), outputs are row-major.
 */
#include <math.h>
#include <stddef.h>

#define AT(X, i, j, rs, cs) ((X)[(ptrdiff_t)(i) * (rs) + (ptrdiff_t)(j) * (cs)])

/* (P, c) of e^T M e + w_F |F - F_b|^2, e = S z - g0, S = [I, -G1E] (runtime/qp_cost.py).
 *   M = A^T diag(W) A + eps I  (paper = 0, the "output" formulation), M = I (paper = 1);
 *   P = 2 [M, -M G1E; -(M G1E)^T, G1E^T M G1E + (w2 / 2) I],  c = [-2 M g0; 2 G1E^T M g0 - w2 F_b]
 * (w2 = 2 w_F).  M and the F block are computed for i <= j and mirrored: P is exactly symmetric.
 * work: m*m + m*nF + m doubles. */
void gd_qp_cost(int m, int nF, int nout, const double *A, long a_rs, long a_cs, const double *W, double eps,
                int paper, const double *G1E, long g_rs, long g_cs, const double *g0, const double *Fb, double w2,
                double *work, double *P, double *c)
{
    int nz = m + nF;
    double *M = work, *N = work + m * m, *Mg = work + m * m + m * nF;
    for (int i = 0; i < m; ++i) {
        for (int j = i; j < m; ++j) {
            double s;
            if (paper) {
                s = (i == j) ? 1.0 : 0.0;
            } else {
                s = (W[0] * AT(A, 0, i, a_rs, a_cs)) * AT(A, 0, j, a_rs, a_cs);
                for (int k = 1; k < nout; ++k)
                    s += (W[k] * AT(A, k, i, a_rs, a_cs)) * AT(A, k, j, a_rs, a_cs);
                if (i == j)
                    s += eps;
            }
            M[i * m + j] = s;
            M[j * m + i] = s;
        }
    }
    for (int i = 0; i < m; ++i) {
        for (int j = 0; j < nF; ++j) {
            double s = M[i * m] * AT(G1E, 0, j, g_rs, g_cs);
            for (int k = 1; k < m; ++k)
                s += M[i * m + k] * AT(G1E, k, j, g_rs, g_cs);
            N[i * nF + j] = s;
        }
        double s = M[i * m] * g0[0];
        for (int k = 1; k < m; ++k)
            s += M[i * m + k] * g0[k];
        Mg[i] = s;
    }
    for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j)
            P[i * nz + j] = 2.0 * M[i * m + j];
        for (int j = 0; j < nF; ++j) {
            double v = -(2.0 * N[i * nF + j]);
            P[i * nz + m + j] = v;
            P[(m + j) * nz + i] = v;
        }
        c[i] = -(2.0 * Mg[i]);
    }
    for (int i = 0; i < nF; ++i) {
        for (int j = i; j < nF; ++j) {
            double s = AT(G1E, 0, i, g_rs, g_cs) * N[j];
            for (int k = 1; k < m; ++k)
                s += AT(G1E, k, i, g_rs, g_cs) * N[k * nF + j];
            s = 2.0 * s;
            if (i == j)
                s += w2;
            P[(m + i) * nz + m + j] = s;
            P[(m + j) * nz + m + i] = s;
        }
        double s = AT(G1E, 0, i, g_rs, g_cs) * Mg[0];
        for (int k = 1; k < m; ++k)
            s += AT(G1E, k, i, g_rs, g_cs) * Mg[k];
        c[m + i] = 2.0 * s - w2 * Fb[i];
    }
}

/* The canonical rows A z >= b (runtime/qp_exact.py: Rows): the ng rows of G (strides rs, cs), then
 * z_j >= x_l_j for the finite lower bounds, then -z_j >= -x_u_j for the finite upper ones; with
 * scale = 1 + |b| and rowabs = sum_j |A_ij|.  Returns the number of rows. */
int gd_rows_load(int n, int ng, const double *G, long rs, long cs, const double *h, const double *xl,
                 const double *xu, double *A, double *b, double *scale, double *rowabs)
{
    int r = 0;
    for (int i = 0; i < ng; ++i, ++r) {
        double s = 0.0;
        for (int j = 0; j < n; ++j) {
            double v = AT(G, i, j, rs, cs);
            A[r * n + j] = v;
            s = (j == 0) ? fabs(v) : s + fabs(v);
        }
        rowabs[r] = s;
        b[r] = h[i];
    }
    for (int pass = 0; pass < 2; ++pass) {
        const double *x = pass ? xu : xl;
        for (int j = 0; j < n; ++j) {
            if (!isfinite(x[j]))
                continue;
            for (int k = 0; k < n; ++k)
                A[r * n + k] = 0.0;
            A[r * n + j] = pass ? -1.0 : 1.0;
            b[r] = pass ? -x[j] : x[j];
            rowabs[r] = 1.0;
            ++r;
        }
    }
    for (int i = 0; i < r; ++i)
        scale[i] = 1.0 + fabs(b[i]);
    return r;
}

/* Solve K s = rhs in place (N x N row-major): LU with partial pivoting (the first row of largest
 * |K_ik|), elimination row by row, then back substitution column by column.  Returns 0, or 1 when
 * a pivot is zero or not finite. */
static int lu_solve(int N, double *K, double *s)
{
    for (int k = 0; k < N; ++k) {
        int p = k;
        double best = fabs(K[k * N + k]);
        if (isnan(best))
            return 1;
        for (int i = k + 1; i < N; ++i) {
            double v = fabs(K[i * N + k]);
            if (isnan(v))
                return 1;
            if (v > best) {
                best = v;
                p = i;
            }
        }
        double piv = K[p * N + k];
        if (piv == 0.0 || !isfinite(piv))
            return 1;
        if (p != k) {
            for (int j = 0; j < N; ++j) {
                double t = K[k * N + j];
                K[k * N + j] = K[p * N + j];
                K[p * N + j] = t;
            }
            double t = s[k];
            s[k] = s[p];
            s[p] = t;
        }
        for (int i = k + 1; i < N; ++i) {
            double l = K[i * N + k] / K[k * N + k];
            for (int j = k + 1; j < N; ++j)
                K[i * N + j] -= l * K[k * N + j];
            s[i] -= l * s[k];
        }
    }
    for (int k = N - 1; k >= 0; --k) {
        s[k] /= K[k * N + k];
        for (int i = 0; i < k; ++i)
            s[i] -= K[i * N + k] * s[k];
    }
    return 0;
}

/* eq. KKT of runtime/qp_exact.py with the rows W (sorted, k of them) as equalities:
 *   [P -A_W^T; A_W 0] [z; y] = [-c; b_W].
 * K: (n+k)^2 doubles of work; s: n + k doubles, the solution (z, y).  Returns 0, or 1 if singular
 * or not finite. */
int gd_kkt_point(int n, const double *P, const double *c, const double *A, const double *b, int k, const int *W,
                 double *K, double *s)
{
    int N = n + k;
    for (int i = 0; i < N * N; ++i)
        K[i] = 0.0;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j)
            K[i * N + j] = P[i * n + j];
        s[i] = -c[i];
    }
    for (int r = 0; r < k; ++r) {
        const double *a = A + (ptrdiff_t)W[r] * n;
        for (int j = 0; j < n; ++j) {
            K[(n + r) * N + j] = a[j];
            K[j * N + n + r] = -a[j];
        }
        s[n + r] = b[W[r]];
    }
    for (int i = 0; i < N * N; ++i)
        if (!isfinite(K[i]))
            return 1;
    for (int i = 0; i < N; ++i)
        if (!isfinite(s[i]))
            return 1;
    if (lu_solve(N, K, s))
        return 1;
    for (int i = 0; i < N; ++i)
        if (!isfinite(s[i]))
            return 1;
    return 0;
}

/* runtime/qp_exact.py: verify.  Returns 1 optimal, 0 not (then *drop: index into W of the most
 * negative multiplier or -1, *add: the most violated row off W or -1; both -1: dependent rows).
 * v: nr doubles of work. */
static int verify(int n, int nr, const double *A, const double *b, const double *scale, const double *rowabs,
                  const int *W, int k, const double *z, const double *y, double gscale, double primal_tol,
                  double dual_tol, double condition_limit, double *v, int *drop, int *add)
{
    *drop = -1;
    *add = -1;
    if (k) {
        int j = 0;
        double ymax = fabs(y[0]);
        for (int i = 1; i < k; ++i) {
            if (y[i] < y[j])
                j = i;
            if (fabs(y[i]) > ymax)
                ymax = fabs(y[i]);
        }
        if (y[j] < -dual_tol * (ymax > 1.0 ? ymax : 1.0)) {
            *drop = j;
        } else {
            double cmax = fabs(y[0]) * rowabs[W[0]];
            for (int i = 1; i < k; ++i) {
                double t = fabs(y[i]) * rowabs[W[i]];
                if (t > cmax)
                    cmax = t;
            }
            if (cmax > condition_limit * gscale)
                return 0;
        }
    }
    double zmax = fabs(z[0]);
    for (int j = 1; j < n; ++j)
        if (fabs(z[j]) > zmax)
            zmax = fabs(z[j]);
    double tz = primal_tol * zmax;
    for (int i = 0; i < nr; ++i) {
        const double *a = A + (ptrdiff_t)i * n;
        double s = a[0] * z[0];
        for (int j = 1; j < n; ++j)
            s += a[j] * z[j];
        double tol = rowabs[i] * tz + primal_tol * scale[i];
        v[i] = ((s - b[i]) + tol) / scale[i];
    }
    for (int r = 0; r < k; ++r)
        v[W[r]] = INFINITY;
    int im = 0;
    for (int i = 1; i < nr; ++i)
        if (v[i] < v[im])
            im = i;
    if (nr && v[im] < 0.0)
        *add = im;
    return *drop < 0 && *add < 0;
}

/* runtime/qp_exact.py: from_working_set.  W (sorted, *k entries, capacity nr) is updated in place
 * to the optimum's active set; z (n): the optimum.  work: (n+nr)^2 + (n+nr) + nr doubles.
 * Returns 1 when a verified optimum is found, 0 otherwise. */
int gd_from_working_set(int n, const double *P, const double *c, int nr, const double *A, const double *b,
                        const double *scale, const double *rowabs, int *W, int *k, int max_iter, double primal_tol,
                        double dual_tol, double condition_limit, double *work, double *z)
{
    double *K = work, *s = work + (ptrdiff_t)(n + nr) * (n + nr), *v = s + n + nr;
    double pmax = 0.0, cmax = 0.0;
    for (int i = 0; i < n * n; ++i)
        if (fabs(P[i]) > pmax || i == 0)
            pmax = fabs(P[i]);
    for (int i = 0; i < n; ++i)
        if (fabs(c[i]) > cmax || i == 0)
            cmax = fabs(c[i]);
    for (int it = 0; it <= max_iter; ++it) {
        if (*k > nr || gd_kkt_point(n, P, c, A, b, *k, W, K, s))
            return 0;
        double zmax = fabs(s[0]);
        for (int j = 1; j < n; ++j)
            if (fabs(s[j]) > zmax)
                zmax = fabs(s[j]);
        double gscale = pmax * (double)n * zmax + cmax;
        int drop, add;
        if (verify(n, nr, A, b, scale, rowabs, W, *k, s, s + n, gscale, primal_tol, dual_tol, condition_limit, v,
                   &drop, &add)) {
            for (int j = 0; j < n; ++j)
                z[j] = s[j];
            return 1;
        }
        if (drop < 0 && add < 0)
            return 0;
        if (drop >= 0) {
            for (int i = drop; i + 1 < *k; ++i)
                W[i] = W[i + 1];
            --*k;
        } else {
            int i = *k;
            while (i > 0 && W[i - 1] > add) {
                W[i] = W[i - 1];
                --i;
            }
            W[i] = add;
            ++*k;
        }
    }
    return 0;
}
