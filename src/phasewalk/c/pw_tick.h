/* pw_tick.h — phasewalk's control tick as C: the condensed torque QP's data and its solve.
 *
 * One call computes, for one stance foot, the input-output linearizing torque QP of Section
 * 5.2 (phasewalk.control.qp) condensed onto its 9 free directions (phasewalk.control.condensed)
 * and solves it (pw_qp.h: Goldfarb-Idnani dual active set). The model, the torque limits,
 * the contact model (`assumed`: torque rows only; `enforced`: the sole's friction, normal
 * force, CoP and yaw rows) and its margins are compiled in (pw_tick_config.h, written by
 * `python -m phasewalk.tickgen`); the state, the references, the gains and the load-transfer
 * support scale are inputs.
 *
 * Coordinates (12): q = (hip position x, y, z [m]; trunk yaw, pitch, roll [rad]; left hip
 * roll, hip pitch, knee, right hip roll, hip pitch, knee [rad]); v their rates. Outputs (9,
 * Eq. 20): hip position [m], trunk roll, pitch, yaw [rad], swing-ankle position [m].
 *
 * Not reentrant per workspace: give each thread its own pw_tick_work. No allocation.
 */
#ifndef PW_TICK_H
#define PW_TICK_H

#include "pw_tick_config.h"  /* PW_TICK_ROWS and the workspace sizes (generated) */
#include "pw_qp.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PW_TICK_LEFT 0   /* stance foot */
#define PW_TICK_RIGHT 1

/* Return codes: PW_QP_* of pw_qp.h (0 solved, 1 not convex, 2 infeasible, 3 iteration
 * limit, 4 bad size), and: */
#define PW_TICK_DATA_FAILED 5  /* the generated QP data evaluation failed */
#define PW_TICK_BAD_STANCE 6   /* stance is neither PW_TICK_LEFT nor PW_TICK_RIGHT */
#define PW_TICK_BAD_INPUT 7    /* an input is NaN or infinite, or support is not in (0, 1] */

#define PW_TICK_MAX_ITER 100   /* active-set changes allowed per tick */

typedef struct {
  double q[12];      /* configuration [m, rad] */
  double v[12];      /* velocity [m/s, rad/s] */
  double p[9];       /* nominal outputs p(t) [m, rad] */
  double dp[9];      /* their rates [m/s, rad/s] */
  double ddp[9];     /* their accelerations [m/s^2, rad/s^2] */
  double kp[9];      /* K_P diagonal [1/s^2] */
  double kd[9];      /* K_D diagonal [1/s] */
  double reg;        /* torque regularization lambda [-] */
  double support;    /* load-transfer scale of the enforced sole, (0, 1] [-] (1: whole sole) */
} pw_tick_input;

typedef struct {
  double vdot[12];            /* predicted accelerations [m/s^2, rad/s^2] */
  double tau[6];              /* hip roll, hip pitch, knee torques, left then right [N m] */
  double tau_ankle[3];        /* stance-ankle torques, ground on shank, world frame [N m] */
  double force[3];            /* ground force on the stance ankle, world frame [N] */
  double y[9];                /* output errors r(q) - p [m, rad] */
  double dy[9];               /* their rates J_r v - dp [m/s, rad/s] */
  double residual;            /* |J_r vdot + Jdot_r v - rddot_des| [m/s^2, rad/s^2] */
  double lam[PW_TICK_ROWS];   /* inequality multipliers: 6 torque rows, then contact rows
                                 (> 0 upper bound active, < 0 lower, 0 inactive) */
  int iterations;             /* active-set changes */
  int status;                 /* the return code */
} pw_tick_output;

typedef struct {
  const double* arg[PW_TICK_SZ_ARG];
  double* res[PW_TICK_SZ_RES];
  long long int iw[PW_TICK_SZ_IW + 1];
  double w[PW_TICK_SZ_W + 1];
  double H[81], g[9], C[PW_TICK_ROWS * 9], l[PW_TICK_ROWS], u[PW_TICK_ROWS];
  double x0[24], N[24 * 9], target[9], a[9];
} pw_tick_work;

/* One control tick. Returns 0 when solved; on any other code `out` holds the last iterate
 * (do not apply its torques). */
int pw_tick(int stance, const pw_tick_input* in, pw_tick_output* out, pw_tick_work* work);

typedef struct {
  double t;                        /* time [s] */
  double t_start;                  /* the step's window [zeta_{k-1}, zeta_k) [s] */
  double t_end;
  double theta[PW_TICK_N_THETA];   /* the step's reference parameters (the record's
                                      `reference` of phasewalk.trajectory, read by its
                                      step_outputs Function) */
} pw_tick_reference;

/* The tick with its references: p, dp, ddp of the step at ref->t (phasewalk.sim.reference:
 * inside [t_start, t_end - PW_TICK_EDGE] the step's curves; outside, continued linearly from
 * the nearer window edge with ddp = 0), written into in->p, in->dp, in->ddp, then pw_tick.
 * Returns pw_tick's code, PW_TICK_BAD_INPUT for a non-finite time, window or theta, or
 * PW_TICK_DATA_FAILED if the reference evaluation fails. */
int pw_tick_at(int stance, const pw_tick_reference* ref, pw_tick_input* in,
               pw_tick_output* out, pw_tick_work* work);

#ifdef __cplusplus
}
#endif
#endif
