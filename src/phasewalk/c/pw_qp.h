/* pw_qp.h — a dense, strictly convex QP solver for phasewalk's condensed torque QP.
 *
 *     min_a  1/2 a'H a + g'a     s.t.  l <= C a <= u
 *
 * by the dual active-set method of Goldfarb and Idnani (Math. Programming 27, 1983): start at
 * the unconstrained minimizer and add the most violated row until none is violated, dropping
 * rows whose multiplier would turn negative. Rows may be one-sided (l or u = +-INFINITY).
 * Every matrix is column-major (CasADi's dense layout). No allocation, no dependencies but
 * <math.h>; C99.
 */
#ifndef PW_QP_H
#define PW_QP_H

#define PW_QP_MAX_N 9    /* variables */
#define PW_QP_MAX_M 32   /* rows of C */

/* Return codes of pw_qp_solve (and of pw_tick, see pw_tick.h). */
#define PW_QP_SOLVED 0
#define PW_QP_NOT_CONVEX 1   /* H is not positive definite (Cholesky failed) */
#define PW_QP_INFEASIBLE 2   /* a violated row cannot be met (no step length exists) */
#define PW_QP_MAX_ITER 3     /* iteration limit reached */
#define PW_QP_BAD_SIZE 4     /* n or m outside [1, PW_QP_MAX_N] x [0, PW_QP_MAX_M] */

/* Solve the QP.
 *   n, m     sizes (n <= PW_QP_MAX_N, m <= PW_QP_MAX_M)
 *   H        n x n, symmetric positive definite          g  n
 *   C        m x n                                        l, u  m (l_i <= u_i)
 *   x        out: the minimizer (n)
 *   lam      out: row multipliers (m): > 0 where the upper bound is active, < 0 where the
 *            lower one is, 0 for inactive rows (CasADi's sign convention)
 *   iter     out: active-set changes made
 *   max_iter iteration limit
 * Returns a PW_QP_* code; x and lam hold the last iterate whatever the code. */
int pw_qp_solve(int n, int m, const double* H, const double* g, const double* C,
                const double* l, const double* u, double* x, double* lam, int* iter,
                int max_iter);

#endif
