/* The NLP engine of auvdp, in C: the stage-wise SQP iteration of the sqp and rti backends.
 * One call a sample loops over the stages, evaluates the compiled stage functions (casadi
 * code, called through function pointers), fills HPIPM's OCP QP stage by stage, solves it
 * and takes the step.
 *
 * Nothing here depends on the horizon or on the controller: N, the sizes and the stage
 * functions are given at run time (engine.py, whose ctypes records mirror the structs
 * below), so this file is compiled once.
 *
 * The iterate w is ordered [z_0, x_1, z_1, ..., x_{N-1}, z_{N-1}, x_N] (x_0 is the measured
 * state). HPIPM's stage k has the state step dx_k (none at k = 0) and the input step dz_k
 * (none at k = N): dx_{k+1} = A_k dx_k + B_k dz_k + (F_k - x_{k+1}); its cost is the stage's
 * Hessian block and gradient; its rows lg <= C dx + D dz <= ug are the path rows, bounds
 * relative to the iterate; the decisions' bounds are boxes on dz. Rows marked soft get
 * HPIPM's slacks with an L1 penalty (and a tiny quadratic one). Infinite bounds are masked.
 *
 * Multipliers in the stage Lagrangian cost + lam_x^T x_next + lam_g^T g: lam_x = pi_k
 * (HPIPM's multiplier of the dynamics), lam_g = lam_ug - lam_lg.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

typedef long long cint;

/* What never changes for one horizon (auvdp_create). Bounds may be infinite. */
typedef struct {
  int N, nx, nz, ng0, ng, ns, npar; /* horizon, sizes; ns soft rows of a generic stage */
  void **functions;                 /* the stage functions, in the order of ocp.CODE_FIELDS */
  const double *bounds; /* lbz, ubz (a stage's decision), lbg0, ubg0 (the first stage's rows),
                           lbg, ubg (a generic stage's), one after the other */
  const int *soft;                  /* the soft rows' indices in a generic stage's g (ns) */
  double penalty, slack_regularization; /* the soft rows' L1 and quadratic weights */
  const cint *work;                 /* the stage functions' largest work sizes (4) */
  int qp_mode, qp_iter_max;         /* HPIPM: enum hpipm_mode, iterations a QP */
  double qp_tol;                    /* HPIPM's tolerance on each of its residuals */
  int riccati;                      /* HPIPM's recursion: 1 square-root, 0 classical */
  int np, ntheta;                   /* sizes of a step's parameters p and of theta */
  const double *theta;              /* the controller's constants (the INITIAL function's) */
  int warm_start; /* 1: each QP after the first of a warm start starts from the last QP's
                     multipliers and slacks (shifted by auvdp_shift), 0: HPIPM's cold start */
  int finite_boxes; /* 1: the QP boxes only the decisions with a finite bound, 0: all of
                       them, the infinite bounds masked */
  int scale_rows; /* 1: the QP's hard rows divided by their largest finite bound (none, or
                     a soft row: 1), 0: the rows as written */
} auvdp_config;

/* The Hessian of each QP */
enum { GAUSS_NEWTON = 0, EXACT_CONVEXIFIED = 1, EXACT = 2 };
/* The step taken along a QP's direction */
enum { FULL_STEPS = 0, FINITE_STEPS = 1, FILTER = 2 };

/* One sample's iteration (auvdp_solve) */
typedef struct {
  int hessian;       /* GAUSS_NEWTON, EXACT_CONVEXIFIED (with the last QP's multipliers), EXACT */
  int max_iter;      /* QPs at most */
  double tol;        /* > 0: stop when the violation and the Lagrangian gradient are below */
  int line_search;   /* FULL_STEPS, FINITE_STEPS, FILTER */
} auvdp_options;

/* What auvdp_solve reports */
typedef struct {
  int iterations;    /* QPs solved */
  int qp_status;     /* HPIPM's status of the last QP (0 solved, 1 at its cap, 3 failed) */
  int qp_iterations; /* HPIPM's iterations in all */
  int converged;     /* the convergence test passed (tol > 0) */
  double violation, stationarity, cost; /* at the last iterate evaluated (inf-norms) */
  double stage0_excess; /* the largest excess of z_0 over the first stage's bounds and rows */
  int convexified;   /* QPs whose exact Hessian failed the Riccati test (convex()) */
  int bad_stage, bad_input; /* where the last such test failed, -1 when none did */
} auvdp_stats;

/* auvdp_solve's outcome */
enum { SOLVED = 0, NOT_FINITE = 1, FIRST_QP_FAILED = 2 };

/* the most pairs the filter of a solve keeps (a longer cold start adds no more) */
#define FILTER_SIZE 64
typedef int (*stage_fn)(const double **arg, double **res, cint *iw, double *w, int mem);

/* the stage functions, in the order of stagewise.CODE_FIELDS */
enum {
  FIRST, STAGE, TERMINAL, FIRST_H, STAGE_H, TERMINAL_H, FIRST_V, STAGE_V, TERMINAL_V,
  INITIAL, /* (p, theta) -> (x0, par): the step's measured state and parameters */
  NFN
};

typedef struct {
  int N, nx, nz, ng0, ng, ns, npar, ntheta;
  stage_fn fn[NFN];
  double *theta; /* the INITIAL function's constants */
  double *lbz, *ubz, *lbg0, *ubg0, *lbg, *ubg; /* bounds (inf allowed) */
  int *soft;                                   /* ns row indices of a generic stage's g */
  double penalty, slack_reg;
  /* casadi work */
  const double **arg;
  double **res;
  cint *iw;
  double *cw;
  /* HPIPM */
  struct d_ocp_qp_dim dim;
  struct d_ocp_qp qp;
  struct d_ocp_qp_sol sol;
  struct d_ocp_qp_ipm_arg ipm;
  struct d_ocp_qp_ipm_ws ws;
  void *mem, *dim_mem, *arg_mem, *ws_mem;
  /* per-stage values at the iterate */
  double *xn, *A, *B, *g, *C, *D, *q, *H, *cost; /* stage k's at offsets, see below */
  double *tmp;                                   /* scratch */
  /* multipliers of the last QP: pi (N x nx), lam_g (ng0 + (N - 1) ng), bounds' */
  double *pi, *lam_g, *lam_z;
  double *w_trial;
  int size, rows;
  int failed; /* the last QP failed: HPIPM's workspace is made anew before the next */
  int warm_start, warm; /* the config's; whether HPIPM's solution holds a warm start now */
  int nb, *idxb; /* the boxed decisions of a stage (nb of nz) and their indices */
  int scaled;             /* the config's scale_rows */
  double *sg0, *sg;       /* the rows' scales: the first stage's, a generic stage's */
  int bad_stage, bad_input; /* where convex() last failed: the stage and the pivot's input */
  double filter[2 * FILTER_SIZE]; /* the filter line search's (violation, cost) pairs */
  int filter_size;
} driver;

