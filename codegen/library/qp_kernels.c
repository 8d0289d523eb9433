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

/* ------------------------------------------------------------------ the rows of one tick */
/* np.minimum: NaN if either is NaN */
static double np_minimum(double a, double b)
{
    if (isnan(a))
        return a;
    if (isnan(b))
        return b;
    return a < b ? a : b;
}

/* One agent's affine terms X (nr x (mc + 3), the columns of its own inputs, then of the leash
 * force F) in z = (u^d, F_polar): the row's first m entries are X's first m (copy_u; else 0: the
 * person's rows, whose torques are not decision variables), its last nF are X[:, mc:] E with the
 * sum over the three components of F in order. */
static void z_row(const double *X, long rs, long cs, int r, int mc, int copy_u, int m, int nF, const double *E,
                  long es_r, long es_c, double *out)
{
    for (int j = 0; j < m; ++j)
        out[j] = copy_u ? AT(X, r, j, rs, cs) : 0.0;
    for (int j = 0; j < nF; ++j) {
        double s = AT(X, r, mc, rs, cs) * AT(E, 0, j, es_r, es_c);
        for (int q = 1; q < 3; ++q)
            s += AT(X, r, mc + q, rs, cs) * AT(E, q, j, es_r, es_c);
        out[m + j] = s;
    }
}

static double dot(const double *a, const double *z, int n)
{
    double s = a[0] * z[0];
    for (int j = 1; j < n; ++j)
        s += a[j] * z[j];
    return s;
}

/* The safety QP's rows G z >= h of one tick (runtime/safety.py: SafetyQP.__call__, the same
 * operations), from the generated terms' output buffers, as described by `d` (int64, built once per
 * pair of domains by runtime/safety_fast.py):
 *   header  nz, m, nF, E, E_rs, E_cs, zb, G, h, 0
 *   contact 1, k, lambda0, Lambda, rs, cs, mc, copy_u, row0, relax
 *           (k stance feet: f_z >= f_min, mu f_z -+ f_x >= 0, mu f_z -+ f_y >= 0 per foot, in blocks
 *            of k rows; relax: h_i = min(h_i, G_i z_b), the person's rows no worse than F_b leaves them)
 *   ecbf    2, nr, A, rs, cs, b, mc, copy_u, row0, 0          (G = A in z, h = -b)
 *   end     0
 * Rows not named (the leash-force octagon) are left as they are. */
void gd_qp_rows(const long long *d, double mu, double f_min)
{
    int nz = (int)d[0], m = (int)d[1], nF = (int)d[2];
    const double *E = (const double *)(size_t)d[3];
    long er = (long)d[4], ec = (long)d[5];
    const double *zb = (const double *)(size_t)d[6];
    double *G = (double *)(size_t)d[7], *h = (double *)(size_t)d[8];
    const long long *op = d + 10;
    double L[3][64];
    while (op[0] != 0) {
        if (op[0] == 1) {
            int k = (int)op[1];
            const double *l0 = (const double *)(size_t)op[2], *Lam = (const double *)(size_t)op[3];
            long rs = (long)op[4], cs = (long)op[5];
            int mc = (int)op[6], copy_u = (int)op[7], row0 = (int)op[8], relax = (int)op[9];
            for (int i = 0; i < k; ++i) {
                for (int a = 0; a < 3; ++a)
                    z_row(Lam, rs, cs, 3 * i + a, mc, copy_u, m, nF, E, er, ec, L[a]);
                double *g[5];
                for (int b = 0; b < 5; ++b)
                    g[b] = G + (ptrdiff_t)(row0 + b * k + i) * nz;
                for (int j = 0; j < nz; ++j) {
                    double fx = L[0][j], fy = L[1][j], fz = L[2][j], t = mu * fz;
                    g[0][j] = fz;
                    g[1][j] = t - fx;
                    g[2][j] = t + fx;
                    g[3][j] = t - fy;
                    g[4][j] = t + fy;
                }
                double lx = l0[3 * i], ly = l0[3 * i + 1], lz = l0[3 * i + 2], t = mu * lz;
                h[row0 + i] = f_min - lz;
                h[row0 + k + i] = -(t - lx);
                h[row0 + 2 * k + i] = -(t + lx);
                h[row0 + 3 * k + i] = -(t - ly);
                h[row0 + 4 * k + i] = -(t + ly);
            }
            if (relax)
                for (int r = row0; r < row0 + 5 * k; ++r)
                    h[r] = np_minimum(h[r], dot(G + (ptrdiff_t)r * nz, zb, nz));
        } else {
            int nr = (int)op[1];
            const double *A = (const double *)(size_t)op[2], *b = (const double *)(size_t)op[5];
            long rs = (long)op[3], cs = (long)op[4];
            int mc = (int)op[6], copy_u = (int)op[7], row0 = (int)op[8];
            for (int r = 0; r < nr; ++r) {
                z_row(A, rs, cs, r, mc, copy_u, m, nF, E, er, ec, G + (ptrdiff_t)(row0 + r) * nz);
                h[row0 + r] = -b[r];
            }
        }
        op += 10;
    }
}

