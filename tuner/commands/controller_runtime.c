/* The loop kinds of a tuner controller, the same operations in the same order as tuner's own
 * step (tuner/controllers/pid.py, tuner/controllers/fuzzy/, tuner/controllers/loops.py).
 * tuner export inserts this text after the tuned constants of tuner_controller.c, each
 * section that the controller uses ("section:" lines mark them). */

/* section: common */

static tuner_real clip(tuner_real x, tuner_real low, tuner_real high)
{
    return TUNER_FMIN(TUNER_FMAX(x, low), high);
}

/* +1 above high, -1 below low, else 0 */
static tuner_real direction(tuner_real x, tuner_real low, tuner_real high)
{
    return (tuner_real)(x > high) - (tuner_real)(x < low);
}

/* section: pid */

/* PID, parallel law: u = kp (b r - y) + ki I + kd D, D the filtered derivative of c r - y.
 * state: [0] integral I, [1] previous derivative input c r - y, [2] D. Returns the
 * unclamped output; the integral is advanced by pid_advance. */
static tuner_real pid_output(const tuner_pid *p, tuner_real *state, tuner_real y, tuner_real r)
{
    tuner_real m = p->c * r - y;
    tuner_real d = (p->tf * state[2] + m - state[1]) / (p->tf + TUNER_DT);
    tuner_real raw = p->kp * (p->b * r - y) + p->ki * state[0] + p->kd * d;
    state[1] = m;
    state[2] = d;
    return raw;
}

static void pid_start(const tuner_pid *p, tuner_real *state, tuner_real y, tuner_real r)
{
    state[0] = TUNER_REAL(0.0);
    state[1] = p->c * r - y;
    state[2] = TUNER_REAL(0.0);
}

/* The integrator's push, ki e: pid_advance holds the integral when it is blocked. */
static tuner_real pid_push(const tuner_pid *p, tuner_real y, tuner_real r)
{
    return p->ki * (r - y);
}

static void pid_advance(tuner_real *state, tuner_real y, tuner_real r, int blocked)
{
    if (!blocked) {
        state[0] = state[0] + (r - y) * TUNER_DT;
    }
}

/* section: fuzzy */

/* Membership of x in set i of a partition: triangle (a, b, c), trapezoid (a, b, c, d) or
 * Gaussian (mean, sigma); a shoulder is 1 beyond its top on its open side. */
static tuner_real membership(const tuner_partition *p, int i, tuner_real x)
{
    tuner_real rise, fall, top_left, top_right, foot_right;
    if (p->shape == TUNER_GAUSSIAN) {
        tuner_real mean = p->p0[i];
        tuner_real z = (x - mean) / TUNER_FMAX(p->p1[i], TUNER_TINY);
        tuner_real mu = TUNER_EXP(TUNER_REAL(-0.5) * (z * z));
        if (p->open_left[i] && x <= mean) {
            mu = TUNER_REAL(1.0);
        }
        if (p->open_right[i] && x >= mean) {
            mu = TUNER_REAL(1.0);
        }
        return mu;
    }
    if (p->shape == TUNER_TRIANGLE) {
        top_left = p->p1[i];
        top_right = p->p1[i];
        foot_right = p->p2[i];
    } else {
        top_left = p->p1[i];
        top_right = p->p2[i];
        foot_right = p->p3[i];
    }
    rise = p->open_left[i] ? TUNER_REAL(1.0)
                           : (x - p->p0[i]) / TUNER_FMAX(top_left - p->p0[i], TUNER_TINY);
    fall = p->open_right[i] ? TUNER_REAL(1.0)
                            : (foot_right - x) / TUNER_FMAX(foot_right - top_right, TUNER_TINY);
    return clip(TUNER_FMIN(rise, fall), TUNER_REAL(0.0), TUNER_REAL(1.0));
}

static tuner_real sum(const tuner_real *a, const tuner_real *b, int n)
{
    tuner_real total = TUNER_REAL(0.0);
    int k;
    for (k = 0; k < n; ++k) {
        total += a[k] * b[k];
    }
    return total;
}