static int imax(int a, int b) { return a > b ? a : b; }

/* offsets of stage k's blocks in the per-stage arrays (k = 0 the first stage) */
#define XN(d, k) ((d)->xn + (size_t)(k) * (d)->nx)
#define AK(d, k) ((d)->A + (size_t)(k) * (d)->nx * (d)->nx)
#define BK(d, k) ((d)->B + (size_t)(k) * (d)->nx * (d)->nz)
#define GK(d, k) ((d)->g + (size_t)(k) * imax((d)->ng0, (d)->ng))
#define CK(d, k) ((d)->C + (size_t)(k) * imax((d)->ng0, (d)->ng) * (d)->nx)
#define DK(d, k) ((d)->D + (size_t)(k) * imax((d)->ng0, (d)->ng) * (d)->nz)
#define QK(d, k) ((d)->q + (size_t)(k) * ((d)->nx + (d)->nz))
#define HK(d, k) ((d)->H + (size_t)(k) * ((d)->nx + (d)->nz) * ((d)->nx + (d)->nz))

/* the iterate's blocks: z_k (k = 0 .. N-1), x_k (k = 1 .. N) */
static double *z_of(driver *d, double *w, int k) {
  return w + (k == 0 ? 0 : d->nz + (size_t)(k - 1) * (d->nx + d->nz) + d->nx);
}
static double *x_of(driver *d, double *w, int k) {
  return w + d->nz + (size_t)(k - 1) * (d->nx + d->nz);
}

/* a block of the engine's one allocation: measured first (base NULL), then carved */
typedef struct {
  char *base;
  size_t used;
} arena;
static void *take(arena *a, size_t bytes) {
  void *out = a->base ? a->base + a->used : NULL;
  a->used += (bytes + 63) / 64 * 64;
  return out;
}

static int call(driver *d, int f) { return d->fn[f](d->arg, d->res, d->iw, d->cw, 0); }

void auvdp_free(driver *d);
void auvdp_reset_multipliers(driver *d);

/* The engine's arrays in the arena (HPIPM's memory first), the same layout both passes */
static void carve(driver *d, arena *a, const cint *work, size_t *hpipm) {
  int N = d->N, nx = d->nx, nz = d->nz, ng0 = d->ng0, ng = d->ng, ngm = imax(ng0, ng);
  int nv = nx + nz;
  void *qp = take(a, hpipm[0]), *sol = take(a, hpipm[1]);
  d->ws_mem = take(a, hpipm[2]);
  if (a->base) {
    d_ocp_qp_create(&d->dim, &d->qp, qp);
    d_ocp_qp_sol_create(&d->dim, &d->sol, sol);
  }
  d->arg = take(a, sizeof(double *) * work[0]);
  d->res = take(a, sizeof(double *) * work[1]);
  d->iw = take(a, sizeof(cint) * work[2]);
  d->cw = take(a, sizeof(double) * work[3]);
  d->xn = take(a, sizeof(double) * N * nx);
  d->A = take(a, sizeof(double) * N * nx * nx);
  d->B = take(a, sizeof(double) * N * nx * nz);
  d->g = take(a, sizeof(double) * N * ngm);
  d->C = take(a, sizeof(double) * N * ngm * nx);
  d->D = take(a, sizeof(double) * N * ngm * nz);
  d->q = take(a, sizeof(double) * (N + 1) * nv);
  d->H = take(a, sizeof(double) * (N + 1) * nv * nv);
  d->cost = take(a, sizeof(double) * (N + 1));
  d->tmp = take(a, sizeof(double) * 8 * (nv + ngm) * (nv + 1));
  d->pi = take(a, sizeof(double) * N * nx);
  d->lam_g = take(a, sizeof(double) * (d->rows + 1));
  d->lam_z = take(a, sizeof(double) * N * 2 * nz);
  d->w_trial = take(a, sizeof(double) * d->size);
  d->lbz = take(a, sizeof(double) * 2 * (nz + ng0 + ng)); /* the bounds, as in the config */
  d->soft = take(a, sizeof(int) * (d->ns + 1));
  d->theta = take(a, sizeof(double) * (d->ntheta + 1));
  d->idxb = take(a, sizeof(int) * (nz + 1));
  d->sg0 = take(a, sizeof(double) * (ng0 + 1));
  d->sg = take(a, sizeof(double) * (ng + 1));
}

/* a row's scale: its largest finite bound in magnitude, 1 when it has none (or 0) */
static double row_scale(double lo, double up) {
  double m = 0.0;
  if (isfinite(lo)) m = fmax(m, fabs(lo));
  if (isfinite(up)) m = fmax(m, fabs(up));
  return m > 0.0 ? m : 1.0;
}

/* The engine of one horizon, NULL when memory runs out. HPIPM's Riccati recursion:
 * square-root factorizes each cost-to-go P_k by Cholesky, which needs P_k positive definite;
 * the classical recursion needs only R + B'PB positive definite (what convex() tests) and
 * so takes the exact Hessian of the Lagrangian, whose P_k need not be. */