/* SafetyQP._shortcut's test: z_b within the bounds and G z_b - h >= 0 (the sum in order).  Returns 1
 * when z_b is the solution; *n_viol: the number of rows with G_i z_b - h_i < 0. */
int gd_qp_shortcut(int R, int nz, const double *G, const double *h, const double *zb, const double *xl,
                   const double *xu, int *n_viol)
{
    int inside = 1;
    for (int j = 0; j < nz; ++j)
        if (!(zb[j] >= xl[j]) || !(zb[j] <= xu[j]))
            inside = 0;
    int nv = 0, ok = 1;
    for (int i = 0; i < R; ++i) {
        double v = dot(G + (ptrdiff_t)i * nz, zb, nz) - h[i];
        if (v < 0.0)
            ++nv;
        if (!(v >= 0.0))
            ok = 0;
    }
    *n_viol = nv;
    return inside && ok;
}

/* ------------------------------------------------------------------ the checks of one tick */
typedef int (*casadi_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

/* numpy's min of a column (NaN if any entry is NaN) and the row of its first minimum */
static double col_min(const double *D, int P, int k, int *row)
{
    double best = D[(ptrdiff_t)k * P];
    *row = 0;
    if (isnan(best))
        return best;
    for (int i = 1; i < P; ++i) {
        double v = D[(ptrdiff_t)k * P + i];
        if (isnan(v))
            return v;
        if (v < best) {
            best = v;
            *row = i;
        }
    }
    return best;
}

/* The safety tick's checks after the terms (runtime/safety_fast.py: FastTick), in one call:
 *   1. the generated functions listed in d (the ECBF blocks and contact checks of both agents:
 *      pointer, then the addresses of their arg, res, iw, w arrays), in order;
 *   2. worst: the smallest of the listed `worst` outputs (Python's min: a NaN is never taken);
 *   3. per agent, the smallest distance of its critical points to the obstacles' edges (numpy's
 *      D.min(axis=0), argmin, then the row's argmin: NaN handled as numpy does);
 *   4. inside: z_b within the bounds, and the leash force's octagon with the rounding margin.
 * d: n_fn, (fn, arg, res, iw, w) x n_fn, n_worst, (address) x n_worst, n_agents, (dist, P, K) x n_agents,
 *    zb, xl, xu, nz, m, nF.   c: c8, tol.   out: worst, inside, (min, obstacle, point) x n_agents.
 * Returns 0, or 1 + the index of a generated function that failed. */
int gd_tick_checks(const long long *d, const double *c, double *out)
{
    const long long *p = d;
    int n_fn = (int)*p++;
    for (int f = 0; f < n_fn; ++f, p += 5) {
        casadi_fn fn = (casadi_fn)(size_t)p[0];
        if (fn((const double **)(size_t)p[1], (double **)(size_t)p[2], (long long *)(size_t)p[3], (double *)(size_t)p[4], 0))
            return 1 + f;
    }
    int n_worst = (int)*p++;
    double worst = INFINITY;
    for (int k = 0; k < n_worst; ++k) {
        double v = *(const double *)(size_t)*p++;
        if (v < worst)
            worst = v;
    }
    out[0] = worst;
    int n_ag = (int)*p++;
    for (int a = 0; a < n_ag; ++a, p += 3) {
        const double *D = (const double *)(size_t)p[0];
        int P = (int)p[1], K = (int)p[2];
        int bk = 0, bi = 0, row;
        double best = K ? col_min(D, P, 0, &bi) : INFINITY;
        for (int k = 1; k < K && !isnan(best); ++k) {
            double v = col_min(D, P, k, &row);
            if (isnan(v) || v < best) {
                best = v;
                bk = k;
                bi = row;
            }
        }
        out[2 + 3 * a] = best;
        out[3 + 3 * a] = bk;
        out[4 + 3 * a] = bi;
    }
    const double *zb = (const double *)(size_t)p[0], *xl = (const double *)(size_t)p[1],
                 *xu = (const double *)(size_t)p[2];
    int nz = (int)p[3], m = (int)p[4], nF = (int)p[5];
    int inside = 1;
    for (int j = 0; j < nz; ++j)
        if (!(zb[j] >= xl[j]) || !(zb[j] <= xu[j]))
            inside = 0;
    if (inside && nF) {
        double s = fabs(zb[m]) + fabs(zb[m + 1]);
        inside = s * 0.7071067811865476 < c[0] - c[1] * (c[0] + s + 1.0);
    }
    out[1] = inside;
    return 0;
}

/* ------------------------------------------------------------------ the simulator's tick */
/* Python's min over a list of indices (the first, then every smaller one: a NaN is never taken
 * after the first) */
static double py_min(const double *v, long stride, const long long *idx, int n)
{
    double m = v[(ptrdiff_t)idx[0] * stride];
    for (int i = 1; i < n; ++i) {
        double x = v[(ptrdiff_t)idx[i] * stride];
        if (x < m)
            m = x;
    }
    return m;
}

/* One agent's compiled RK4 step (step_<set>) and the conservative test of its outgoing guards
 * (runtime/sim_fast.py: FastLoop._tick, the same comparisons).  The step's inputs x, anchors and h
 * are written here (u and F by the caller), its start-of-step forces copied into the log row.
 * d: fn, arg, res, iw, w, x_in, nx, anchors_in, nfeet, h_in, lam_start, nlam, feet_p, stats, lam_end,
 *    n_guards, (kind, n_idx, i0, i1, i2, i3) x n_guards, then the tail: x_end, gv, timed, rep (gd_tick_agents),
 *    sp, push, u_in, F_in, m: a plant scaled by s and pushed (runtime/variations.py: ScaledPlant.step, the
 *    same operations; sp = 0: a plain plant): sp = (s, sign), F_in <- F_in + sign push, then for s != 1
 *    u_in <- u_in / s, F_in <- F_in / s before the step, and the step's lam_start, lam_end, stats[1] times s
 *    after it;   gv: the guards' values (phase end, duration).
 * kinds: 0 height (the landing feet's lowest point above the ground), 1 phase (theta below its end),
 * 2 force (the leaving feet push at the start and the end of the step), 3 time (the designed end after
 * this tick).  Returns 0 when no guard can have been crossed, 1 when one may have, -1 when the
 * generated step failed. */
int gd_step_guards(const long long *d, const double *gv, const double *x, const double *anchors, long a_rs,
                   long a_cs, double h, double t_in_domain, double *lam_log)
{
    casadi_fn fn = (casadi_fn)(size_t)d[0];
    double *x_in = (double *)(size_t)d[5], *a_in = (double *)(size_t)d[7], *h_in = (double *)(size_t)d[9];
    int nx = (int)d[6], nf = (int)d[8], nlam = (int)d[11];
    const double *lam_start = (const double *)(size_t)d[10], *feet_p = (const double *)(size_t)d[12],
                 *stats = (const double *)(size_t)d[13], *lam_end = (const double *)(size_t)d[14];
    for (int i = 0; i < nx; ++i)
        x_in[i] = x[i];
    for (int f = 0; f < nf; ++f)
        for (int r = 0; r < 3; ++r)
            a_in[r + 3 * f] = AT(anchors, r, f, a_rs, a_cs);
    h_in[0] = h;
    int ng = (int)d[15];
    const long long *tail = d + 16 + 6 * ng;
    const double *sp = (const double *)(size_t)tail[4];
    double s = 1.0;
    if (sp) {
        const double *push = (const double *)(size_t)tail[5];
        double *u_in = (double *)(size_t)tail[6], *F_in = (double *)(size_t)tail[7];
        int m = (int)tail[8];
        double sign = sp[1];
        s = sp[0];
        for (int i = 0; i < 3; ++i)
            F_in[i] = F_in[i] + sign * push[i];
        if (s != 1.0) {
            for (int j = 0; j < m; ++j)
                u_in[j] = u_in[j] / s;
            for (int i = 0; i < 3; ++i)
                F_in[i] = F_in[i] / s;
        }
    }
    if (fn((const double **)(size_t)d[1], (double **)(size_t)d[2], (long long *)(size_t)d[3], (double *)(size_t)d[4], 0))
        return -1;
    if (s != 1.0) {
        double *ls = (double *)lam_start, *le = (double *)lam_end;
        for (int i = 0; i < nlam; ++i) {
            ls[i] *= s;
            le[i] *= s;
        }
        ((double *)stats)[1] *= s;
    }
    for (int i = 0; i < nlam; ++i)
        lam_log[i] = lam_start[i];
    const long long *g = d + 16;
    for (int k = 0; k < ng; ++k, g += 6) {
        int kind = (int)g[0], n = (int)g[1];
        if (kind == 0) {
            if (py_min(feet_p + 2, 3, g + 2, n) > 0.0)
                continue;
        } else if (kind == 1) {
            if (gv[k] - stats[6] > 0.0)
                continue;
        } else if (kind == 2) {
            if (py_min(lam_start, 1, g + 2, n) > 0.0 && py_min(lam_end, 1, g + 2, n) > 0.0)
                continue;
        } else if (gv[k] - t_in_domain > h) {
            continue;
        }
        return 1;
    }
    return 0;
}

/* The whole simulator tick without an event, every agent (runtime/sim_fast.py: FastLoop._tick):
 *   1. per agent, gd_step_guards (its step, the start-of-step forces into the log row k, its guard
 *      tests); a guard that may have fired ends the call (return 1, and out[na] = the number of agents
 *      stepped: their steps' outputs are the reference tick's first steps, which it takes from there);
 *   2. per agent, the tests by which the reference's Simulator._accept does nothing but take the step:
 *      no report (the lowest swing foot above -penetration_tol and -ground_stop, and the smallest stance
 *      normal force and the largest friction ratio within their tolerances, or else no stance foot that
 *      _report would note: would_report), no designed touchdown overdue (tau <= 1 on every timed edge), no
 *      projection (drift <= drift_tol, or projection off), a finite state, the base above its fall
 *      height, the speed within its limit; when one fails for any agent nothing is taken (return 2:
 *      the reference's _accept takes every agent's step, in order);
 *   3. otherwise every agent's step is taken as _accept takes it: x <- the step's end state, armed |=
 *      the feet above arm_height, the drift into its log slot (row min(k + 1, N - 1)); theta into out.
 * The comparisons are the reference's, in the same form (a NaN fails them as it does in Python).
 * rec (na x 10): desc (the agent's domain, gd_step_guards' layout followed by x_end, gv, timed: doubles
 *   n, then (phase_start, phase_end) x n, rep: would_report's), x, anchors, a_rs, a_cs, lam log, its row stride (bytes),
 *   armed (bytes), drift log, its length.
 * dv (na x 2): t_enter (the agent's time in its domain is t - t_enter), fall height (-inf: none).
 * gp: (unused), negative_force_tol, friction_mu, penetration_tol, drift_tol, project, max_speed, arm_height,
 *   slip_tol, ground_stop.
 * lg: gd_log_row's descriptor, whose row k it writes first (Simulator.run's writes before the tick), or NULL;
 * h, t: the tick's length and start time.
 * out: na + 1 doubles.  Returns 0, 1, 2, or -1 - the index of the agent whose generated step failed. */
/* Whether Simulator._report notes a stance foot (its loop over the contacts, the same tests):
 * a foot that is not leaving pulling harder than negative_force_tol, or slipping (f_z > 0 and
 * hypot(f_x, f_y) > mu f_z + slip_tol).  rep: n contacts, then 1.0 per leaving foot (a force guard). */
static int would_report(const double *rep, const double *lam, const double *gp)
{
    int nc = (int)rep[0];
    for (int i = 0; i < nc; ++i) {
        double fz = lam[3 * i + 2];
        if (rep[1 + i] == 0.0 && fz < -gp[1])
            return 1;
        double ft = hypot(lam[3 * i], lam[3 * i + 1]);
        if (fz > 0 && ft > gp[2] * fz + gp[8])
            return 1;
    }
    return 0;
}

void gd_log_row(const long long *lg, long k);

int gd_tick_agents(int na, const long long *rec, const double *dv, const double *gp, double *out, long k,
                   const long long *lg, double h, double t)
{
    if (lg)
        gd_log_row(lg, k);
    for (int a = 0; a < na; ++a) {
        const long long *r = rec + 10 * a;
        const long long *d = (const long long *)(size_t)r[0];
        const long long *tail = d + 16 + 6 * d[15];
        int rc = gd_step_guards(d, (const double *)(size_t)tail[1], (const double *)(size_t)r[1],
                                (const double *)(size_t)r[2], (long)r[3], (long)r[4], h, t - dv[2 * a],
                                (double *)((char *)(size_t)r[5] + (ptrdiff_t)k * r[6]));
        if (rc < 0)
            return -1 - a;
        if (rc) {
            out[na] = a + 1;
            return 1;
        }
    }
    for (int a = 0; a < na; ++a) {
        const long long *r = rec + 10 * a;
        const long long *d = (const long long *)(size_t)r[0];
        const long long *tail = d + 16 + 6 * d[15];
        const double *stats = (const double *)(size_t)d[13], *x_end = (const double *)(size_t)tail[0];
        double drift = stats[0], fmin = stats[1], ratio = stats[2], zmin = stats[3], sx = stats[4], vmax = stats[5];
        double theta = stats[6];
        if (zmin < -gp[3] || zmin < -gp[9])
            return 2;
        if ((fmin < -gp[1] || ratio > gp[2]) && would_report((const double *)(size_t)tail[3],
                                                             (const double *)(size_t)d[14], gp))
            return 2;
        const double *tm = (const double *)(size_t)tail[2];
        int nt = (int)tm[0];
        for (int e = 0; e < nt; ++e) {
            double ps = tm[1 + 2 * e], pe = tm[2 + 2 * e];
            if ((theta - ps) / (pe - ps) > 1.0)
                return 2;
        }
        if (gp[5] != 0.0 && drift > gp[4])
            return 2;
        if (!isfinite(sx))
            return 2;
        if (x_end[2] < dv[2 * a + 1])
            return 2;
        if (vmax > gp[6])
            return 2;
    }
    for (int a = 0; a < na; ++a) {
        const long long *r = rec + 10 * a;
        const long long *d = (const long long *)(size_t)r[0];
        const long long *tail = d + 16 + 6 * d[15];
        const double *stats = (const double *)(size_t)d[13], *feet_p = (const double *)(size_t)d[12];
        const double *x_end = (const double *)(size_t)tail[0];
        double *x = (double *)(size_t)r[1];
        unsigned char *armed = (unsigned char *)(size_t)r[7];
        int nx = (int)d[6], nf = (int)d[8];
        for (int i = 0; i < nx; ++i)
            x[i] = x_end[i];
        for (int f = 0; f < nf; ++f)
            if (feet_p[2 + 3 * f] > gp[7])
                armed[f] = 1;
        long nd = (long)r[9], slot = k + 1 < nd - 1 ? k + 1 : nd - 1;
        ((double *)(size_t)r[8])[slot] = stats[0];
        out[a] = stats[6];
    }
    return 0;
}

/* HZDController.shift_rows for one row r of a domain's Bezier coefficients (runtime/hzd.py; the fast
 * safety tick's heading reference): shift[r] = value and, for every coefficient j,
 * buf[r, j] = alpha*[r, j] + value, or (alpha*[r, j] + alpha_c[r, j]) + value when the domain's outputs
 * are corrected (np.add(a0, corr, out=b); b += value): the same operations, elementwise.
 * d: buf, its strides (doubles), alpha*, its strides, alpha_c, its strides, shift, r, the number of
 * coefficients. */
void gd_shift_row(const long long *d, double value, int corrected)
{
    double *buf = (double *)(size_t)d[0];
    const double *a0 = (const double *)(size_t)d[3], *corr = (const double *)(size_t)d[6];
    long r = (long)d[10], n = (long)d[11];
    ((double *)(size_t)d[9])[r] = value;
    for (long j = 0; j < n; ++j) {
        double a = a0[r * d[4] + j * d[5]];
        if (corrected)
            a = a + corr[r * d[7] + j * d[8]];
        buf[r * d[1] + j * d[2]] = a + value;
    }
}

/* Row k of the simulation log as Simulator.run writes it before a tick (the same copies: runtime/sim_fast.py,
 * FastLoop.log_rows): per agent its state x into its log row, the step's input u (the controller's
 * input for the agent, copied there by the tick) into the u log, the domain's number into the int16
 * domain log; the leash force (agent 0's step input F) into the F log and into the other agents' step
 * inputs F; the controller's channels, one after the other, into the channel block's row.
 * lg: na, then per agent 9: x, nx, x log (row k at + k * stride bytes), its row stride, u, m, u log,
 *   its stride, domain log (int16, contiguous); then per agent its domain's number; then per agent
 *   its step's input F; then the F log, its stride; then nchan, the channel block, its row stride, and
 *   per channel its address and size. */
void gd_log_row(const long long *lg, long k)
{
    int na = (int)lg[0];
    const long long *a = lg + 1, *dom = lg + 1 + 9 * na, *Fa = dom + na, *f = Fa + na, *c = f + 2;
    for (int i = 0; i < na; ++i, a += 9) {
        const double *x = (const double *)(size_t)a[0], *u = (const double *)(size_t)a[4];
        double *xl = (double *)((char *)(size_t)a[2] + (ptrdiff_t)k * a[3]);
        double *ul = (double *)((char *)(size_t)a[6] + (ptrdiff_t)k * a[7]);
        for (long j = 0; j < a[1]; ++j)
            xl[j] = x[j];
        for (long j = 0; j < a[5]; ++j)
            ul[j] = u[j];
        ((short *)(size_t)a[8])[k] = (short)dom[i];
    }
    const double *F = (const double *)(size_t)Fa[0];
    for (int i = 1; i < na; ++i) {
        double *Fi = (double *)(size_t)Fa[i];
        if (Fi != F) {
            Fi[0] = F[0];
            Fi[1] = F[1];
            Fi[2] = F[2];
        }
    }
    double *Fl = (double *)((char *)(size_t)f[0] + (ptrdiff_t)k * f[1]);
    Fl[0] = F[0];
    Fl[1] = F[1];
    Fl[2] = F[2];
    long nc = (long)c[0];
    double *row = (double *)((char *)(size_t)c[1] + (ptrdiff_t)k * c[2]);
    const long long *ch = c + 3;
    for (long j = 0; j < nc; ++j) {
        const double *v = (const double *)(size_t)ch[2 * j];
        for (long i = 0; i < ch[2 * j + 1]; ++i)
            *row++ = v[i];
    }
}

/* ------------------------------------------------------------------ the safety tick's terms, in one call */
/* numpy's products of the tick (runtime/safety_fast.py), in the order this machine's OpenBLAS forms
 * them for these shapes and layouts (checked against numpy at start by FastTick: gd_products_check):
 *   G1E = Gamma1 @ E   (m x 3 and 3 x 2, column-major; G1E row-major): fma chain over k;
 *   G1E @ F_b          (m x 2 row-major): fma(g0, f0, g1 f1);
 *   F = E @ z_F        (3 x 2 column-major): e0 z0 + e1 z1;
 *   Gamma1^h @ F       (m_h x 3 column-major, np.dot): ((g0 f0 + g1 f1) + g2 f2). */
static void g1e_product(int m, const double *g1, const double *E, double *G1E)
{
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < 2; ++j) {
            double s = g1[i] * E[3 * j];
            s = fma(g1[i + m], E[1 + 3 * j], s);
            s = fma(g1[i + 2 * m], E[2 + 3 * j], s);
            G1E[2 * i + j] = s;
        }
}

