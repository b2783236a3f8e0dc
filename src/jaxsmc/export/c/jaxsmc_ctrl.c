/* jaxsmc_ctrl.c: the controller step of jaxsmc (jaxsmc.control.smc, jaxsmc.control.pid) in C99,
 * line for line with the JAX step, for the configuration fixed in jaxsmc_gains.h. Channel order
 * (x, y, z | phi, theta, psi); errors are measured minus reference. Memory advances by forward
 * Euler at JSMC_DT (the simulator's discrete-time semantics). No allocation, no libraries but
 * <math.h>. */
#include <math.h>
#include <string.h>

#include "jaxsmc_ctrl.h"
#include "jaxsmc_gains.h"

#define TINY 2.2250738585072014e-308 /* the smallest normal double, as jnp.finfo(float64).tiny */
#define JSMC_PI 3.141592653589793238462643383279502884

static double sgn(double x) { return (x > 0.0) - (x < 0.0); }
#if JSMC_CONTROLLER_SMC
/* |x|^a as exp(a log|x|), 0 at x = 0 (jaxsmc._math.spow) */
static double spow(double x, double a) { double ax = fabs(x); return ax > 0.0 ? exp(a * log(ax)) : 0.0; }
/* sig(x)^a = |x|^a sign(x), eq. (6) */
static double sig(double x, double a) { return spow(x, a) * sgn(x); }
#endif
#if JSMC_LIMITS || JSMC_ROTORS || !JSMC_CONTROLLER_SMC
static double clip(double x, double lo, double hi) { return fmin(fmax(x, lo), hi); }
#endif
static double asin_clipped(double x) { return fabs(x) < 1.0 ? asin(x) : sgn(x) * (JSMC_PI / 2); }

/* the six-channel views of the measured state */
static void groups(const double y[12], double pos[3], double vel[3], double ang[3], double rate[3]) {
    for (int i = 0; i < 3; i++) {
        pos[i] = y[2 * i]; vel[i] = y[2 * i + 1]; ang[i] = y[6 + 2 * i]; rate[i] = y[7 + 2 * i];
    }
}

/* eq. (3): thrust and desired roll and pitch of the force command u (N) with the yaw psid */
static double attitude_command(const double u[3], double psid, double cmd[2]) {
    double sq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    double U1 = sq > 0.0 ? sqrt(sq) : 0.0;
    double s = sin(psid), c = cos(psid);
    cmd[0] = asin_clipped((u[0] * s - u[1] * c) / U1);
    cmd[1] = atan((u[0] * c + u[1] * s) / u[2]);
    return U1;
}

#if JSMC_LIMITS
/* tilt and thrust limits of the force command, vertical first (jaxsmc.control.base.limit_force) */
static void limit_force(const double u[3], double out[3]) {
    double uz = clip(u[2], fmax(JSMC_U1_MIN, 1e-3 * JSMC_M * JSMC_G), JSMC_U1_MAX);
    double reach = sqrt(fmax(JSMC_U1_MAX * JSMC_U1_MAX - uz * uz, TINY));
    double h_max = fmin(uz * tan(JSMC_TILT_MAX), reach);
    double h = sqrt(u[0] * u[0] + u[1] * u[1] + TINY);
    double scale = h_max / fmax(h, h_max);
    out[0] = u[0] * scale; out[1] = u[1] * scale; out[2] = uz;
}
#endif

/* the coupling terms of eq. (1)'s attitude rows, cancelled by the controller */
static void coupling(const double w[3], double k[3]) {
    k[0] = JSMC_A[0] * w[1] * w[2] + JSMC_B[0] * JSMC_OMEGA_R * w[1];
    k[1] = JSMC_A[1] * w[0] * w[2] - JSMC_B[1] * JSMC_OMEGA_R * w[0];
    k[2] = JSMC_A[2] * w[0] * w[1];
}