driver *auvdp_create(const auvdp_config *c) {
  int N = c->N, nx = c->nx, nz = c->nz, ng0 = c->ng0, ng = c->ng, ns = c->ns, k, i;
  driver *d = calloc(1, sizeof(driver));
  if (!d) return NULL;
  d->N = N, d->nx = nx, d->nz = nz, d->ng0 = ng0, d->ng = ng, d->ns = ns, d->npar = c->npar;
  d->ntheta = c->ntheta, d->warm_start = c->warm_start;
  for (i = 0; i < NFN; ++i) d->fn[i] = (stage_fn)c->functions[i];
  d->penalty = c->penalty, d->slack_reg = c->slack_regularization;
  d->size = nz + (N - 1) * (nx + nz) + nx;
  d->rows = ng0 + (N - 1) * ng;

  int nb = 0, boxed[nz + 1]; /* the boxed decisions: all, or those with a finite bound */
  for (i = 0; i < nz; ++i)
    if (!c->finite_boxes || isfinite(c->bounds[i]) || isfinite(c->bounds[nz + i])) boxed[nb++] = i;
  d->nb = nb;
  int dims[6 * (N + 1)]; /* nx, nu, nbx, nbu, ng, ns per stage */
  if (!(d->dim_mem = malloc(d_ocp_qp_dim_memsize(N) + 64))) goto fail;
  int *nxs = dims, *nus = nxs + N + 1, *nbx = nus + N + 1, *nbu = nbx + N + 1;
  int *ngs = nbu + N + 1, *nss = ngs + N + 1;
  for (k = 0; k <= N; ++k) {
    nxs[k] = k == 0 ? 0 : nx, nbx[k] = 0;
    nus[k] = k == N ? 0 : nz, nbu[k] = k == N ? 0 : nb;
    ngs[k] = k == 0 ? ng0 : (k == N ? 0 : ng);
    nss[k] = (k == 0 || k == N) ? 0 : ns;
  }
  d_ocp_qp_dim_create(N, &d->dim, d->dim_mem);
  d_ocp_qp_dim_set_all(nxs, nus, nbx, nbu, ngs, nss, &d->dim);

  /* the workspace's size needs the arguments set first */
  if (!(d->arg_mem = malloc(d_ocp_qp_ipm_arg_memsize(&d->dim) + 64))) goto fail;
  int iter_max = c->qp_iter_max, riccati = c->riccati;
  double tol = c->qp_tol;
  d_ocp_qp_ipm_arg_create(&d->dim, &d->ipm, d->arg_mem);
  d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)c->qp_mode, &d->ipm);
  d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &d->ipm);
  d_ocp_qp_ipm_arg_set_tol_stat(&tol, &d->ipm);
  d_ocp_qp_ipm_arg_set_tol_eq(&tol, &d->ipm);
  d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &d->ipm);
  d_ocp_qp_ipm_arg_set_tol_comp(&tol, &d->ipm);
  d_ocp_qp_ipm_arg_set_ric_alg(&riccati, &d->ipm);
  size_t hpipm[3] = {d_ocp_qp_memsize(&d->dim), d_ocp_qp_sol_memsize(&d->dim),
                     d_ocp_qp_ipm_ws_memsize(&d->dim, &d->ipm)};
  arena a = {NULL, 0};
  carve(d, &a, c->work, hpipm);
  if (!(a.base = d->mem = calloc(1, a.used + 64))) goto fail;
  a.used = 0;
  carve(d, &a, c->work, hpipm);
  d_ocp_qp_ipm_ws_create(&d->dim, &d->ipm, &d->ws, d->ws_mem);
  memcpy(d->lbz, c->bounds, sizeof(double) * 2 * (nz + ng0 + ng));
  d->ubz = d->lbz + nz, d->lbg0 = d->ubz + nz, d->ubg0 = d->lbg0 + ng0;
  d->lbg = d->ubg0 + ng0, d->ubg = d->lbg + ng;
  memcpy(d->soft, c->soft, sizeof(int) * ns);
  d->scaled = c->scale_rows;
  for (i = 0; i < ng0; ++i) d->sg0[i] = d->scaled ? row_scale(d->lbg0[i], d->ubg0[i]) : 1.0;
  for (i = 0; i < ng; ++i) d->sg[i] = d->scaled ? row_scale(d->lbg[i], d->ubg[i]) : 1.0;
  for (i = 0; i < ns; ++i) d->sg[c->soft[i]] = 1.0; /* soft rows: in the penalty's units */
  memcpy(d->theta, c->theta, sizeof(double) * c->ntheta);

  /* the structure that never changes: box indices, soft rows, their penalty */
  memcpy(d->idxb, boxed, sizeof(int) * nb);
  for (k = 0; k < N && nb > 0; ++k) d_ocp_qp_set_idxbu(k, d->idxb, &d->qp);
  double *zl = d->tmp + nz, *Zl = zl + ns + 1, *zero = Zl + ns + 1;
  int *sidx = (int *)(zero + ns + 1);
  for (i = 0; i < ns; ++i)
    zl[i] = d->penalty, Zl[i] = d->slack_reg, zero[i] = 0.0, sidx[i] = nz + c->soft[i];
  for (k = 1; k < N && ns > 0; ++k) {
    d_ocp_qp_set_idxs(k, sidx, &d->qp);
    d_ocp_qp_set_Zl(k, Zl, &d->qp), d_ocp_qp_set_Zu(k, Zl, &d->qp);
    d_ocp_qp_set_zl(k, zl, &d->qp), d_ocp_qp_set_zu(k, zl, &d->qp);
    d_ocp_qp_set_lls(k, zero, &d->qp), d_ocp_qp_set_lus(k, zero, &d->qp);
  }
  return d;
fail:
  auvdp_free(d);
  return NULL;
}

void auvdp_free(driver *d) {
  if (!d) return;
  free(d->mem), free(d->dim_mem), free(d->arg_mem);
  free(d);
}

/* lo <= v + dv <= up as bounds on dv, infinite ones masked: writes lo - v, up - v, masks */
static void relative(int n, const double *lo, const double *up, const double *v, double *l,
                     double *u, double *ml, double *mu) {
  for (int i = 0; i < n; ++i) {
    ml[i] = isfinite(lo[i]) ? 1.0 : 0.0, mu[i] = isfinite(up[i]) ? 1.0 : 0.0;
    l[i] = ml[i] ? lo[i] - v[i] : 0.0, u[i] = mu[i] ? up[i] - v[i] : 0.0;
  }
}

/* the largest of max(0, v - up), max(0, lo - v) and worst; NaN when worst or a v is NaN
 * (fmax alone would drop it) */