static void zb_from(int m, const double *g0, const double *G1E, const double *Fb, double *zb)
{
    double f0 = Fb[0], f1 = Fb[1];
    for (int i = 0; i < m; ++i)
        zb[i] = g0[i] + fma(G1E[2 * i], f0, G1E[2 * i + 1] * f1);
    zb[m] = f0;
    zb[m + 1] = f1;
}

static void force_from(const double *E, const double *zF, double *F)
{
    for (int r = 0; r < 3; ++r)
        F[r] = E[r] * zF[0] + E[r + 3] * zF[1];
}

/* HZDController.law without its saturation: u = Gamma1 F + Gamma0; returns 1 when a joint is over its
 * limit (the Python law then counts and clips) */
static int hzd_law(int mh, const double *g0, const double *g1, const double *F, const double *limit, double *u)
{
    int over = 0;
    for (int i = 0; i < mh; ++i) {
        double s = g1[i] * F[0] + g1[i + mh] * F[1];
        s += g1[i + 2 * mh] * F[2];
        u[i] = s + g0[i];
        if (fabs(u[i]) > limit[i])
            over = 1;
    }
    return over;
}

/* SafetyQP's logged torque change |u^d - z_b[:m] - G1E (z_F - F_b)| (np.linalg.norm: the squares summed
 * in order, then sqrt) */