/* Exact centroid of the max-aggregate of a triangle output partition's sets, each cut (min)
 * or scaled (product) by its strength s: per set, polynomials in its own strength, less the
 * overlap of neighbouring sets on each gap between peaks. */
static tuner_real triangle_centroid(const tuner_fuzzy_system *f, const tuner_real *s)
{
    tuner_real area, moment, shared_area = TUNER_REAL(0.0), shared_moment = TUNER_REAL(0.0);
    tuner_real poly[TUNER_MAX_SETS];
    int n = f->n_out, k;
    for (k = 0; k + 1 < n; ++k) {
        tuner_real a = s[k], b = s[k + 1];
        if (f->implication_product) {
            tuner_real cross = a / TUNER_FMAX(a + b, TUNER_TINY);
            tuner_real c2 = cross * cross;
            tuner_real c3 = c2 * cross;
            tuner_real shared = TUNER_REAL(0.5) * (b * c2 + a * (1 - cross) * (1 - cross));
            tuner_real in_t = b * c3 / 3 + a * (TUNER_REAL(1.0) / 6 - c2 / 2 + c3 / 3);
            shared_area += f->overlap0[k] * shared;
            shared_moment += f->overlap1[k] * shared + f->overlap2[k] * in_t;
        } else {
            tuner_real m = TUNER_FMIN(TUNER_FMIN(a, b), TUNER_REAL(0.5));
            tuner_real shared = m - m * m;
            shared_area += f->overlap0[k] * shared;
            shared_moment += f->overlap1[k] * shared;
        }
    }
    if (f->implication_product) {
        area = sum(s, f->area0, n) - shared_area;
        moment = sum(s, f->moment0, n) - shared_moment;
    } else {
        for (k = 0; k < n; ++k) {
            poly[k] = f->area0[k] + s[k] * f->area1[k];
        }
        area = sum(s, poly, n) - shared_area;
        for (k = 0; k < n; ++k) {
            poly[k] = f->moment0[k] + s[k] * (f->moment1[k] + s[k] * f->moment2[k]);
        }
        moment = sum(s, poly, n) - shared_moment;
    }
    return area > TUNER_TINY ? moment / TUNER_FMAX(area, TUNER_TINY) : TUNER_REAL(0.0);
}

/* Defuzzification of the aggregate on the output grid: the centroid of its piecewise-linear
 * interpolant, the bisector or the mean of maximum. */
static tuner_real grid_defuzzify(const tuner_fuzzy_system *f, const tuner_real *s)
{
    tuner_real aggregate[TUNER_MAX_GRID];
    tuner_real total = TUNER_REAL(0.0), largest = TUNER_REAL(0.0), running, value;
    int g, k, count;
    for (g = 0; g < f->grid_size; ++g) {
        tuner_real out = TUNER_REAL(0.0);
        for (k = 0; k < f->n_out; ++k) {
            tuner_real mu = f->grid_sets[k * f->grid_size + g];
            tuner_real cut = f->implication_product ? s[k] * mu : TUNER_FMIN(s[k], mu);
            out = TUNER_FMAX(out, cut);
        }
        aggregate[g] = out;
        total += out;
        largest = TUNER_FMAX(largest, out);
    }
    if (f->defuzzification == TUNER_CENTROID) {
        tuner_real area = sum(aggregate, f->area_weights, f->grid_size);
        tuner_real moment = sum(aggregate, f->moment_weights, f->grid_size);
        return area > 0 ? moment / TUNER_FMAX(area, TUNER_TINY) : TUNER_REAL(0.0);
    }
    if (!(total > 0)) {
        return TUNER_REAL(0.0);
    }
    if (f->defuzzification == TUNER_BISECTOR) {
        running = TUNER_REAL(0.0);
        for (g = 0; g < f->grid_size; ++g) {
            running += aggregate[g];
            if (running >= TUNER_REAL(0.5) * total) {
                return f->grid[g];
            }
        }
        return f->grid[0];
    }
    value = TUNER_REAL(0.0);
    count = 0;
    for (g = 0; g < f->grid_size; ++g) {
        if (aggregate[g] >= largest - TUNER_REAL(1e-12)) {
            value += f->grid[g];
            ++count;
        }
    }
    return value / (count > 0 ? count : 1);
}