static double excess(int n, const double *lo, const double *up, const double *v, double worst) {
  if (isnan(worst)) return NAN;
  for (int i = 0; i < n; ++i) {
    if (isnan(v[i])) return NAN;
    worst = fmax(worst, fmax(v[i] - up[i], lo[i] - v[i]));
  }
  return worst;
}

/* The largest of v and stage k's violation at w: its dynamics defect |xn - x_{k+1}|, its
 * rows g and its bounds' excess; NaN when a value is NaN */
static double stage_violation(driver *d, int k, const double *xn, const double *g, double *w,
                              double v) {
  const double *next = x_of(d, w, k + 1);
  for (int i = 0; i < d->nx && !isnan(v); ++i) {
    double defect = fabs(xn[i] - next[i]);
    v = isnan(defect) ? NAN : fmax(v, defect);
  }
  v = k == 0 ? excess(d->ng0, d->lbg0, d->ubg0, g, v) : excess(d->ng, d->lbg, d->ubg, g, v);
  return excess(d->nz, d->lbz, d->ubz, z_of(d, w, k), v);
}

/* The stage functions' values and derivatives at w: fills xn, A, B, g, C, D, q, cost.
 * Returns the NLP's largest constraint violation (the inf-norm over the dynamics defects,
 * the rows, the soft ones included, and the bounds) or NaN. */
static double evaluate(driver *d, const double *x0, const double *par, double *w, double *cost) {
  int N = d->N, k;
  double viol = 0.0, f = 0.0;
  d->arg[0] = x0, d->arg[1] = z_of(d, w, 0), d->arg[2] = par;
  d->res[0] = XN(d, 0), d->res[1] = BK(d, 0), d->res[2] = GK(d, 0), d->res[3] = DK(d, 0);
  d->res[4] = QK(d, 0), d->res[5] = d->cost;
  if (call(d, FIRST)) return NAN;
  for (k = 1; k < N; ++k) {
    d->arg[0] = x_of(d, w, k), d->arg[1] = z_of(d, w, k), d->arg[2] = par;
    d->res[0] = XN(d, k), d->res[1] = AK(d, k), d->res[2] = BK(d, k), d->res[3] = GK(d, k);
    d->res[4] = CK(d, k), d->res[5] = DK(d, k), d->res[6] = QK(d, k), d->res[7] = d->cost + k;
    if (call(d, STAGE)) return NAN;
  }
  d->arg[0] = x_of(d, w, N), d->arg[1] = par;
  d->res[0] = QK(d, N), d->res[1] = d->cost + N;
  if (call(d, TERMINAL)) return NAN;
  for (k = 0; k < N; ++k) viol = stage_violation(d, k, XN(d, k), GK(d, k), w, viol);
  for (k = 0; k <= N; ++k) f += d->cost[k];
  *cost = f;
  return viol;
}

/* The cost and the largest constraint violation at w (as evaluate() has them) from the
 * stage functions' values alone; 1 when a value is not finite, else 0 */
static int merit_at(driver *d, const double *x0, const double *par, double *w, double *cost,
                    double *viol) {
  int N = d->N, k;
  double c, f = 0.0, v = 0.0, *xn = d->tmp, *g = xn + d->nx;
  for (k = 0; k < N; ++k) {
    d->arg[0] = k == 0 ? x0 : x_of(d, w, k), d->arg[1] = z_of(d, w, k), d->arg[2] = par;
    d->res[0] = xn, d->res[1] = g, d->res[2] = &c;
    if (call(d, k == 0 ? FIRST_V : STAGE_V)) return 1;
    f += c, v = stage_violation(d, k, xn, g, w, v);
  }
  d->arg[0] = x_of(d, w, N), d->arg[1] = par, d->res[0] = &c;
  if (call(d, TERMINAL_V)) return 1;
  *cost = f + c, *viol = v;
  return !(isfinite(*cost) && isfinite(v));
}

/* The cost's directional derivative along dw at the evaluated iterate (q of evaluate()) */
static double slope(driver *d, const double *dw) {
  int N = d->N, nx = d->nx, nz = d->nz, k, i;
  double s = 0.0;
  for (k = 0; k < N; ++k) {
    const double *q = QK(d, k), *dz = z_of(d, (double *)dw, k);
    if (k > 0) {
      const double *dx = x_of(d, (double *)dw, k);
      for (i = 0; i < nx; ++i) s += q[i] * dx[i];
      q += nx;
    }
    for (i = 0; i < nz; ++i) s += q[i] * dz[i];
  }
  for (i = 0; i < nx; ++i) s += QK(d, N)[i] * x_of(d, (double *)dw, N)[i];
  return s;
}

/* The step length along dw from w (cost f and violation theta there, evaluated) that the
 * filter line search of Waechter and Biegler (IPOPT's, without its restoration phase and
 * second-order corrections) accepts: from 1, halved up to 11 times. A trial point is
 * acceptable when no pair (theta_j, f_j) of the filter dominates it and its violation is
 * below theta_max = 1e4 max(1, theta_0); it is then accepted for an Armijo decrease of the
 * cost when the step is a descent direction that promises more than the violation (the
 * switching condition, at theta <= theta_min) or else for a sufficient decrease of the
 * violation or the cost, and the filter then gains (theta, f). Returns the length, 0 when
 * none is accepted. it 0 starts the filter anew (theta_0: its theta). */
static double filter_step(driver *d, const double *x0, const double *par, double *w,
                          const double *dw, double f, double theta, int it) {
  const double gamma = 1e-5, eta = 1e-4, s_theta = 1.1, s_f = 2.3;
  double *F = d->filter, slope_f = slope(d, dw), alpha = 1.0;
  int i, j, ls;
  if (it == 0) F[0] = 1e4 * fmax(1.0, theta), F[1] = -INFINITY, d->filter_size = 1;
  double theta_max = F[0], theta_min = 1e-8 * theta_max;
  for (ls = 0; ls < 12; ++ls, alpha *= 0.5) {
    double ft, vt;
    for (i = 0; i < d->size; ++i) d->w_trial[i] = w[i] + alpha * dw[i];
    if (merit_at(d, x0, par, d->w_trial, &ft, &vt) || vt >= theta_max) continue;
    int dominated = 0;
    for (j = 0; j < d->filter_size && !dominated; ++j)
      dominated = !(vt < (1 - gamma) * F[2 * j] || ft < F[2 * j + 1] - gamma * F[2 * j]);
    if (dominated) continue;
    int switching = slope_f < 0 && alpha * pow(-slope_f, s_f) > pow(theta, s_theta);
    if (switching && theta <= theta_min) {
      if (ft <= f + eta * alpha * slope_f) return alpha; /* an f-type step: no new pair */
    } else if (vt <= (1 - gamma) * theta || ft <= f - gamma * theta) {
      if (d->filter_size < FILTER_SIZE) {
        F[2 * d->filter_size] = (1 - gamma) * theta, F[2 * d->filter_size + 1] = f - gamma * theta;
        ++d->filter_size;
      }
      return alpha;
    }
  }
  return 0.0;
}