static double torque_change(int m, const double *z, const double *zb, const double *G1E, const double *Fb)
{
    double dz0 = z[m] - Fb[0], dz1 = z[m + 1] - Fb[1], s = 0.0;
    for (int i = 0; i < m; ++i) {
        double x = (z[i] - zb[i]) - fma(G1E[2 * i], dz0, G1E[2 * i + 1] * dz1);
        s = i ? s + x * x : x * x;
    }
    return sqrt(s);
}

/* The products above on given arrays (FastTick compares them with numpy's before using gd_tick_terms) */
void gd_products_check(int m, int mh, const double *g1, const double *E, const double *g0, const double *Fb,
                       const double *zF, const double *g0h, const double *g1h, const double *Fh, const double *limit,
                       double *G1E, double *zb, double *F, double *u, const double *z, double *uc)
{
    g1e_product(m, g1, E, G1E);
    zb_from(m, g0, G1E, Fb, zb);
    force_from(E, zF, F);
    hzd_law(mh, g0h, g1h, Fh, limit, u);
    uc[0] = torque_change(m, z, zb, G1E, Fb);
}

static int call_fn(const long long *c)
{
    casadi_fn fn = (casadi_fn)(size_t)c[0];
    return fn((const double **)(size_t)c[1], (double **)(size_t)c[2], (long long *)(size_t)c[3], (double *)(size_t)c[4], 0);
}

