/* pw_tick.c — the control tick (pw_tick.h) and its CasADi external entry points
 * pw_tick_left / pw_tick_right, which Python loads with casadi.external
 * (phasewalk.control.tick.OneCallTick). */
#include "pw_tick.h"
#include "pw_tick_data.h"  /* cqp_data_left, cqp_data_right, step_outputs (CasADi) */
#include <math.h>
#include <string.h>

typedef int (*pw_data_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);

static int all_finite(const double* x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

int pw_tick(int stance, const pw_tick_input* in, pw_tick_output* out, pw_tick_work* wk) {
  memset(out, 0, sizeof(*out));
  if (stance != PW_TICK_LEFT && stance != PW_TICK_RIGHT) return out->status = PW_TICK_BAD_STANCE;
  if (!all_finite(&in->q[0], (int)(sizeof(*in) / sizeof(double))) || !(in->support > 0.0) ||
      in->support > 1.0)
    return out->status = PW_TICK_BAD_INPUT;
  const pw_data_fn data = (stance == PW_TICK_LEFT) ? cqp_data_left : cqp_data_right;
  wk->arg[0] = in->q;  wk->arg[1] = in->v;  wk->arg[2] = in->p;  wk->arg[3] = in->dp;
  wk->arg[4] = in->ddp; wk->arg[5] = in->kp; wk->arg[6] = in->kd; wk->arg[7] = &in->reg;
  wk->arg[8] = &in->support;
  wk->res[0] = wk->H;  wk->res[1] = wk->g;  wk->res[2] = wk->C;  wk->res[3] = wk->l;
  wk->res[4] = wk->u;  wk->res[5] = wk->x0; wk->res[6] = wk->N;  wk->res[7] = out->y;
  wk->res[8] = out->dy; wk->res[9] = wk->target;
  if (data(wk->arg, wk->res, (casadi_int*)wk->iw, wk->w, 0)) return out->status = PW_TICK_DATA_FAILED;
  int iters = 0;
  const int status = pw_qp_solve(9, PW_TICK_ROWS, wk->H, wk->g, wk->C, wk->l, wk->u, wk->a,
                                 out->lam, &iters, PW_TICK_MAX_ITER);
  double x[24];
  for (int i = 0; i < 24; ++i) {  /* x = x0 + N a (N column-major 24 x 9) */
    double s = wk->x0[i];
    for (int j = 0; j < 9; ++j) s += wk->N[i + 24 * j] * wk->a[j];
    x[i] = s;
  }
  memcpy(out->vdot, x, 12 * sizeof(double));
  memcpy(out->tau, x + 12, 6 * sizeof(double));
  memcpy(out->tau_ankle, x + 18, 3 * sizeof(double));
  memcpy(out->force, x + 21, 3 * sizeof(double));
  double r2 = 0.0;
  for (int j = 0; j < 9; ++j) r2 += (wk->a[j] - wk->target[j]) * (wk->a[j] - wk->target[j]);
  out->residual = sqrt(r2);
  out->iterations = iters;
  return out->status = status;
}

static int eval_reference(double t, const double* theta, double* p, double* dp, double* ddp,
                          pw_tick_work* wk) {
  wk->arg[0] = &t;
  wk->arg[1] = theta;
  wk->res[0] = p;
  wk->res[1] = dp;
  wk->res[2] = ddp;
  return step_outputs(wk->arg, wk->res, (casadi_int*)wk->iw, wk->w, 0);
}

int pw_tick_at(int stance, const pw_tick_reference* ref, pw_tick_input* in,
               pw_tick_output* out, pw_tick_work* wk) {
  if (!all_finite(&ref->t, 3 + PW_TICK_N_THETA)) {
    memset(out, 0, sizeof(*out));
    return out->status = PW_TICK_BAD_INPUT;
  }
  const double lo = ref->t_start, hi = ref->t_end - PW_TICK_EDGE, t = ref->t;
  if (lo <= t && t <= hi) {
    if (eval_reference(t, ref->theta, in->p, in->dp, in->ddp, wk)) {
      memset(out, 0, sizeof(*out));
      return out->status = PW_TICK_DATA_FAILED;
    }
  } else {
    const double edge = (t > hi) ? hi : lo;
    if (eval_reference(edge, ref->theta, in->p, in->dp, in->ddp, wk)) {
      memset(out, 0, sizeof(*out));
      return out->status = PW_TICK_DATA_FAILED;
    }
    for (int i = 0; i < 9; ++i) {
      in->p[i] += in->dp[i] * (t - edge);
      in->ddp[i] = 0.0;
    }
  }
  return pw_tick(stance, in, out, wk);
}

/* ---- CasADi external API: pw_tick_<stance>(q, v, p, dp, ddp, kp, kd, reg, support, t, theta,
 *      window[2], from_reference) -> (x[24], y[9], dy[9], residual, lam[PW_TICK_ROWS], status,
 *      iterations, p, dp, ddp): with from_reference = 0 the tick of pw_tick on the given p, dp,
 *      ddp; with 1 pw_tick_at at time t in window (t_start, t_end) with theta. The references
 *      used are returned. ---- */

#define PW_N_IN 13
#define PW_N_OUT 10
static const casadi_int pw_s12[3] = {12, 1, 1}, pw_s9[3] = {9, 1, 1}, pw_s1[3] = {1, 1, 1},
                        pw_s2[3] = {2, 1, 1}, pw_s24[3] = {24, 1, 1},
                        pw_srows[3] = {PW_TICK_ROWS, 1, 1},
                        pw_stheta[3] = {PW_TICK_N_THETA, 1, 1};
static const char* pw_in_names[PW_N_IN] = {"q", "v", "p", "dp", "ddp", "kp", "kd", "reg",
                                           "support", "t", "theta", "window",
                                           "from_reference"};
static const char* pw_out_names[PW_N_OUT] = {"x", "y", "dy", "residual", "lam", "status",
                                             "iterations", "p", "dp", "ddp"};

static const casadi_int* pw_sparsity_in(casadi_int i) {
  static const casadi_int* s[PW_N_IN] = {pw_s12, pw_s12, pw_s9, pw_s9, pw_s9, pw_s9, pw_s9,
                                         pw_s1, pw_s1, pw_s1, pw_stheta, pw_s2, pw_s1};
  return (i >= 0 && i < PW_N_IN) ? s[i] : 0;
}

static const casadi_int* pw_sparsity_out(casadi_int i) {
  static const casadi_int* s[PW_N_OUT] = {pw_s24, pw_s9, pw_s9, pw_s1, pw_srows, pw_s1, pw_s1,
                                          pw_s9, pw_s9, pw_s9};
  return (i >= 0 && i < PW_N_OUT) ? s[i] : 0;
}

static void copy_in(double* dst, const casadi_real* src, int n) {
  if (src) memcpy(dst, src, n * sizeof(double));
  else memset(dst, 0, n * sizeof(double));
}

static int pw_external(int stance, const casadi_real** arg, casadi_real** res, casadi_real* w) {
  pw_tick_input in;
  pw_tick_output out;
  pw_tick_reference ref;
  const int sizes[9] = {12, 12, 9, 9, 9, 9, 9, 1, 1};
  double* dst[9] = {in.q, in.v, in.p, in.dp, in.ddp, in.kp, in.kd, &in.reg, &in.support};
  for (int i = 0; i < 9; ++i) copy_in(dst[i], arg[i], sizes[i]);
  if (arg[12] && arg[12][0] != 0.0) {
    copy_in(&ref.t, arg[9], 1);
    copy_in(ref.theta, arg[10], PW_TICK_N_THETA);
    double window[2];
    copy_in(window, arg[11], 2);
    ref.t_start = window[0];
    ref.t_end = window[1];
    pw_tick_at(stance, &ref, &in, &out, (pw_tick_work*)w);
  } else {
    pw_tick(stance, &in, &out, (pw_tick_work*)w);
  }
  if (res[0]) {
    memcpy(res[0], out.vdot, 12 * sizeof(double));
    memcpy(res[0] + 12, out.tau, 6 * sizeof(double));
    memcpy(res[0] + 18, out.tau_ankle, 3 * sizeof(double));
    memcpy(res[0] + 21, out.force, 3 * sizeof(double));
  }
  if (res[1]) memcpy(res[1], out.y, 9 * sizeof(double));
  if (res[2]) memcpy(res[2], out.dy, 9 * sizeof(double));
  if (res[3]) res[3][0] = out.residual;
  if (res[4]) memcpy(res[4], out.lam, PW_TICK_ROWS * sizeof(double));
  if (res[5]) res[5][0] = out.status;
  if (res[6]) res[6][0] = out.iterations;
  if (res[7]) memcpy(res[7], in.p, 9 * sizeof(double));
  if (res[8]) memcpy(res[8], in.dp, 9 * sizeof(double));
  if (res[9]) memcpy(res[9], in.ddp, 9 * sizeof(double));
  return 0;  /* failures are reported in `status`, for the caller to name */
}

#define PW_EXTERNAL(NAME, STANCE)                                                          \
  int NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,     \
           int mem) {                                                                      \
    (void)iw; (void)mem;                                                                   \
    return pw_external(STANCE, arg, res, w);                                               \
  }                                                                                        \
  casadi_int NAME##_n_in(void) { return PW_N_IN; }                                         \
  casadi_int NAME##_n_out(void) { return PW_N_OUT; }                                       \
  const char* NAME##_name_in(casadi_int i) {                                               \
    return (i >= 0 && i < PW_N_IN) ? pw_in_names[i] : 0;                                   \
  }                                                                                        \
  const char* NAME##_name_out(casadi_int i) {                                              \
    return (i >= 0 && i < PW_N_OUT) ? pw_out_names[i] : 0;                                 \
  }                                                                                        \
  const casadi_int* NAME##_sparsity_in(casadi_int i) { return pw_sparsity_in(i); }         \
  const casadi_int* NAME##_sparsity_out(casadi_int i) { return pw_sparsity_out(i); }       \
  int NAME##_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,               \
                  casadi_int* sz_w) {                                                      \
    if (sz_arg) *sz_arg = PW_N_IN;                                                         \
    if (sz_res) *sz_res = PW_N_OUT;                                                        \
    if (sz_iw) *sz_iw = 0;                                                                 \
    if (sz_w) *sz_w = (casadi_int)(sizeof(pw_tick_work) / sizeof(double)) + 1;             \
    return 0;                                                                              \
  }

PW_EXTERNAL(pw_tick_left, PW_TICK_LEFT)
PW_EXTERNAL(pw_tick_right, PW_TICK_RIGHT)