/* The Hessian blocks at w with the multipliers pi, lam_g (zero: Gauss-Newton, the cost's):
 * exact (the Lagrangian's as it is) or convexified */
static int hessians(driver *d, const double *x0, const double *par, double *w, int exact,
                    int use_lam) {
  int N = d->N, nx = d->nx, k;
  double *zeros = d->tmp;
  memset(zeros, 0, sizeof(double) * (nx + imax(d->ng0, d->ng)));
  for (k = 0; k < N; ++k) {
    d->arg[0] = k == 0 ? x0 : x_of(d, w, k), d->arg[1] = z_of(d, w, k), d->arg[2] = par;
    d->arg[3] = use_lam ? d->pi + (size_t)k * nx : zeros;
    d->arg[4] = !use_lam ? zeros : (k == 0 ? d->lam_g : d->lam_g + d->ng0 + (size_t)(k - 1) * d->ng);
    d->res[0] = exact ? NULL : HK(d, k), d->res[1] = exact ? HK(d, k) : NULL;
    if (call(d, k == 0 ? FIRST_H : STAGE_H)) return 1;
  }
  d->arg[0] = x_of(d, w, N), d->arg[1] = par;
  d->res[0] = exact ? NULL : HK(d, N), d->res[1] = exact ? HK(d, N) : NULL;
  return call(d, TERMINAL_H);
}

/* Z = C + op(X) Y, Z m x n (leading dimension ldz), summed over l < k; op(X) is X^T when
 * tx (X[l + i ldx]), else X (X[i + l ldx]); C (leading dimension ldc) NULL for zero */
static void gemm(int m, int n, int k, const double *X, int ldx, int tx, const double *Y,
                 int ldy, const double *C, int ldc, double *Z, int ldz) {
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      double s = C ? C[i + j * ldc] : 0.0;
      for (int l = 0; l < k; ++l) s += (tx ? X[l + i * ldx] : X[i + l * ldx]) * Y[l + j * ldy];
      Z[i + j * ldz] = s;
    }
}

/* Whether the QP's Hessian is positive definite on the null space of its dynamics: the
 * backward Riccati recursion of the equality-constrained QP, P_N = Q_N, P_k = Q + A'PA -
 * (S + B'PA)' (R + B'PB)^-1 (S + B'PA), each R + B'PB Cholesky-factorized (a sufficient
 * condition for the QP to be convex whatever its active set). On failure, records the
 * stage and the input whose pivot was not positive (bad_stage, bad_input). */
static int convex(driver *d) {
  int N = d->N, nx = d->nx, nz = d->nz, nv = nx + nz, k, i, j, l;
  double *P = d->tmp, *BP = P + nx * nx, *Rb = BP + nz * nx, *Sb = Rb + nz * nz;
  double *Qb = Sb + nz * nx, *AP = Qb + nx * nx;
  const double *HN = HK(d, N);
  for (i = 0; i < nx * nx; ++i) P[i] = HN[i];
  for (k = N - 1; k >= 0; --k) {
    const double *A = AK(d, k), *B = BK(d, k), *H = HK(d, k);
    int ox = k == 0 ? 0 : nx, stride = k == 0 ? nz : nv; /* stage 0's block is z only */
    const double *R = H + ox + ox * stride; /* the stage's blocks of H */
    gemm(nz, nx, nx, B, nx, 1, P, nx, NULL, 0, BP, nz);  /* BP = B' P */
    gemm(nz, nz, nx, BP, nz, 0, B, nx, R, stride, Rb, nz); /* Rb = R + B'PB */
    for (j = 0; j < nz; ++j) { /* Cholesky, in place (lower) */
      double djj = Rb[j + j * nz];
      for (l = 0; l < j; ++l) djj -= Rb[j + l * nz] * Rb[j + l * nz];
      if (!(djj > 1e-10 * (1.0 + fabs(Rb[j + j * nz])))) {
        d->bad_stage = k, d->bad_input = j;
        return 0;
      }
      djj = sqrt(djj);
      Rb[j + j * nz] = djj;
      for (i = j + 1; i < nz; ++i) {
        double s = Rb[i + j * nz];
        for (l = 0; l < j; ++l) s -= Rb[i + l * nz] * Rb[j + l * nz];
        Rb[i + j * nz] = s / djj;
      }
    }
    if (k == 0) return 1;
    gemm(nz, nx, nx, BP, nz, 0, A, nx, H + nx, nv, Sb, nz); /* Sb = S + B'PA */
    gemm(nx, nx, nx, A, nx, 1, P, nx, NULL, 0, AP, nx);      /* AP = A' P */
    gemm(nx, nx, nx, AP, nx, 0, A, nx, H, nv, Qb, nx);       /* Qb = Q + A'PA */
    for (j = 0; j < nx; ++j) /* Sb <- L^-1 Sb (forward substitution) */
      for (i = 0; i < nz; ++i) {
        double s = Sb[i + j * nz];
        for (l = 0; l < i; ++l) s -= Rb[i + l * nz] * Sb[l + j * nz];
        Sb[i + j * nz] = s / Rb[i + i * nz];
      }
    for (i = 0; i < nx; ++i) /* P = Qb - Sb' Sb, symmetrized */
      for (j = 0; j <= i; ++j) {
        double s = 0.5 * (Qb[i + j * nx] + Qb[j + i * nx]);
        for (l = 0; l < nz; ++l) s -= Sb[l + i * nz] * Sb[l + j * nz];
        P[i + j * nx] = P[j + i * nx] = s;
      }
  }
  return 1;
}