/* ---- the rotors: allocation, desaturation, speed commands (jaxsmc.dynamics.rotors) ---- */
#if JSMC_ROTORS
#if JSMC_DESAT != 1
static double max4(const double t[4]) { return fmax(fmax(fmax(t[0], t[1]), t[2]), t[3]); }
#endif
#if JSMC_DESAT == 0
static double min4(const double t[4]) { return fmin(fmin(fmin(t[0], t[1]), t[2]), t[3]); }
#endif

/* thrusts T (N) within the limits, the realised wrench W and the speed commands of U */
static void rotors_prepare(const double U[4], double omega_cmd[4], double W[4]) {
    double cols[4][4], T[4];
    for (int j = 0; j < 4; j++) {
        double w = U[j] / JSMC_NORMS[j];
        for (int i = 0; i < 4; i++) cols[j][i] = JSMC_ROWS[j][i] * w;
    }
    const double lo = JSMC_T_MIN, hi = JSMC_T_MAX;
#if JSMC_DESAT == 0 /* sequential: roll/pitch, then collective, then yaw */
    double mean = cols[0][0], d[4];
    for (int i = 0; i < 4; i++) d[i] = cols[1][i] + cols[2][i];
    double q = cols[3][0] * JSMC_SPIN[0];
    double d_hi = max4(d), d_lo = min4(d), room = hi - lo;
    int over = d_hi - d_lo > room;
    double shrink = room / (over ? d_hi - d_lo : 1.0);
    if (over) { for (int i = 0; i < 4; i++) d[i] *= shrink; d_hi *= shrink; d_lo *= shrink; }
    double c = clip(mean, lo - d_lo, hi - d_hi);
    for (int i = 0; i < 4; i++) T[i] = c + d[i];
    double pos = INFINITY, neg = INFINITY; /* headroom of the rotors the yaw part raises, lowers */
    for (int i = 0; i < 4; i++) {
        if (JSMC_SPIN[i] > 0) { pos = fmin(pos, hi - T[i]); neg = fmin(neg, T[i] - lo); }
        else { pos = fmin(pos, T[i] - lo); neg = fmin(neg, hi - T[i]); }
    }
    double size = fabs(q);
    double share = clip((q > 0 ? pos : neg) / (size > 0 ? size : 1.0), 0.0, 1.0);
    double alpha = size > 0 ? share : 1.0;
    for (int i = 0; i < 4; i++) T[i] = clip(T[i] + JSMC_SPIN[i] * (alpha * q), lo, hi);
    double f = over ? shrink : 1.0;
    W[0] = 4.0 * c; W[1] = U[1] * f; W[2] = U[2] * f; W[3] = U[3] * alpha;
#else /* clip, or the Crazyflie firmware's cap (JSMC_DESAT == 2) */
    for (int i = 0; i < 4; i++) T[i] = 0.0 + cols[0][i] + cols[1][i] + cols[2][i] + cols[3][i];
#if JSMC_DESAT == 2
    double excess = fmax(max4(T) - hi, 0.0);
    for (int i = 0; i < 4; i++) T[i] -= excess;
#endif
    for (int i = 0; i < 4; i++) T[i] = clip(T[i], lo, hi);
    for (int j = 0; j < 4; j++)
        W[j] = 0.0 + JSMC_ROWS[j][0] * T[0] + JSMC_ROWS[j][1] * T[1] + JSMC_ROWS[j][2] * T[2] + JSMC_ROWS[j][3] * T[3];
#endif
    for (int i = 0; i < 4; i++) omega_cmd[i] = sqrt(fmax(T[i] / JSMC_KF, TINY));
}
#endif

static void actuator_command(const double U[4], double omega_cmd[4], double W[4]) {
#if JSMC_ROTORS
    rotors_prepare(U, omega_cmd, W);
#else
    for (int i = 0; i < 4; i++) { omega_cmd[i] = 0.0; W[i] = U[i]; }
#endif
}

#if JSMC_CONTROLLER_SMC
/* ---- the sliding-mode cascade (jaxsmc.control.smc) ---- */

