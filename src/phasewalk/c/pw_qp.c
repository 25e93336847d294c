/* pw_qp.c — Goldfarb-Idnani dual active set for small dense QPs (see pw_qp.h).
 *
 * With H = L L' and J = L^-T (so H^-1 = J J'), and the active rows' normals N (n x q), the
 * QR factorization J'N = Q [R; 0] gives the primal step direction z = J Q2 Q2' J' n_p (the
 * part of H^-1 n_p the active rows leave free) and the multipliers' change r = R^-1 Q1' J' n_p
 * for a candidate row p. The factorization is recomputed (Householder) after every change
 * of the active set: at n = 9 that is a few hundred flops and keeps the code short.
 */
#include "pw_qp.h"
#include <math.h>

#define N_ PW_QP_MAX_N
#define K_ (2 * PW_QP_MAX_M)  /* one-sided constraints: every finite bound is one */

static int cholesky(int n, const double* H, double* L) {
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) L[i + j * N_] = 0.0;
  }
  for (int j = 0; j < n; ++j) {
    double d = H[j + j * n];
    for (int k = 0; k < j; ++k) d -= L[j + k * N_] * L[j + k * N_];
    if (!(d > 0.0)) return 0;
    d = sqrt(d);
    L[j + j * N_] = d;
    for (int i = j + 1; i < n; ++i) {
      double s = H[i + j * n];
      for (int k = 0; k < j; ++k) s -= L[i + k * N_] * L[j + k * N_];
      L[i + j * N_] = s / d;
    }
  }
  return 1;
}

/* J = L^-T (upper triangular): solve L' J = I column by column. */
static void inverse_transpose(int n, const double* L, double* J) {
  for (int c = 0; c < n; ++c) {
    for (int i = n - 1; i >= 0; --i) {
      double s = (i == c) ? 1.0 : 0.0;
      for (int k = i + 1; k < n; ++k) s -= L[k + i * N_] * J[k + c * N_];
      J[i + c * N_] = s / L[i + i * N_];
    }
  }
}

/* Normal (as a dense n-vector) and right-hand side of one-sided constraint k: n_k' a >= b_k.
 * Constraint 2i is row i's lower bound (C_i a >= l_i), 2i+1 its upper (-C_i a >= -u_i). */
static void normal(int n, int m, const double* C, int k, double* out) {
  const int i = k / 2;
  const double s = (k % 2 == 0) ? 1.0 : -1.0;
  for (int j = 0; j < n; ++j) out[j] = s * C[i + j * m];
}

static double slack(int n, int m, const double* C, const double* l, const double* u, int k,
                    const double* x) {
  const int i = k / 2;
  double cx = 0.0;
  for (int j = 0; j < n; ++j) cx += C[i + j * m] * x[j];
  return (k % 2 == 0) ? cx - l[i] : u[i] - cx;
}

/* Householder QR of D = J' N (n x q) = Q [R; 0]: R (upper q x q) in D's place, and JQ <- JQ Q
 * (the caller passes JQ = J, and gets J Q without forming Q). */
static void qr(int n, int q, double* D, double* Q) {
  for (int k = 0; k < q; ++k) {
    double norm = 0.0;
    for (int i = k; i < n; ++i) norm += D[i + k * N_] * D[i + k * N_];
    norm = sqrt(norm);
    if (norm == 0.0) continue;
    const double alpha = (D[k + k * N_] > 0.0) ? -norm : norm;
    double v[N_];
    for (int i = 0; i < n; ++i) v[i] = 0.0;
    for (int i = k; i < n; ++i) v[i] = D[i + k * N_];
    v[k] -= alpha;
    double vv = 0.0;
    for (int i = k; i < n; ++i) vv += v[i] * v[i];
    if (vv == 0.0) continue;
    for (int c = k; c < q; ++c) {  /* D <- (I - 2vv'/v'v) D */
      double s = 0.0;
      for (int i = k; i < n; ++i) s += v[i] * D[i + c * N_];
      s *= 2.0 / vv;
      for (int i = k; i < n; ++i) D[i + c * N_] -= s * v[i];
    }
    for (int r = 0; r < n; ++r) {  /* Q <- Q (I - 2vv'/v'v) */
      double s = 0.0;
      for (int i = k; i < n; ++i) s += Q[r + i * N_] * v[i];
      s *= 2.0 / vv;
      for (int i = k; i < n; ++i) Q[r + i * N_] -= s * v[i];
    }
  }
}