/* The n rows C dx + D dz (column-major, C NULL at the first stage) and their bounds l, u
 * (in place) divided by the rows' scales s: into Cs and Ds; returns the D to set (D as it
 * is when the engine does not scale its rows) */
static const double *scaled(driver *d, int n, const double *s, const double *C,
                            const double *D, double *l, double *u, double *Cs, double *Ds) {
  int i, j;
  if (!d->scaled) return D;
  for (i = 0; i < n; ++i) l[i] /= s[i], u[i] /= s[i];
  for (j = 0; j < d->nx && C; ++j)
    for (i = 0; i < n; ++i) Cs[i + j * n] = C[i + j * n] / s[i];
  for (j = 0; j < d->nz; ++j)
    for (i = 0; i < n; ++i) Ds[i + j * n] = D[i + j * n] / s[i];
  return Ds;
}

/* HPIPM's QP at w from the evaluated stages */
static void fill(driver *d, double *w) {
  int N = d->N, nx = d->nx, nz = d->nz, nv = nx + nz, k, i, j;
  double *b = d->tmp, *Q = b + nx, *S = Q + nx * nx, *R = S + nz * nx;
  double *l = R + nz * nz, *u = l + nv + d->ng0 + d->ng, *ml = u + nv + d->ng0 + d->ng;
  double *mu = ml + nv + d->ng0 + d->ng, *Cs = mu + nv + d->ng0 + d->ng;
  double *Ds = Cs + imax(d->ng0, d->ng) * nx;
  for (k = 0; k < N; ++k) {
    const double *next = x_of(d, w, k + 1);
    for (i = 0; i < nx; ++i) b[i] = XN(d, k)[i] - next[i];
    d_ocp_qp_set_b(k, b, &d->qp);
    d_ocp_qp_set_B(k, BK(d, k), &d->qp);
    if (d->nb) {
      relative(nz, d->lbz, d->ubz, z_of(d, w, k), l, u, ml, mu);
      for (i = 0; i < d->nb; ++i) /* the boxed ones, in place (idxb is increasing) */
        j = d->idxb[i], l[i] = l[j], u[i] = u[j], ml[i] = ml[j], mu[i] = mu[j];
      d_ocp_qp_set_lbu(k, l, &d->qp), d_ocp_qp_set_ubu(k, u, &d->qp);
      d_ocp_qp_set_lbu_mask(k, ml, &d->qp), d_ocp_qp_set_ubu_mask(k, mu, &d->qp);
    }
    if (k == 0) {
      d_ocp_qp_set_R(0, HK(d, 0), &d->qp);
      d_ocp_qp_set_r(0, QK(d, 0), &d->qp);
      if (d->ng0) {
        relative(d->ng0, d->lbg0, d->ubg0, GK(d, 0), l, u, ml, mu);
        d_ocp_qp_set_D(0, scaled(d, d->ng0, d->sg0, NULL, DK(d, 0), l, u, Cs, Ds), &d->qp);
        d_ocp_qp_set_lg(0, l, &d->qp), d_ocp_qp_set_ug(0, u, &d->qp);
        d_ocp_qp_set_lg_mask(0, ml, &d->qp), d_ocp_qp_set_ug_mask(0, mu, &d->qp);
      }
      continue;
    }
    d_ocp_qp_set_A(k, AK(d, k), &d->qp);
    const double *H = HK(d, k); /* [x; z] x [x; z], column-major */
    for (j = 0; j < nx; ++j) {
      for (i = 0; i < nx; ++i) Q[i + j * nx] = H[i + j * nv];
      for (i = 0; i < nz; ++i) S[i + j * nz] = H[nx + i + j * nv];
    }
    for (j = 0; j < nz; ++j)
      for (i = 0; i < nz; ++i) R[i + j * nz] = H[nx + i + (nx + j) * nv];
    d_ocp_qp_set_Q(k, Q, &d->qp), d_ocp_qp_set_S(k, S, &d->qp), d_ocp_qp_set_R(k, R, &d->qp);
    d_ocp_qp_set_q(k, QK(d, k), &d->qp), d_ocp_qp_set_r(k, QK(d, k) + nx, &d->qp);
    if (d->ng) {
      relative(d->ng, d->lbg, d->ubg, GK(d, k), l, u, ml, mu);
      d_ocp_qp_set_D(k, scaled(d, d->ng, d->sg, CK(d, k), DK(d, k), l, u, Cs, Ds), &d->qp);
      d_ocp_qp_set_C(k, d->scaled ? Cs : CK(d, k), &d->qp);
      d_ocp_qp_set_lg(k, l, &d->qp), d_ocp_qp_set_ug(k, u, &d->qp);
      d_ocp_qp_set_lg_mask(k, ml, &d->qp), d_ocp_qp_set_ug_mask(k, mu, &d->qp);
    }
  }
  d_ocp_qp_set_Q(N, HK(d, N), &d->qp);
  d_ocp_qp_set_q(N, QK(d, N), &d->qp);
}

/* The QP's step into dw, its multipliers into pi, lam_g, lam_z; max |dw|, NaN when the step
 * or a multiplier is not finite */
