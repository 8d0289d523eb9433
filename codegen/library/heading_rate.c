/* The heading layer's per-tick arithmetic (runtime/heading.py: HeadingCBF.__call__, fixed obstacles
 * along y = y_ref) in C, for the fast path (runtime/heading_fast.py).  Hand-written; `make codegen`
 * compiles it into generated/libheading_rate.so (codegen/library/kernels.py).
 *
 * The same operations as the Python, in the same order, so the results are the same bits
 * (tests/test_heading_rate.py):
 *   - Python's max(a, b) / min(a, b) (the first argument unless the second compares larger / smaller:
 *     a NaN is kept where Python keeps it), _clip as written there;
 *   - cos, sin, atan from the C library, as the Python layer's math.cos, math.sin, math.atan (numpy's
 *     own SIMD arctan differs from them on some machines; checked at load time by
 *     runtime/heading_fast.py, which keeps the Python layer otherwise);
 *   - the length-2 dot products of numpy: the 1-D products (v_xy @ e, (p_person - p) @ e_perp) as
 *     a0 b0 + a1 b1, and the rows d @ e of the (K, 2) obstacle offsets as numpy's BLAS computes them,
 *     which depends on K (OpenBLAS: one row a0 b0 + a1 b1, more rows fma(a0, b0, a1 b1)): `fma_rows`
 *     says which, chosen by runtime/heading_fast.py by comparing both with numpy on sample rows.
 * Compiled with the project's portable flags (x86-64 baseline: no FMA instructions, so no contraction
 * of a*b + c; fma() is the C library's correctly rounded one).
 *
 * A tick whose rows conflict (no common omega with the full margins) is solved here with the margins
 * shrunk as _shrink does (numpy's elementwise operations and max / min reductions: no sums); the least
 * violating rate (no common omega even without the margins) is left to the Python layer. */
#include <math.h>
#include <stddef.h>

static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }
static double clip(double a, double lo, double hi)
{
    a = a > lo ? a : lo;
    return a < hi ? a : hi;
}
static double np_sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : x == 0.0 ? 0.0 : x; }

/* HeadingCBF._rows of one agent (aa, ll: along and lateral, R, R1: its clearances and R + 1, M: its
 * margin) narrowed into [lo, hi] as _intersect does; every row (c, b, g, side, R, M) appended to
 * `worst` (as _intersect appends them), *nw rows so far */
static void rows(int K, const double *aa, const double *ll, const double *R, const double *R1, double M, double v,
                 const double *par, double yside, double *lo, double *hi, double *worst, int *nw)
{
    double a_min = par[0], look = par[1], k = par[2];
    int have_s = 0;
    double s_ref = 0.0;
    for (int j = 0; j < K; ++j) {
        double a = aa[j], l = ll[j];
        if (!(a > -a_min && a < look && fabs(l) < R1[j]))
            continue;
        double side;
        if (fabs(l) < 1e-3) {
            if (!have_s) {
                s_ref = np_sign(yside) * 1e-3;
                have_s = 1;
            }
            side = s_ref;
        } else {
            side = l;
        }
        double g = -k * v / py_max(a, a_min);
        double c = -2 * side * a, b = g * (side * side - R[j] * R[j]);
        double *w = worst + 6 * (*nw)++;
        w[0] = c, w[1] = b, w[2] = g, w[3] = side, w[4] = R[j], w[5] = M;
        if (fabs(c) < 1e-12)
            continue;
        if (c > 0)
            *lo = py_max(*lo, b / c);
        else
            *hi = py_min(*hi, b / c);
    }
}

/* numpy's maximum / minimum (a NaN propagates) */
static double np_max(double a, double b) { return (a >= b || isnan(a)) ? a : b; }
static double np_min(double a, double b) { return (a <= b || isnan(a)) ? a : b; }

/* runtime/heading.py: _shrink on the rows (c, b, g, side, R, M) with b_x = 0 (HeadingCBF's rows), the
 * fractions F (nf, largest first): the first fraction whose rows have a common omega in [b_lo, b_hi];
 * returns its index (lo, hi written) or -1. */