/* The fuzzy system's crisp output in [-1, 1] for its normalised inputs. */
static tuner_real fuzzy_infer(const tuner_fuzzy_system *f, tuner_real x1, tuner_real x2)
{
    tuner_real mu1[TUNER_MAX_SETS], mu2[TUNER_MAX_SETS], strength[TUNER_MAX_SETS];
    tuner_real total = TUNER_REAL(0.0), weighted = TUNER_REAL(0.0);
    int n1 = f->first.n, n2 = f->second.n, i, j;
    x1 = clip(x1, TUNER_REAL(-1.0), TUNER_REAL(1.0));
    x2 = clip(x2, TUNER_REAL(-1.0), TUNER_REAL(1.0));
    for (i = 0; i < n1; ++i) {
        mu1[i] = membership(&f->first, i, x1);
    }
    for (j = 0; j < n2; ++j) {
        mu2[j] = membership(&f->second, j, x2);
    }
    for (i = 0; i < f->n_out; ++i) {
        strength[i] = TUNER_REAL(0.0);
    }
    for (i = 0; i < n1; ++i) {
        for (j = 0; j < n2; ++j) {
            int k = f->rules[i * n2 + j];
            tuner_real w;
            if (k < 0) {
                continue;
            }
            w = f->and_product ? mu1[i] * mu2[j] : TUNER_FMIN(mu1[i], mu2[j]);
            if (f->sugeno) {
                total += w;
                weighted += w * f->singletons[k];
            } else {
                strength[k] = TUNER_FMAX(strength[k], w);
            }
        }
    }
    if (f->sugeno) {
        return total > 0 ? weighted / TUNER_FMAX(total, TUNER_TINY) : TUNER_REAL(0.0);
    }
    return f->area0 != NULL ? triangle_centroid(f, strength) : grid_defuzzify(f, strength);
}

/* Fuzzy loop: the system sees ge e and gde (e - e_prev) / dt; PD-like u = gu f, PD+I
 * u = gu f + gi I, PI-like u = A + gu f dt. state: [0] I or A, [1] previous error.
 * Returns the unclamped output; *push is gu f. */
static tuner_real fuzzy_output(const tuner_fuzzy *p, tuner_real *state, tuner_real y,
                               tuner_real r, tuner_real *push)
{
    tuner_real e = r - y;
    tuner_real f = fuzzy_infer(p->system, p->ge * e, p->gde * ((e - state[1]) / TUNER_DT));
    *push = p->gu * f;
    state[1] = e;
    if (p->mode == TUNER_PD) {
        return *push;
    }
    if (p->mode == TUNER_PD_I) {
        return *push + p->gi * state[0];
    }
    return state[0] + *push * TUNER_DT;
}

static void fuzzy_start(tuner_real *state, tuner_real y, tuner_real r)
{
    state[0] = TUNER_REAL(0.0);
    state[1] = r - y;
}

/* The push that fuzzy_advance holds against: gi e (PD+I) or gu f (PI-like). */
static tuner_real fuzzy_push(const tuner_fuzzy *p, tuner_real push, tuner_real y, tuner_real r)
{
    return p->mode == TUNER_PD_I ? p->gi * (r - y) : push;
}

static void fuzzy_advance(const tuner_fuzzy *p, tuner_real *state, tuner_real u, tuner_real y,
                          tuner_real r, int blocked)
{
    if (blocked || p->mode == TUNER_PD) {
        return;
    }
    state[0] = p->mode == TUNER_PD_I ? state[0] + (r - y) * TUNER_DT : u;
}