static double step(driver *d, double *dw) {
  int N = d->N, nx = d->nx, nz = d->nz, k, i;
  double big = 0.0, sum = 0.0, *lo = d->tmp, *up = lo + imax(d->ng0, d->ng);
  for (k = 0; k < N; ++k) {
    d_ocp_qp_sol_get_u(k, &d->sol, z_of(d, dw, k));
    d_ocp_qp_sol_get_x(k + 1, &d->sol, x_of(d, dw, k + 1));
    d_ocp_qp_sol_get_pi(k, &d->sol, d->pi + (size_t)k * nx);
    int n = k == 0 ? d->ng0 : d->ng;
    double *lam = k == 0 ? d->lam_g : d->lam_g + d->ng0 + (size_t)(k - 1) * d->ng;
    if (n) {
      d_ocp_qp_sol_get_lam_lg(k, &d->sol, lo);
      d_ocp_qp_sol_get_lam_ug(k, &d->sol, up);
      const double *sc = k == 0 ? d->sg0 : d->sg; /* per unit of the row as written */
      for (i = 0; i < n; ++i) lam[i] = (up[i] - lo[i]) / sc[i];
    }
    double *lz = d->lam_z + (size_t)k * nz;
    memset(lz, 0, sizeof(double) * nz);
    if (d->nb) {
      d_ocp_qp_sol_get_lam_lbu(k, &d->sol, lo);
      d_ocp_qp_sol_get_lam_ubu(k, &d->sol, up);
      for (i = 0; i < d->nb; ++i) lz[d->idxb[i]] = up[i] - lo[i];
    }
  }
  for (i = 0; i < d->size; ++i) big = fmax(big, fabs(dw[i])), sum += dw[i];
  for (i = 0; i < N * nx; ++i) sum += d->pi[i];
  for (i = 0; i < d->rows; ++i) sum += d->lam_g[i];
  for (i = 0; i < N * nz; ++i) sum += d->lam_z[i];
  return isfinite(sum) ? big : NAN;
}

/* The inf-norm of the NLP's Lagrangian gradient at the evaluated iterate with the last QP's
 * multipliers (the SQP's stationarity test) */
static double stationarity(driver *d) {
  int N = d->N, nx = d->nx, nz = d->nz, k, i, j;
  double worst = 0.0;
  for (k = 0; k < N; ++k) {
    int n = k == 0 ? d->ng0 : d->ng;
    const double *lam = k == 0 ? d->lam_g : d->lam_g + d->ng0 + (size_t)(k - 1) * d->ng;
    const double *pi = d->pi + (size_t)k * nx, *grad = QK(d, k);
    const double *gz = k == 0 ? grad : grad + nx;
    for (j = 0; j < nz; ++j) { /* d/dz_k */
      double s = gz[j] + d->lam_z[(size_t)k * nz + j];
      for (i = 0; i < nx; ++i) s += BK(d, k)[i + j * nx] * pi[i];
      for (i = 0; i < n; ++i) s += DK(d, k)[i + j * n] * lam[i];
      worst = fmax(worst, fabs(s));
    }
    if (k == 0) continue;
    for (j = 0; j < nx; ++j) { /* d/dx_k: its own stage's terms less the dynamics' pi_{k-1} */
      double s = grad[j] - d->pi[(size_t)(k - 1) * nx + j];
      for (i = 0; i < nx; ++i) s += AK(d, k)[i + j * nx] * pi[i];
      for (i = 0; i < n; ++i) s += CK(d, k)[i + j * n] * lam[i];
      worst = fmax(worst, fabs(s));
    }
  }
  for (j = 0; j < nx; ++j) worst = fmax(worst, fabs(QK(d, N)[j] - d->pi[(size_t)(N - 1) * nx + j]));
  return worst;
}

/* The largest excess of z_0 over the first stage's bounds and rows (<= 0: they hold), NaN
 * when it cannot be evaluated */
double auvdp_stage0_excess(driver *d, const double *x0, const double *par, double *w) {
  double *xn = d->tmp, *g = xn + d->nx, c;
  d->arg[0] = x0, d->arg[1] = w, d->arg[2] = par;
  d->res[0] = xn, d->res[1] = g, d->res[2] = &c;
  if (call(d, FIRST_V)) return NAN;
  return excess(d->ng0, d->lbg0, d->ubg0, g, excess(d->nz, d->lbz, d->ubz, w, -INFINITY));
}

/* HPIPM's solution of a solved QP as the next QP's start (warm_start), after its full step:
 * the primal step is zero at the new iterate; the multipliers, the constraints' slacks t
 * (their distances at the new iterate, as linearized) and the soft rows' slack variables
 * stay. auvdp_shift moves them one stage on; HPIPM lifts multipliers and slacks below 0.1
 * to 0.1 (its warm_start 2). A QP at its cap, a failed one or a reset leaves none. */
static void warm_here(driver *d) {
  for (int k = 0; k <= d->N; ++k) {
    int n = k == d->N ? d->nx : (k == 0 ? d->nz : d->nx + d->nz);
    memset(d->sol.ux[k].pa, 0, sizeof(double) * n);
  }
  d->warm = 1;
}

/* Up to o->max_iter SQP iterations from w (updated in place), reported in *s.
 *
 * hessian: GAUSS_NEWTON (the cost's, convexified), EXACT_CONVEXIFIED (the Lagrangian's with
 * the multipliers, convexified), EXACT (as it is, convexified only where it fails the
 * Riccati test of convex()). tol > 0: stop when the constraint violation and the
 * Lagrangian gradient are below it (both inf-norms, as CasADi's sqpmethod tests them),
 * checked before each QP (the first included: a shifted solution may already be one).
 * line_search: FULL_STEPS (rti); FINITE_STEPS, the step halved while the functions at the
 * trial point are not finite (a full step otherwise: from a warm start the SQP is a local
 * method; an exact-penalty merit with the multipliers of an unfinished QP, as large as 1e8
 * on the paper's first step, blocked every step); FILTER (filter_step), for a start that
 * is no warm start, from which full steps can diverge: the loop stops when it accepts none.
 * At the end, s->stage0_excess is z_0's excess over the first stage's rows (engine.py
 * moves a z_0 above its tolerance to the nearest point that holds them).
 * Returns SOLVED (w the last iterate, which a failed later QP or non-finite derivatives end
 * the loop at), NOT_FINITE when the functions are not finite at the start, FIRST_QP_FAILED
 * when the first QP fails (HPIPM status 3, or a step that is not finite): w is then the
 * start. */
