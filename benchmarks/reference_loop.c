/* A hand-written C reference of the balancing robot's closed loop: the speed a plain C
 * program reaches on the work tuner's compiled loop does, for benchmarks/reference.py.
 *
 * The loop is tuner's (configs/balancing_robot_pid.yaml at one sample per RK4 step): the
 * 6-state robot of tuner/plants/balancing_robot.py ("axle" back-EMF, no disturbance), two
 * parallel-form PID loops on x and theta (reference 0) with a backward-Euler derivative
 * filter, output limits and clamping anti-windup across the mixing, their outputs mixed
 * into VL and VR and clipped to the input limits, one classical RK4 step per controller
 * sample with the inputs held. The order of operations is tuner's
 * (LoopController.step, PIDLoop.output and PIDLoop.advance), so an IEEE build agrees with
 * tuner's NumPy simulation to rounding.
 *
 * Instead of traces it keeps, per candidate, an online cost: the ITAE of theta and of x
 * (rectangle rule over the samples, t |y| dt, s^2 rad and s^2 m) and the peak |theta|
 * (rad). There is no failure handling: a candidate that falls runs on.
 *
 * The plant's parameters are compile-time constants (-D, from the Python dataclass):
 * P_D, P_G, P_JP, P_JP_DELTA, P_JW, P_JWD, P_KE, P_KM, P_L, P_MP, P_MW, P_R, P_RW (the
 * wheel radius r). Candidates are stored as structure of arrays and simulated in blocks
 * of BLOCK lanes whose inner loop over the lanes is the one the compiler vectorises.
 */

#include <math.h>

#ifndef BLOCK
#define BLOCK 16
#endif

/* Derived plant constants, as BalancingRobot computes them. */
#define ALPHA (2 * P_MW + 2 * P_JW / (P_RW * P_RW) + P_MP)
#define GAMMA (P_JP + P_MP * P_L * P_L)
#define J_DELTA (P_JP_DELTA + 2 * P_JWD + (P_MW + P_JW / (P_RW * P_RW)) * P_D * P_D / 2)

/* cos: with fast-math the compiler would merge sin and cos of one angle into a sincos,
 * which it cannot vectorise (glibc's vector math has sin and cos, not that merged form),
 * so there cos is the sine of the angle shifted by pi/2 (an error of at most 1.2e-16). */
#ifdef __FAST_MATH__
#define COSINE(angle) sin((angle) + 1.57079632679489661923)
#else
#define COSINE(angle) cos(angle)
#endif

/* The robot's state, or its derivative. */
typedef struct { double x, x_dot, theta, theta_dot, delta, delta_dot; } state;

/* The robot's state derivative (BalancingRobot.dynamics with d = 0). */
static inline state dynamics(state s, double vl, double vr) {
    const double forward = s.x_dot / P_RW;
    const double turn = (0.5 * P_D / P_RW) * s.delta_dot;
    const double gain = P_KM / P_R;
    const double tau_left = gain * (vl - P_KE * (forward + turn));
    const double tau_right = gain * (vr - P_KE * (forward - turn));
    const double tau = tau_left + tau_right;
    const double mpl = P_MP * P_L;
    const double sin_t = sin(s.theta), cos_t = COSINE(s.theta);
    const double coupling = mpl * cos_t;
    const double force_x = tau / P_RW + mpl * sin_t * (s.theta_dot * s.theta_dot);
    const double force_theta = (mpl * P_G) * sin_t - tau;
    const double det = ALPHA * GAMMA - coupling * coupling;
    return (state){s.x_dot, (GAMMA * force_x - coupling * force_theta) / det,
                   s.theta_dot, (ALPHA * force_theta - coupling * force_x) / det,
                   s.delta_dot, ((0.5 * P_D / P_RW) * (tau_left - tau_right)) / J_DELTA};
}

/* s + a k */
static inline state moved(state s, double a, state k) {
    return (state){s.x + a * k.x, s.x_dot + a * k.x_dot, s.theta + a * k.theta,
                   s.theta_dot + a * k.theta_dot, s.delta + a * k.delta,
                   s.delta_dot + a * k.delta_dot};
}

/* The RK4 weighted slope k1 + 2 k2 + 2 k3 + k4 of one component. */
#define SLOPE(f) (k1.f + 2.0 * k2.f + 2.0 * k3.f + k4.f)

static inline double clip(double v, double low, double high) {
    return v < low ? low : (v > high ? high : v);
}

/* +1 above high, -1 below low, else 0. */
static inline double direction(double v, double low, double high) {
    return (v > high ? 1.0 : 0.0) - (v < low ? 1.0 : 0.0);
}

/* Simulate k candidates for n samples of dt seconds from x0 (6 values, the same start for
 * every candidate).
 *
 * gains: 6 arrays of k, in the order position kp, ki, kd, tilt kp, ki, kd.
 * loop: per loop (position, tilt) its filter time constant tf (s) and output limits
 *     (low, high); mix: the weights VL.position, VL.tilt, VR.position, VR.tilt;
 *     input: the limits of VL and VR (low, high). Infinite limits are passed as the
 *     largest finite double, which a -ffinite-math-only build handles.
 * final: 6 arrays of k, the state after n samples; cost: 3 arrays of k, the ITAE of
 *     theta, the ITAE of x and the peak |theta|, over samples 0..n.
 */