/* One safety tick of the leashed pair up to the QP (runtime/safety_fast.py: FastTick, the same
 * operations): the dog's and the person's fused terms at their states, the leash coordinates and F_b
 * (leash_terms, its points read from the terms' outputs), G1E = Gamma1 E, z_b = (Gamma0 + G1E F_b, F_b),
 * then gd_tick_checks; when its exact shortcut test decides the tick (worst > 0 and z_b inside) and
 * `law` is set, also F = E F_b and the person's u = Gamma1^h F + Gamma0^h.
 * d: dog terms (fn, arg, res, iw, w), q_in, dq_in, n_d; person terms (5), q_in, dq_in, n_h;
 *    leash_terms (5), its argument array, head_p, head_v, hand_p, hand_v;
 *    Gamma1, E, F_polar, Gamma0, m, G1E, zb; checks (d, c, out); law, Gamma0^h, Gamma1^h, limit^h, m_h, u^h, F.
 * Returns -1 - k when the k-th generated call failed (0 dog, 1 person, 2 leash, 3 + j the checks' j-th),
 * 0 (the rows are needed), 1 (the shortcut: z = z_b, F and u^h written), 2 (the shortcut, the person's
 * u over a limit: its law's saturation is left to Python). */
int gd_tick_terms(const long long *d, const double *xd, const double *xh)
{
    const long long *p = d;
    for (int a = 0; a < 2; ++a, p += 8) {
        const double *x = a ? xh : xd;
        double *q = (double *)(size_t)p[5], *dq = (double *)(size_t)p[6];
        int n = (int)p[7];
        for (int i = 0; i < n; ++i) {
            q[i] = x[i];
            dq[i] = x[n + i];
        }
        if (call_fn(p))
            return -1 - a;
    }
    const double **larg = (const double **)(size_t)p[5];
    for (int k = 0; k < 4; ++k)
        larg[k] = (const double *)(size_t)p[6 + k];
    if (call_fn(p))
        return -3;
    p += 10;
    const double *g1 = (const double *)(size_t)p[0], *E = (const double *)(size_t)p[1],
                 *Fp = (const double *)(size_t)p[2], *g0 = (const double *)(size_t)p[3];
    int m = (int)p[4];
    double *G1E = (double *)(size_t)p[5], *zb = (double *)(size_t)p[6];
    g1e_product(m, g1, E, G1E);
    zb_from(m, g0, G1E, Fp, zb);
    p += 7;
    double *out = (double *)(size_t)p[2];
    int rc = gd_tick_checks((const long long *)(size_t)p[0], (const double *)(size_t)p[1], out);
    if (rc)
        return -3 - rc;
    p += 3;
    if (!p[0] || !(out[0] > 0.0 && out[1] > 0.0))
        return 0;
    double *F = (double *)(size_t)p[6];
    force_from(E, zb + m, F);
    return 1 + hzd_law((int)p[4], (const double *)(size_t)p[1], (const double *)(size_t)p[2], F,
                       (const double *)(size_t)p[3], (double *)(size_t)p[5]);
}