int auvdp_solve(driver *d, const double *x0, const double *par, double *w,
                const auvdp_options *o, double *dw, auvdp_stats *s) {
  int it, status = -1, qp_iters = 0, converged = 0, outcome = SOLVED, i;
  double cost = 0.0, viol = 0.0, du = INFINITY, last = 0.0;
  memset(s, 0, sizeof(auvdp_stats));
  s->bad_stage = s->bad_input = -1;
  for (it = 0; it < o->max_iter; ++it) {
    viol = evaluate(d, x0, par, w, &cost);
    if (!isfinite(viol) || !isfinite(cost)) {
      if (it == 0) return NOT_FINITE;
      /* derivatives not finite where the values were: back to the last iterate, whose
         were, and stop there unconverged */
      for (i = 0; i < d->size; ++i) w[i] -= last * dw[i];
      break;
    }
    if (o->tol > 0.0) {
      du = stationarity(d);
      if (viol <= o->tol && du <= o->tol) {
        converged = 1;
        break;
      }
    }
    if (hessians(d, x0, par, w, o->hessian == EXACT, o->hessian != GAUSS_NEWTON)) return NOT_FINITE;
    if (o->hessian == EXACT && !convex(d)) { /* an exact Hessian that HPIPM cannot take */
      if (hessians(d, x0, par, w, 0, 1)) return NOT_FINITE;
      s->convexified += 1, s->bad_stage = d->bad_stage, s->bad_input = d->bad_input;
    }
    fill(d, w);
    if (d->failed) { /* a failed QP leaves NaN behind in HPIPM's solution and workspace,
                        which every later QP then met (each failed at its first iteration) */
      d_ocp_qp_sol_set_zero(&d->sol);
      d_ocp_qp_ipm_ws_create(&d->dim, &d->ipm, &d->ws, d->ws_mem);
      d->failed = 0;
    }
    int warm = d->warm_start && d->warm ? 2 : 0;
    d_ocp_qp_ipm_arg_set_warm_start(&warm, &d->ipm);
    d_ocp_qp_ipm_solve(&d->qp, &d->sol, &d->ipm, &d->ws);
    d->warm = 0;
    int iters = 0;
    d_ocp_qp_ipm_get_status(&d->ws, &status);
    d_ocp_qp_ipm_get_iter(&d->ws, &iters);
    qp_iters += iters;
    double big = step(d, dw);
    if (!isfinite(big) || status == 3) { /* HPIPM failed (NaN): no step from this QP */
      d->failed = 1;
      auvdp_reset_multipliers(d); /* its multipliers are not finite either */
      if (it == 0) outcome = FIRST_QP_FAILED;
      ++it; /* this iteration's QP was solved */
      break;
    }
    double alpha = 1.0, f_trial, v_trial;
    if (o->line_search == FILTER) { /* none accepted: stop at w */
      alpha = filter_step(d, x0, par, w, dw, cost, viol, it);
      if (alpha == 0.0) {
        ++it;
        break;
      }
    } else if (o->line_search == FINITE_STEPS) {
      for (int ls = 0; ls < 8; ++ls) {
        for (i = 0; i < d->size; ++i) d->w_trial[i] = w[i] + alpha * dw[i];
        if (!merit_at(d, x0, par, d->w_trial, &f_trial, &v_trial)) break;
        alpha *= 0.5;
      }
    }
    for (i = 0; i < d->size; ++i) w[i] += alpha * dw[i];
    last = alpha;
    if (d->warm_start && status == 0 && alpha == 1.0) warm_here(d); /* the next QP's start */
  }
  s->iterations = it, s->qp_status = status, s->qp_iterations = qp_iters;
  s->converged = converged, s->violation = viol, s->stationarity = du, s->cost = cost;
  s->stage0_excess = auvdp_stage0_excess(d, x0, par, w);
  return outcome;
}

/* One sample from a step's parameters p (engine.py's one call a step): x0 and par (nx and
 * npar values, written here) by the INITIAL function of p and theta, then auvdp_solve at
 * them (NOT_FINITE when INITIAL fails; values that are not finite meet auvdp_solve's own
 * tests). */
int auvdp_step(driver *d, const double *p, double *x0, double *par, double *w,
               const auvdp_options *o, double *dw, auvdp_stats *s) {
  d->arg[0] = p, d->arg[1] = d->theta, d->res[0] = x0, d->res[1] = par;
  if (call(d, INITIAL)) {
    memset(s, 0, sizeof(auvdp_stats));
    s->bad_stage = s->bad_input = -1;
    return NOT_FINITE;
  }
  return auvdp_solve(d, x0, par, w, o, dw, s);
}

/* The iterate w and the multipliers one stage later, the last stage's repeated (the first
 * stage's rows keep their multipliers: its rows are not a generic stage's) */
void auvdp_shift(driver *d, double *w) {
  int N = d->N, nx = d->nx, nz = d->nz, ng = d->ng, nv = nx + nz;
  if (N == 1) return;
  memmove(w, w + nz + nx, sizeof(double) * nz);                 /* z_0 <- z_1 */
  memmove(w + nz, w + nz + nv, sizeof(double) * (size_t)(N - 2) * nv); /* stages 1 .. N-2 */
  memcpy(w + nz + (size_t)(N - 2) * nv, w + nz + (size_t)(N - 1) * nv, sizeof(double) * nx);
  memmove(d->pi, d->pi + nx, sizeof(double) * (N - 1) * nx);
  memmove(d->lam_z, d->lam_z + nz, sizeof(double) * (N - 1) * nz);
  if (ng && N > 2) memmove(d->lam_g + d->ng0, d->lam_g + d->ng0 + ng, sizeof(double) * (N - 2) * ng);
  if (d->warm) { /* HPIPM's start too: stages 1 .. N-2 take the next stage's (2 .. N-1 have
                    the same sizes), the first and the last keep theirs */
    int nc = 2 * (d->nb + ng + d->ns), k;
    for (k = 0; k + 1 < N; ++k) memcpy(d->sol.pi[k].pa, d->sol.pi[k + 1].pa, sizeof(double) * nx);
    for (k = 1; k + 1 < N; ++k) {
      memcpy(d->sol.lam[k].pa, d->sol.lam[k + 1].pa, sizeof(double) * nc);
      memcpy(d->sol.t[k].pa, d->sol.t[k + 1].pa, sizeof(double) * nc);
      memcpy(d->sol.ux[k].pa + nv, d->sol.ux[k + 1].pa + nv, sizeof(double) * 2 * d->ns);
    }
  }
}

void auvdp_reset_multipliers(driver *d) {
  d->warm = 0;
  memset(d->pi, 0, sizeof(double) * d->N * d->nx);
  memset(d->lam_g, 0, sizeof(double) * (d->rows + 1));
  memset(d->lam_z, 0, sizeof(double) * d->N * 2 * d->nz);
}