/* the surface of channel i (0..5): S, the equivalent control's correction, d(memory)/dt */
static double surface(int i, double e, double de, double I, double *corr, double *dI) {
#if JSMC_SURFACE == 0 /* ITSMC, eqs. (5), (7), (9), (10) */
    double d = JSMC_LAM1[i] * sig(e, JSMC_GAM1[i]) + JSMC_LAM2[i] * sig(de, JSMC_GAM2[i]);
    *corr = -d; *dI = d;
    return de + I;
#elif JSMC_SURFACE == 1 /* linear */
    (void)I; *corr = -JSMC_RHO[i] * de; *dI = 0.0;
    return de + JSMC_RHO[i] * e;
#else /* terminal, with the guard e_floor */
    (void)I;
    double slope = JSMC_BETA[i] * JSMC_LAM_T[i] * spow(fmax(fabs(e), JSMC_E_FLOOR[i]), JSMC_LAM_T[i] - 1.0);
    *corr = -slope * de; *dI = 0.0;
    return de + JSMC_BETA[i] * sig(e, JSMC_LAM_T[i]);
#endif
}

/* the adaptive super-twisting law, eqs. (11)-(14) (with the projection onto zeta1_max) */
static double st_output(double S, double v, double zeta1) { return -zeta1 * sig(S, 0.5) + v; }
static void st_deriv(int i, double S, double zeta1, double *dv, double *dz) {
    double zeta2 = 2.0 * JSMC_TAU[i] * zeta1;
    *dv = -zeta2 * sgn(S);
    double adapt = JSMC_EPS[i] * sqrt(JSMC_VARTHETA[i] / 2.0) * sgn(fabs(S) - JSMC_MU[i]);
    *dz = zeta1 > JSMC_ZETAM[i] ? adapt : JSMC_ETA[i];
#if JSMC_PROJECTION
    if (zeta1 >= JSMC_ZETA1_MAX[i] && *dz > 0) *dz = 0.0;
#endif
}

static void position_force(jsmc_state *s, const double pos[3], const double vel[3], const jsmc_ref *r,
                           double u[3], double S[3], double dsurf[3]) {
    for (int i = 0; i < 3; i++) {
        double e = pos[i] - r->pos[i], de = vel[i] - r->vel[i], corr;
        S[i] = surface(i, e, de, s->surf_p[i], &corr, &dsurf[i]);
        double nominal = r->acc[i] + (i == 2 ? JSMC_G : 0.0 * JSMC_G) + JSMC_C[i] * vel[i];
        u[i] = JSMC_M * (nominal + corr + st_output(S[i], s->v_p[i], s->zeta1_p[i]));
    }
}

void jsmc_init(jsmc_state *s, const double y[12], const jsmc_ref *r) {
    double pos[3], vel[3], ang[3], rate[3], u[3], S[3], dsurf[3], cmd[2];
    memset(s, 0, sizeof *s);
    groups(y, pos, vel, ang, rate);
    for (int i = 0; i < 3; i++) {
        s->surf_p[i] = JSMC_SURFACE == 0 ? -(vel[i] - r->vel[i]) : 0.0; /* S(0) = 0 */
        s->v_p[i] = 0.0; s->zeta1_p[i] = JSMC_ZETA1_0[i];
        s->v_a[i] = 0.0; s->zeta1_a[i] = JSMC_ZETA1_0[3 + i];
    }
    position_force(s, pos, vel, r, u, S, dsurf);
#if JSMC_LIMITS
    double ul[3]; limit_force(u, ul); memcpy(u, ul, sizeof ul);
#endif
    attitude_command(u, JSMC_TILT_YAW_MEASURED ? ang[2] : r->psi, cmd);
    double dra[3] = {0.0, 0.0, r->dpsi};
    for (int i = 0; i < 3; i++) s->surf_a[i] = JSMC_SURFACE == 0 ? -(rate[i] - dra[i]) : 0.0;
    s->filt_angle[0] = cmd[0]; s->filt_angle[1] = cmd[1];
    s->filt_rate[0] = 0.0; s->filt_rate[1] = 0.0;
}