static int shrink(int nw, const double *worst, const double *F, int nf, double b_lo, double b_hi, double *lo_out,
                  double *hi_out)
{
    for (int i = 0; i < nf; ++i) {
        double lo = -INFINITY, hi = INFINITY;
        for (int r = 0; r < nw; ++r) {
            const double *w = worst + 6 * r;
            double c = w[0];
            if (!(fabs(c) >= 1e-12))
                continue;
            double Rf = w[4] - (1.0 - F[i]) * w[5];
            double bound = (w[2] * (w[3] * w[3] - Rf * Rf) + 0.0) / c;
            if (c > 0)
                lo = np_max(lo, bound);
            if (c < 0)
                hi = np_min(hi, bound);
        }
        lo = np_max(lo, b_lo);
        hi = np_min(hi, b_hi);
        if (lo <= hi) {
            *lo_out = lo;
            *hi_out = hi;
            return i;
        }
    }
    return -1;
}

/* The rows' along and lateral offsets d @ e (numpy's BLAS order, fma_rows) and the C library's
 * cos, sin, atan of x: what runtime/heading_fast.py compares with numpy and math before using gd_heading. */
void gd_heading_check(int K, const double *ob, double p0, double p1, double e0, double e1, int fma_rows,
                      double *along, int n, const double *x, double *trig)
{
    for (int j = 0; j < K; ++j) {
        double d0 = ob[2 * j] - p0, d1 = ob[2 * j + 1] - p1;
        along[j] = fma_rows ? fma(d0, e0, d1 * e1) : d0 * e0 + d1 * e1;
    }
    for (int i = 0; i < n; ++i) {
        trig[3 * i] = cos(x[i]);
        trig[3 * i + 1] = sin(x[i]);
        trig[3 * i + 2] = atan(x[i]);
    }
}

/* One call of HeadingCBF.__call__ at time t, the dog's state xd (base x, y at 0, 1; their rates at
 * nd, nd + 1) and the person's xh (NULL: none; x, y at 0, 1).
 * par: a_min, lookahead, k, omega_max, psi_max, k_psi, k_y, y_ref, person_rows, fma_rows, margin,
 *      person_margin, shrink_margins, then the 21 fractions of runtime/heading.py: _F, then psi_ff
 *      (the planned path's heading at the dog, `plan`; 0 without: psi_goal = psi_ff - atan(...)).
 * ob: K x 2 obstacle positions (row-major); R: 4 x K (R_d, R_d + 1, R_h, R_h + 1).
 * st: psi, omega, t_last, has_t, delta, has_delta, active (read; written on success), f (the fraction
 *     of the margins used, on return 2).
 * psi_out (or NULL): psi;  geo_out (or NULL): psi, omega (the leash coordinates' reference).
 * work: 3 K + 12 K doubles.  Returns 0 (st updated), 2 (st updated, the rows conflicted and were solved
 * with the margins shrunk: the caller counts it), 1 (they conflict even without the margins, or
 * shrink_margins is off: nothing written, the Python layer takes the tick). */