/* ------------------------------------------------------------------ an HZD controller's tick */
/* HZDController.__call__(domain, x, F) after its apply_heading (runtime/per_agent_fast.py): the state
 * into its control_<set> function, the call, u = Gamma1 F + Gamma0 (hzd_law, numpy's np.dot order).
 * d: control fn (fn, arg, res, iw, w), q_in, dq_in, n, Gamma0, Gamma1, limit, m, u.
 * Returns -1 (the generated call failed), 0, or 1 (a joint over its limit: the Python law saturates). */
int gd_hzd_tick(const long long *d, const double *x, const double *F)
{
    double *q = (double *)(size_t)d[5], *dq = (double *)(size_t)d[6];
    int n = (int)d[7];
    for (int i = 0; i < n; ++i) {
        q[i] = x[i];
        dq[i] = x[n + i];
    }
    if (call_fn(d))
        return -1;
    return hzd_law((int)d[11], (const double *)(size_t)d[8], (const double *)(size_t)d[9], F,
                   (const double *)(size_t)d[10], (double *)(size_t)d[12]);
}

/* ------------------------------------------------------------------ an active tick of the safety QP */
/* The QP of a tick whose rows the checks could not rule out (runtime/safety_fast.py: FastTick._solve
 * with SafetyQP._solve_active, the same calls in the same order): the rows (gd_qp_rows), the exact
 * shortcut test (gd_qp_shortcut), the cost (gd_qp_cost), the canonical rows (gd_rows_load) and the
 * exact optimum from the working-set guess W (gd_from_working_set; none when *k < 0).
 * d: rows descriptor; R, nz, G, h, zb, xl, xu, n_viol (int *); m, nF, nout, A, a_rs, a_cs, W, paper,
 *    G1E, g_rs, g_cs, g0, Fb, cost work, P, c; nr, rows A, b, scale, rowabs; W (int *), k (int *),
 *    max_iter, work, z.
 * dv: mu, f_min, eps, w2, primal_tol, dual_tol, condition_limit.
 * Returns 1 (z_b is the solution), 2 (the optimum from W: z, W, k written), 3 (P, c and the rows are
 * written, the optimum is not found from W: the caller goes on with PIQP). */