#if JSMC_ANTI_WINDUP
/* the memory derivatives of one channel under the anti-windup scheme, given the excess of the
 * realised over the commanded acceleration */
static void anti_windup(double excess, double *dsurf, double *dv, double *dz) {
    if (fabs(excess) > 1e-3) *dz = fmin(*dz, 0.0);
#if JSMC_ANTI_WINDUP == 1
    *dv = *dv + excess / JSMC_AW_TIME;
    (void)dsurf;
#else
    *dsurf = *dsurf - excess;
    (void)dv;
#endif
}
#endif

void jsmc_step(jsmc_state *s, const double y[12], const jsmc_ref *r, double U[4], double omega_cmd[4]) {
    double pos[3], vel[3], ang[3], rate[3], u[3], ul[3], S_p[3], dsurf_p[3], cmd[2];
    groups(y, pos, vel, ang, rate);
    position_force(s, pos, vel, r, u, S_p, dsurf_p);
    memcpy(ul, u, sizeof u);
#if JSMC_LIMITS
    limit_force(u, ul);
#endif
    double U1 = attitude_command(ul, JSMC_TILT_YAW_MEASURED ? ang[2] : r->psi, cmd);
    const double wn = JSMC_WN;
    double filt_acc[2];
    for (int j = 0; j < 2; j++) filt_acc[j] = wn * wn * (cmd[j] - s->filt_angle[j]) - 2.0 * wn * s->filt_rate[j];
    double ra[3] = {s->filt_angle[0], s->filt_angle[1], r->psi};
    double dra[3] = {s->filt_rate[0], s->filt_rate[1], r->dpsi};
    double ddra[3] = {filt_acc[0], filt_acc[1], r->ddpsi};
    double S_a[3], dsurf_a[3], k[3];
    coupling(rate, k);
    U[0] = U1;
    for (int i = 0; i < 3; i++) {
        double corr;
        S_a[i] = surface(3 + i, ang[i] - ra[i], rate[i] - dra[i], s->surf_a[i], &corr, &dsurf_a[i]);
        double nominal = ddra[i] + JSMC_C[3 + i] * rate[i] - k[i];
        U[1 + i] = (nominal + corr + st_output(S_a[i], s->v_a[i], s->zeta1_a[i])) / JSMC_F[i];
    }
    double dv_p[3], dz_p[3], dv_a[3], dz_a[3], W[4];
    for (int i = 0; i < 3; i++) {
        st_deriv(i, S_p[i], s->zeta1_p[i], &dv_p[i], &dz_p[i]);
        st_deriv(3 + i, S_a[i], s->zeta1_a[i], &dv_a[i], &dz_a[i]);
    }
    actuator_command(U, omega_cmd, W);
#if JSMC_ANTI_WINDUP
    for (int i = 0; i < 3; i++) {
        double excess_p = (ul[i] * (W[0] / U1) - u[i]) / JSMC_M;
        double excess_a = (W[1 + i] - U[1 + i]) * JSMC_F[i];
        anti_windup(excess_p, &dsurf_p[i], &dv_p[i], &dz_p[i]);
        anti_windup(excess_a, &dsurf_a[i], &dv_a[i], &dz_a[i]);
    }
#endif
    const double dt = JSMC_DT;
    for (int i = 0; i < 3; i++) {
        if (JSMC_SURFACE == 0) { s->surf_p[i] += dt * dsurf_p[i]; s->surf_a[i] += dt * dsurf_a[i]; }
        s->v_p[i] += dt * dv_p[i]; s->zeta1_p[i] += dt * dz_p[i];
        s->v_a[i] += dt * dv_a[i]; s->zeta1_a[i] += dt * dz_a[i];
    }
    for (int j = 0; j < 2; j++) {
        double a = s->filt_angle[j];
        s->filt_angle[j] = a + dt * s->filt_rate[j];
        s->filt_rate[j] = s->filt_rate[j] + dt * filt_acc[j];
    }
}