int gd_heading(int K, const double *ob, const double *R, const double *par, double t, const double *xd, int nd,
               const double *xh, double *st, double *work, double *psi_out, double *geo_out)
{
    double p0 = xd[0], p1 = xd[1];
    double dt = st[3] != 0.0 ? t - st[2] : 0.0;
    double psi = st[0] + st[1] * dt;
    double om_max = par[3], psi_max = par[4];
    double e0 = cos(psi), e1 = sin(psi);
    double ep0 = -e1, ep1 = e0;
    double v = py_max(xd[nd] * e0 + xd[nd + 1] * e1, 0.1);
    double b_lo = py_max(-om_max, 2.0 * (-psi_max - psi));
    double b_hi = py_min(om_max, 2.0 * (psi_max - psi));
    double lo = b_lo, hi = b_hi;
    double delta = st[4], has_delta = st[5];
    int fma_rows = par[9] != 0.0;
    double *worst = work + 3 * K;
    int nw = 0;
    if (K) {
        double *aa = work, *lat = work + K, *lh = work + 2 * K;
        for (int j = 0; j < K; ++j) {
            double d0 = ob[2 * j] - p0, d1 = ob[2 * j + 1] - p1;
            if (fma_rows) {
                aa[j] = fma(d0, e0, d1 * e1);
                lat[j] = fma(d0, ep0, d1 * ep1);
            } else {
                aa[j] = d0 * e0 + d1 * e1;
                lat[j] = d0 * ep0 + d1 * ep1;
            }
        }
        double yside = p1 - par[7] + 1e-9;
        rows(K, aa, lat, R, R + K, par[10], v, par, yside, &lo, &hi, worst, &nw);
        if (par[8] != 0.0 && xh) {
            double off = (xh[0] - p0) * ep0 + (xh[1] - p1) * ep1;
            if (has_delta == 0.0) {
                delta = off;
                has_delta = 1.0;
            } else {
                delta = delta + py_min(dt / 1.0, 1.0) * (off - delta);
            }
            for (int j = 0; j < K; ++j)
                lh[j] = lat[j] - delta;
            rows(K, aa, lh, R + 2 * K, R + 3 * K, par[11], v, par, yside, &lo, &hi, worst, &nw);
        }
    }
    double psi_goal = par[34] - atan(par[6] * (p1 - par[7]));  /* par[34]: a planned path's heading, else 0 */
    double nom = clip(par[5] * (clip(psi_goal, -psi_max, psi_max) - psi), -om_max, om_max);
    int rc = 0;
    double w;
    if (lo <= hi) {
        w = clip(nom, lo, hi);
    } else {
        /* HeadingCBF._resolve: the margins shrunk (shrink_margins); without a common omega even at
         * f = 0 the Python layer takes the tick (the least violating rate) */
        double slo, shi;
        int i = par[12] != 0.0 ? shrink(nw, worst, par + 13, 21, b_lo, py_max(b_lo, b_hi), &slo, &shi) : -1;
        if (i < 0)
            return 1;
        w = clip(nom, slo, shi);
        st[7] = par[13 + i];
        rc = 2;
    }
    st[0] = psi;
    st[1] = w;
    st[2] = t;
    st[3] = 1.0;
    st[4] = delta;
    st[5] = has_delta;
    st[6] = w != nom;
    if (psi_out)
        psi_out[0] = psi;
    if (geo_out) {
        geo_out[0] = psi;
        geo_out[1] = w;
    }
    return rc;
}

/* gd_heading with its arguments in one descriptor (the fast path's per-tick call, fewer conversions):
 * d: K, ob, R, par, xd, nd, xh (0: none), st, work, psi_out (0: none), geo_out (0: none). */
int gd_heading_d(const long long *d, double t)
{
    return gd_heading((int)d[0], (const double *)(size_t)d[1], (const double *)(size_t)d[2],
                      (const double *)(size_t)d[3], t, (const double *)(size_t)d[4], (int)d[5],
                      (const double *)(size_t)d[6], (double *)(size_t)d[7], (double *)(size_t)d[8],
                      (double *)(size_t)d[9], (double *)(size_t)d[10]);
}

/* HeadingCBF.reference of a planned path (`plan`): y_ref(x) and the planned heading at the dog's
 * x = xd[0], linear between the plan's uniform samples, written into par[7] and par[34], then the
 * tick (gd_heading_d).  The plan table: [x0, dx, n, Y[0..n-1], S[0..n-1]]; the Python's operations
 * in its order (u = (x - x0) / dx; past the end Y[n-1] and 0, before the start Y[0], S[0]; else
 * k = int(u), f = u - k, Y[k] + f (Y[k+1] - Y[k])), so the same bits. */
int gd_heading_plan_d(const long long *d, double t, const double *plan)
{
    const double *xd = (const double *)(size_t)d[4];
    double *par = (double *)(size_t)d[3];
    double x0 = plan[0], dx = plan[1];
    long n = (long)plan[2];
    const double *Y = plan + 3, *S = plan + 3 + n;
    double u = (xd[0] - x0) / dx;
    if (u >= (double)(n - 1)) {
        par[7] = Y[n - 1];
        par[34] = 0.0;
    } else if (u <= 0.0) {
        par[7] = Y[0];
        par[34] = S[0];
    } else {
        long k = (long)u;
        double f = u - (double)k;
        par[7] = Y[k] + f * (Y[k + 1] - Y[k]);
        par[34] = S[k] + f * (S[k + 1] - S[k]);
    }
    return gd_heading_d(d, t);
}