int gd_active_tick(const long long *d, const double *dv)
{
#define PD(i) ((const double *)(size_t)d[i])
#define WD(i) ((double *)(size_t)d[i])
    gd_qp_rows((const long long *)(size_t)d[0], dv[0], dv[1]);
    int R = (int)d[1], nz = (int)d[2];
    if (gd_qp_shortcut(R, nz, PD(3), PD(4), PD(5), PD(6), PD(7), (int *)(size_t)d[8]))
        return 1;
    gd_qp_cost((int)d[9], (int)d[10], (int)d[11], PD(12), (long)d[13], (long)d[14], PD(15), dv[2], (int)d[16],
               PD(17), (long)d[18], (long)d[19], PD(20), PD(21), dv[3], WD(22), WD(23), WD(24));
    int nr = (int)d[25];
    gd_rows_load(nz, R, PD(3), nz, 1, PD(4), PD(6), PD(7), WD(26), WD(27), WD(28), WD(29));
    int *k = (int *)(size_t)d[31];
    if (*k < 0)
        return 3;
    if (gd_from_working_set(nz, PD(23), PD(24), nr, PD(26), PD(27), PD(28), PD(29), (int *)(size_t)d[30], k,
                            (int)d[32], dv[4], dv[5], dv[6], WD(33), WD(34)))
        return 2;
    return 3;
#undef PD
#undef WD
}

/* The output of a tick whose QP was solved (runtime/safety_fast.py: FastTick, the same operations):
 * F = E z_F, SafetyQP's torque change, the person's u = Gamma1^h F + Gamma0^h (hzd_law).
 * d: E, m, m_h, z, zb, G1E, F_b, torque change (out), F (out), Gamma0^h, Gamma1^h, limit^h, u^h (out).
 * Returns 1 when a joint of the person is over its limit (its Python law saturates), else 0. */
int gd_tick_output(const long long *d)
{
#define PD(i) ((const double *)(size_t)d[i])
    int m = (int)d[1], mh = (int)d[2];
    double *F = (double *)(size_t)d[8];
    force_from(PD(0), PD(3) + m, F);
    *(double *)(size_t)d[7] = torque_change(m, PD(3), PD(4), PD(5), PD(6));
    return hzd_law(mh, PD(9), PD(10), F, PD(11), (double *)(size_t)d[12]);
#undef PD
}