#else
/* ---- the cascaded PID (jaxsmc.control.pid) ---- */

/* the velocity-loop error eps_p and the feed-forward acceleration of the position loop */
static void pid_position(const double pos[3], const double vel[3], const jsmc_ref *r, double eps[3], double a_ff[3]) {
    for (int i = 0; i < 3; i++) {
        double e = pos[i] - r->pos[i];
        eps[i] = r->vel[i] - JSMC_KP[i] * e - vel[i];
        a_ff[i] = r->acc[i] + (i == 2 ? JSMC_G : 0.0 * JSMC_G) + JSMC_C[i] * vel[i];
    }
}

/* the limits, eq. (3), the attitude loop's rate errors eps_a; returns U1 */
static double pid_attitude(const double u[3], const double ang[3], const double rate[3], const jsmc_ref *r,
                           double eps[3]) {
    double ul[3], cmd[2];
    memcpy(ul, u, sizeof ul);
#if JSMC_LIMITS
    limit_force(u, ul);
#endif
    double U1 = attitude_command(ul, JSMC_TILT_YAW_MEASURED ? ang[2] : r->psi, cmd);
    double ref[3] = {cmd[0], cmd[1], r->psi}, dref[3] = {0.0, 0.0, r->dpsi};
    for (int i = 0; i < 3; i++) eps[i] = dref[i] - JSMC_KP[3 + i] * (ang[i] - ref[i]) - rate[i];
    return U1;
}

void jsmc_init(jsmc_state *s, const double y[12], const jsmc_ref *r) {
    double pos[3], vel[3], ang[3], rate[3], eps_p[3], a_ff[3], u[3], eps_a[3];
    memset(s, 0, sizeof *s);
    groups(y, pos, vel, ang, rate);
    pid_position(pos, vel, r, eps_p, a_ff);
    for (int i = 0; i < 3; i++) u[i] = JSMC_M * (a_ff[i] + JSMC_KV[i] * eps_p[i]); /* I = 0, D = 0 */
    pid_attitude(u, ang, rate, r, eps_a);
    for (int i = 0; i < 3; i++) { s->w_p[i] = eps_p[i]; s->w_a[i] = eps_a[i]; }
}

/* the inner PID of channel c: output; the next integral and filter state */
static double inner(int c, double err, double *integ, double *w) {
    double D = JSMC_WD[c] * (err - *w);
    double out = JSMC_KV[c] * err + *integ + JSMC_KD[c] * D;
    *integ = clip(*integ + JSMC_DT * JSMC_KI[c] * err, -JSMC_I_MAX[c], JSMC_I_MAX[c]);
    *w = *w + JSMC_DT * D;
    return out;
}

void jsmc_step(jsmc_state *s, const double y[12], const jsmc_ref *r, double U[4], double omega_cmd[4]) {
    double pos[3], vel[3], ang[3], rate[3], eps_p[3], a_ff[3], u[3], eps_a[3], k[3], W[4];
    groups(y, pos, vel, ang, rate);
    pid_position(pos, vel, r, eps_p, a_ff);
    for (int i = 0; i < 3; i++) u[i] = JSMC_M * (a_ff[i] + inner(i, eps_p[i], &s->i_p[i], &s->w_p[i]));
    U[0] = pid_attitude(u, ang, rate, r, eps_a);
    coupling(rate, k);
    double alpha_ff[3] = {0.0, 0.0, r->ddpsi};
    for (int i = 0; i < 3; i++) {
        double fb = inner(3 + i, eps_a[i], &s->i_a[i], &s->w_a[i]);
        U[1 + i] = (alpha_ff[i] + fb + JSMC_C[3 + i] * rate[i] - k[i]) / JSMC_F[i];
    }
    actuator_command(U, omega_cmd, W);
}
#endif