void reference_loop(int k, int n, double dt, const double *x0, const double *gains,
                    const double *loop, const double *mix, const double *input,
                    double *final, double *cost) {
    const double tf_p = loop[0], low_p = loop[1], high_p = loop[2];
    const double tf_t = loop[3], low_t = loop[4], high_t = loop[5];
    const double w_lp = mix[0], w_lt = mix[1], w_rp = mix[2], w_rt = mix[3];
    const double low_u = input[0], high_u = input[1];
    for (int start = 0; start < k; start += BLOCK) {
        const int lanes = k - start < BLOCK ? k - start : BLOCK;
        double s[6][BLOCK];
        double integral_p[BLOCK], previous_p[BLOCK], derivative_p[BLOCK];
        double integral_t[BLOCK], previous_t[BLOCK], derivative_t[BLOCK];
        double itae_theta[BLOCK], itae_x[BLOCK], peak[BLOCK];
        double kp_p[BLOCK], ki_p[BLOCK], kd_p[BLOCK], kp_t[BLOCK], ki_t[BLOCK], kd_t[BLOCK];
        for (int i = 0; i < lanes; i++) {
            for (int j = 0; j < 6; j++)
                s[j][i] = x0[j];
            kp_p[i] = gains[0 * k + start + i];
            ki_p[i] = gains[1 * k + start + i];
            kd_p[i] = gains[2 * k + start + i];
            kp_t[i] = gains[3 * k + start + i];
            ki_t[i] = gains[4 * k + start + i];
            kd_t[i] = gains[5 * k + start + i];
            integral_p[i] = integral_t[i] = derivative_p[i] = derivative_t[i] = 0.0;
            previous_p[i] = -x0[0];
            previous_t[i] = -x0[2];
            itae_theta[i] = itae_x[i] = peak[i] = 0.0;
        }
        for (int step = 0; step < n; step++) {
            const double t = step * dt;
            for (int i = 0; i < lanes; i++) {
                const state z = {s[0][i], s[1][i], s[2][i], s[3][i], s[4][i], s[5][i]};
                /* the online cost at this sample */
                const double abs_theta = fabs(z.theta);
                itae_theta[i] += t * abs_theta * dt;
                itae_x[i] += t * fabs(z.x) * dt;
                peak[i] = abs_theta > peak[i] ? abs_theta : peak[i];
                /* the two loops' outputs (reference 0: e = m = -y) */
                const double e_p = -z.x, e_t = -z.theta;
                derivative_p[i] = (tf_p * derivative_p[i] + e_p - previous_p[i]) / (tf_p + dt);
                derivative_t[i] = (tf_t * derivative_t[i] + e_t - previous_t[i]) / (tf_t + dt);
                const double raw_p = kp_p[i] * e_p + ki_p[i] * integral_p[i]
                                     + kd_p[i] * derivative_p[i];
                const double raw_t = kp_t[i] * e_t + ki_t[i] * integral_t[i]
                                     + kd_t[i] * derivative_t[i];
                const double u_p = clip(raw_p, low_p, high_p);
                const double u_t = clip(raw_t, low_t, high_t);
                /* the mixing into the motors, clipped to their limits */
                const double total_l = 0.0 + w_lp * u_p + w_lt * u_t;
                const double total_r = 0.0 + w_rp * u_p + w_rt * u_t;
                const double vl = clip(total_l, low_u, high_u);
                const double vr = clip(total_r, low_u, high_u);
                const double sat_l = direction(total_l, low_u, high_u);
                const double sat_r = direction(total_r, low_u, high_u);
                /* clamping anti-windup: hold an integral whose push deepens a saturation */
                const double push_p = ki_p[i] * e_p, push_t = ki_t[i] * e_t;
                const int blocked_p = (direction(raw_p, low_p, high_p) * push_p > 0)
                                      | (sat_l * w_lp * push_p > 0) | (sat_r * w_rp * push_p > 0);
                const int blocked_t = (direction(raw_t, low_t, high_t) * push_t > 0)
                                      | (sat_l * w_lt * push_t > 0) | (sat_r * w_rt * push_t > 0);
                integral_p[i] = blocked_p ? integral_p[i] : integral_p[i] + e_p * dt;
                integral_t[i] = blocked_t ? integral_t[i] : integral_t[i] + e_t * dt;
                previous_p[i] = e_p;
                previous_t[i] = e_t;
                /* one RK4 step with the inputs held */
                const state k1 = dynamics(z, vl, vr);
                const state k2 = dynamics(moved(z, 0.5 * dt, k1), vl, vr);
                const state k3 = dynamics(moved(z, 0.5 * dt, k2), vl, vr);
                const state k4 = dynamics(moved(z, dt, k3), vl, vr);
                s[0][i] = z.x + (dt / 6.0) * SLOPE(x);
                s[1][i] = z.x_dot + (dt / 6.0) * SLOPE(x_dot);
                s[2][i] = z.theta + (dt / 6.0) * SLOPE(theta);
                s[3][i] = z.theta_dot + (dt / 6.0) * SLOPE(theta_dot);
                s[4][i] = z.delta + (dt / 6.0) * SLOPE(delta);
                s[5][i] = z.delta_dot + (dt / 6.0) * SLOPE(delta_dot);
            }
        }
        const double t = n * dt;
        for (int i = 0; i < lanes; i++) {
            const double abs_theta = fabs(s[2][i]);
            itae_theta[i] += t * abs_theta * dt;
            itae_x[i] += t * fabs(s[0][i]) * dt;
            peak[i] = abs_theta > peak[i] ? abs_theta : peak[i];
            for (int j = 0; j < 6; j++)
                final[j * k + start + i] = s[j][i];
            cost[0 * k + start + i] = itae_theta[i];
            cost[1 * k + start + i] = itae_x[i];
            cost[2 * k + start + i] = peak[i];
        }
    }
}
