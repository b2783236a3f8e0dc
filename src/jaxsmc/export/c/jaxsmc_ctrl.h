/* jaxsmc_ctrl.h: the discrete controller step of a jaxsmc airframe, dependency-free C99.
 *
 * Written by `jaxsmc export --to c`; the numbers of the airframe and its gains are in
 * jaxsmc_gains.h beside it. One step per controller sample (JSMC_DT seconds):
 *
 *     jsmc_state s;  jsmc_ref r;  double y[12], U[4], omega_cmd[4];
 *     jsmc_init(&s, y, &r);                    at t = 0, the first measurement and reference
 *     jsmc_step(&s, y, &r, U, omega_cmd);      at every sample, t = k * JSMC_DT
 *
 * y: the measured state in jaxsmc's order (x, vx, y, vy, z, vz, phi, dphi, theta, dtheta, psi,
 * dpsi): m, m/s, rad (ZYX Euler angles, yaw unwrapped), rad/s (Euler-angle rates).
 * r: the reference at t: position (m), velocity, acceleration, yaw (rad) and its two rates.
 * U: the collective thrust U1 (N) and the torques U2, U3, U4 (N m) about the body x, y, z axes.
 * omega_cmd: the rotor speed commands (rad/s) of the airframe's mixer and desaturation (rotor
 * airframes; zeros on an airframe without rotors).
 * The state s holds the controller's memory (integrals, adaptive gains, command filter).
 */
#ifndef JAXSMC_CTRL_H
#define JAXSMC_CTRL_H

typedef struct {
    double pos[3], vel[3], acc[3]; /* m, m/s, m/s^2 */
    double psi, dpsi, ddpsi;       /* rad, rad/s, rad/s^2 */
} jsmc_ref;

typedef struct {
    /* sliding-mode cascade */
    double surf_p[3], surf_a[3];     /* surface integrals (ITSMC) */
    double v_p[3], zeta1_p[3];       /* super-twisting integral and adaptive gain, position */
    double v_a[3], zeta1_a[3];       /* the same, attitude */
    double filt_angle[2], filt_rate[2]; /* command filter of (phi_d, theta_d) */
    /* cascaded PID */
    double i_p[3], i_a[3], w_p[3], w_a[3];
} jsmc_state;

void jsmc_init(jsmc_state *s, const double y[12], const jsmc_ref *r);
void jsmc_step(jsmc_state *s, const double y[12], const jsmc_ref *r, double U[4], double omega_cmd[4]);

#endif