int pw_qp_solve(int n, int m, const double* H, const double* g, const double* C,
                const double* l, const double* u, double* x, double* lam, int* iter,
                int max_iter) {
  double L[N_ * N_], J[N_ * N_], D[N_ * N_], JQ[N_ * N_];
  double np[N_], d[N_], z[N_], r[N_], ua[N_];
  int active[N_];
  int q = 0;
  *iter = 0;
  for (int i = 0; i < m; ++i) lam[i] = 0.0;
  if (n < 1 || n > N_ || m < 0 || m > PW_QP_MAX_M) return PW_QP_BAD_SIZE;
  if (!cholesky(n, H, L)) {
    for (int j = 0; j < n; ++j) x[j] = 0.0;
    return PW_QP_NOT_CONVEX;
  }
  inverse_transpose(n, L, J);
  /* x = -J J' g, the unconstrained minimizer */
  for (int k = 0; k < n; ++k) {
    double s = 0.0;
    for (int i = 0; i <= k; ++i) s += J[i + k * N_] * g[i];  /* (J' g)_k, J upper */
    d[k] = s;
  }
  for (int i = 0; i < n; ++i) {
    double s = 0.0;
    for (int k = i; k < n; ++k) s += J[i + k * N_] * d[k];
    x[i] = -s;
  }
  int status = PW_QP_MAX_ITER;
  while (*iter < max_iter) {
    /* Most violated one-sided constraint, scaled by its row's norm. */
    int p = -1;
    double worst = 0.0;
    for (int k = 0; k < 2 * m; ++k) {
      const int i = k / 2;
      const double bound = (k % 2 == 0) ? l[i] : u[i];
      if (!isfinite(bound)) continue;
      int is_active = 0;
      for (int a = 0; a < q; ++a) is_active |= (active[a] == k);
      if (is_active) continue;
      double norm = 0.0;
      for (int j = 0; j < n; ++j) norm += C[i + j * m] * C[i + j * m];
      norm = sqrt(norm);
      if (norm == 0.0) continue;
      const double s = slack(n, m, C, l, u, k, x) / norm;
      if (s < -1e-12 * (1.0 + fabs(bound) / norm) && s < worst) {
        worst = s;
        p = k;
      }
    }
    if (p < 0) {
      status = PW_QP_SOLVED;
      break;
    }
    normal(n, m, C, p, np);
    double up = 0.0;
    for (;;) {  /* step towards satisfying p, dropping rows whose multiplier reaches 0 */
      if (++*iter > max_iter) goto done;
      for (int a = 0; a < q; ++a) {  /* D = J' N */
        double na[N_];
        normal(n, m, C, active[a], na);
        for (int k = 0; k < n; ++k) {
          double s = 0.0;
          for (int i = 0; i <= k; ++i) s += J[i + k * N_] * na[i];
          D[k + a * N_] = s;
        }
      }
      for (int j = 0; j < n * N_; ++j) JQ[j] = J[j];
      qr(n, q, D, JQ);
      for (int j = 0; j < n; ++j) {  /* d = (J Q)' n_p */
        double s = 0.0;
        for (int i = 0; i < n; ++i) s += JQ[i + j * N_] * np[i];
        d[j] = s;
      }
      for (int i = 0; i < n; ++i) {  /* z = (J Q)[:, q:] d[q:] */
        double s = 0.0;
        for (int j = q; j < n; ++j) s += JQ[i + j * N_] * d[j];
        z[i] = s;
      }
      for (int a = q - 1; a >= 0; --a) {  /* r = R^-1 d[:q] */
        double s = d[a];
        for (int b = a + 1; b < q; ++b) s -= D[a + b * N_] * r[b];
        r[a] = s / D[a + a * N_];
      }
      double t1 = INFINITY;
      int drop = -1;
      for (int a = 0; a < q; ++a) {
        if (r[a] > 0.0 && ua[a] / r[a] < t1) {
          t1 = ua[a] / r[a];
          drop = a;
        }
      }
      double zn = 0.0, zz = 0.0;
      for (int i = 0; i < n; ++i) {
        zn += z[i] * np[i];
        zz += z[i] * z[i];
      }
      const double sp = slack(n, m, C, l, u, p, x);
      const double t2 = (zz > 1e-28 && zn > 0.0) ? -sp / zn : INFINITY;
      const double t = (t1 < t2) ? t1 : t2;
      if (!isfinite(t)) {
        status = PW_QP_INFEASIBLE;
        goto done;
      }
      if (isfinite(t2)) {
        for (int i = 0; i < n; ++i) x[i] += t * z[i];
      }
      for (int a = 0; a < q; ++a) ua[a] -= t * r[a];
      up += t;
      if (t2 <= t1) {  /* full step: p joins the active set */
        active[q] = p;
        ua[q] = up;
        ++q;
        break;
      }
      for (int a = drop; a + 1 < q; ++a) {  /* partial step: drop the blocking row */
        active[a] = active[a + 1];
        ua[a] = ua[a + 1];
      }
      --q;
    }
  }
done:
  for (int a = 0; a < q; ++a) {
    const int i = active[a] / 2;
    lam[i] += (active[a] % 2 == 0) ? -ua[a] : ua[a];
  }
  return status;
}
