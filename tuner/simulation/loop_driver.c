/* The driver of the compiled closed loop: runs the generated sample_lanes over blocks of
   LANES rows (OpenMP threads over the blocks) and over the samples, freezing a row that leaves
   its state limits or stops being finite. tuner/simulation/compiled.py prepends <math.h>,
   <stdlib.h>, the #defines of LANES, NZ, NX, NP, NR, ND, NQ, NU, NY and NL and the generated
   sample_lanes (and, for a plant with NY > 0 outputs, outputs_lanes: y = outputs(x, u, q)).
   With outputs, the sample's last NU states are the inputs held since the sample before, and
   ys receives y_k = outputs(x_k, u_{k-1}); after a failure at sample k, the outputs of the
   frozen state under the frozen inputs.

   Given xs, the driver writes the traces (xs, us, ys) of every row to the last sample. Given
   probes instead, it writes no trace: each row runs to its scenario's last sample stop[s]
   and feeds every probe of its scenario (probes first[s] to first[s + 1] - 1) the samples of
   the probe's window as they are computed, and after a failure the frozen values the trace
   would hold; a probe's metric is written to values[row * n_slots + slot] at its window's end
   (see probe_add for the metrics and their definitions in tuner/objectives/metrics.py). */

enum { RISE_TIME, SETTLING_TIME, OVERSHOOT, PEAK_ERROR, STEADY_STATE_ERROR, IAE, ISE, ITAE,
       EFFORT, PEAK_ABS, SATURATION_TIME };
/* a probe's ints: what it reads (0 the outputs, the states without them; 1 the inputs),
   column, reference (loop index, -1 zero, -2 the window's own last value), window begin and
   end (samples), metric, offset of its pairwise-sum leaves, offset of its buffer; its doubles:
   scale (NaN: the size of the move), band, low and high saturation thresholds, dt_hold */
enum { P_SOURCE, P_COLUMN, P_REFERENCE, P_BEGIN, P_END, P_METRIC, P_LEAVES, P_BUFFER, P_INTS };
enum { P_SCALE, P_BAND, P_LOW, P_HIGH, P_HOLD, P_REALS };
#define STACK 48

typedef struct {
  double y0, rf, size, sign, rise_low, rise_high, band, best, last, previous, sum, r8[8];
  double stack[STACK];
  long first_low, first_high, last_outside, count;
  int depth, leaf, position;
} Accumulator;

static double valid(double scale) { return isfinite(scale) && scale != 0 ? scale : NAN; }

/* x into NumPy's pairwise sum (add.reduce over a contiguous row): the terms of each leaf of at
   most 128 go to 8 accumulators by index mod 8 (the last n mod 8 added after them in turn), a
   leaf of fewer than 8 in turn, and leaves[2 i + 1] pairs of partial sums are joined after
   leaf i, whose length is leaves[2 i] */
static void pairwise_add(Accumulator* a, const int* leaves, double x) {
  int n = leaves[2 * a->leaf], main = n - n % 8, i = a->position;
  if (n < 8) a->sum = (i ? a->sum : 0.0) + x;
  else if (i < 8) a->r8[i] = x;
  else if (i < main) a->r8[i % 8] += x;
  else {
    if (i == main)
      a->sum = ((a->r8[0] + a->r8[1]) + (a->r8[2] + a->r8[3]))
               + ((a->r8[4] + a->r8[5]) + (a->r8[6] + a->r8[7]));
    a->sum += x;
  }
  if (++a->position < n) return;
  if (n >= 8 && main == n)
    a->sum = ((a->r8[0] + a->r8[1]) + (a->r8[2] + a->r8[3]))
             + ((a->r8[4] + a->r8[5]) + (a->r8[6] + a->r8[7]));
  a->stack[a->depth++] = a->sum;
  for (int c = leaves[2 * a->leaf + 1]; c > 0; --c) {
    double right = a->stack[--a->depth];
    a->stack[a->depth - 1] += right;
  }
  ++a->leaf;
  a->position = 0;
}

/* NumPy's np.max along a row: NaN as soon as one value is NaN */
static double running_max(double best, double x) { return isnan(best) || x <= best ? best : x; }

/* sample i of the window (value v, reference r; rf the final reference) into the probe */
static void probe_add(Accumulator* a, const int* pi, const double* pr, const int* leaves,
                      const double* t, long i, double v, double r, double rf) {
  int metric = pi[P_METRIC];
  long b = pi[P_BEGIN];
  if (i == 0) {
    double delta = rf - v;
    a->y0 = v;
    a->rf = rf;
    a->sign = delta < 0 ? -1.0 : 1.0;
    a->rise_low = 0.1 * fabs(delta);
    a->rise_high = 0.9 * fabs(delta);
    a->size = valid(isnan(pr[P_SCALE]) ? fabs(delta) : pr[P_SCALE]);
    a->band = pr[P_BAND] * a->size;
    a->best = -INFINITY;
    a->first_low = a->first_high = a->last_outside = -1;
    a->count = 0;
    a->depth = a->leaf = a->position = 0;
  }
  double f = 0.0;
  switch (metric) {
    case RISE_TIME: {
      double progress = a->sign * (v - a->y0);
      if (a->first_low < 0 && progress >= a->rise_low) a->first_low = i;
      if (a->first_high < 0 && progress >= a->rise_high) a->first_high = i;
      break;
    }
    case SETTLING_TIME:
      if (!(fabs(v - rf) < a->band)) a->last_outside = i;
      break;
    case OVERSHOOT: a->best = running_max(a->best, a->sign * (v - rf)); break;
    case PEAK_ERROR: a->best = running_max(a->best, fabs(r - v)); break;
    case PEAK_ABS: a->best = running_max(a->best, fabs(v)); break;
    case SATURATION_TIME: a->count += v <= pr[P_LOW] || v >= pr[P_HIGH]; break;
    case IAE: f = fabs(r - v); break;
    case ISE: f = (r - v) * (r - v); break;
    case ITAE: f = (t[b + i] - t[b]) * fabs(r - v); break;
    case EFFORT: f = v * v; break;
  }
  if (metric >= IAE && metric <= EFFORT) {
    /* np.trapezoid: sum of (t[i] - t[i - 1]) * (f[i] + f[i - 1]) / 2 */
    if (i) pairwise_add(a, leaves + pi[P_LEAVES], (t[b + i] - t[b + i - 1]) * (f + a->previous) / 2.0);
    a->previous = f;
  }
  a->last = v;
}

/* the probe's metric at its window's end (n samples) */
static double probe_value(const Accumulator* a, const int* pi, const double* pr,
                          const double* t) {
  long b = pi[P_BEGIN], n = pi[P_END] - b;
  switch (pi[P_METRIC]) {
    case RISE_TIME: {
      double low = a->first_low < 0 ? INFINITY : t[b + a->first_low] - t[b];
      double high = a->first_high < 0 ? INFINITY : t[b + a->first_high] - t[b];
      return isnan(valid(fabs(a->rf - a->y0))) ? NAN : high - low;
    }
    case SETTLING_TIME: {
      long after = a->last_outside + 1;
      return isnan(a->size) ? NAN : after < n ? t[b + after] - t[b] : INFINITY;
    }
    case OVERSHOOT: return 100.0 * (0.0 >= a->best ? 0.0 : a->best) / a->size;
    case STEADY_STATE_ERROR: return 100.0 * fabs(a->rf - a->last) / a->size;
    case PEAK_ERROR: case PEAK_ABS: return a->best;
    case SATURATION_TIME: return pr[P_HOLD] * (double)a->count;
    default: return 0.0 + a->stack[0];
  }
}

/* sample k of lane l (row, scenario s) into the probes of its scenario; response values come
   from y (the states z without outputs), input values from u */
static void feed(int l, long row, long s, long k, const double* z, const double* u,
                 const double* y, const int* first, const int* probe_ints,
                 const double* probe_reals, const int* leaves, const double* ref,
                 int n_scenarios, const double* t, Accumulator* acc, double* buffer,
                 int n_slots, double* values) {
  for (int j = first[s]; j < first[s + 1]; ++j) {
    const int* pi = probe_ints + (size_t)j * P_INTS;
    const double* pr = probe_reals + (size_t)j * P_REALS;
    long b = pi[P_BEGIN], e = pi[P_END];
    if (k < b || k >= e) continue;
    int c = pi[P_COLUMN], reference = pi[P_REFERENCE], slot = j - first[s];
    double v = pi[P_SOURCE] ? u[c * LANES + l] : (NY ? y : z)[c * LANES + l];
    Accumulator* a = acc + (size_t)l * n_slots + slot;
    if (reference == -2) {  /* the window's own last value is the reference: replay at the end */
      double* window = buffer + pi[P_BUFFER];
      window[k - b] = v;
      if (k == e - 1)
        for (long i = 0; i < e - b; ++i)
          probe_add(a, pi, pr, leaves, t, i, window[i], v, v);
    } else {
      const double* rk = ref + ((size_t)k * n_scenarios + s) * NL;
      const double* rf = ref + ((size_t)(e - 1) * n_scenarios + s) * NL;
      probe_add(a, pi, pr, leaves, t, k - b, v, reference < 0 ? 0.0 : rk[reference],
                reference < 0 ? 0.0 : rf[reference]);
    }
    if (k == e - 1) values[(size_t)row * n_slots + slot] = probe_value(a, pi, pr, t);
  }
}

void rollout(int rows, int n_samples, int n_threads,
             const double* z0, const double* p, const double* q,
             const double* r, const double* d, const long* scenario, int n_scenarios,
             const double* low, const double* high, double dt,
             double* xs, double* us, double* ys, double* failed_at,
             const long* stop, const int* first, const int* probe_ints,
             const double* probe_reals, const int* leaves, const double* ref, const double* t,
             int n_slots, int buffer_size, double* values) {
  int blocks = (rows + LANES - 1) / LANES;
  #pragma omp parallel num_threads(n_threads)
  {
  /* the probes' state, allocated once per thread and call */
  Accumulator* acc = xs ? NULL : malloc(sizeof(Accumulator) * LANES * (n_slots ? n_slots : 1));
  double* buffers = xs ? NULL : malloc(sizeof(double) * LANES * (buffer_size ? buffer_size : 1));
  #pragma omp for schedule(dynamic, 1)
  for (int b = 0; b < blocks; ++b) {
    double z[NZ * LANES], z_next[NZ * LANES], u[NU * LANES];
    double pb[NP * LANES], qb[NQ * LANES], rb[NR * LANES], db[ND * LANES];
    double y[(NY ? NY : 1) * LANES], y_frozen[(NY ? NY : 1) * LANES];
#if NY
    int dying[LANES];
#endif
    long row[LANES];
    int alive[LANES], n_alive = 0;
    for (int l = 0; l < LANES; ++l) {
      long i = (long)b * LANES + l;
      alive[l] = i < rows;  /* lanes past the last row repeat it and record nothing */
      n_alive += alive[l];
      row[l] = alive[l] ? i : rows - 1;
      for (int j = 0; j < NZ; ++j) z[j * LANES + l] = z0[row[l] * NZ + j];
      for (int j = 0; j < NP; ++j) pb[j * LANES + l] = p[row[l] * NP + j];
      for (int j = 0; j < NQ; ++j) qb[j * LANES + l] = q[row[l] * NQ + j];
      if (alive[l]) failed_at[i] = INFINITY;
    }
    for (int k = 0; k <= n_samples && n_alive; ++k) {
      for (int l = 0; l < LANES; ++l) {
        long s = scenario[row[l]];
        if (alive[l] && k > stop[s]) {  /* past its scenario's end: done */
          alive[l] = 0;
          --n_alive;
        }
        const double* rk = r + ((size_t)k * n_scenarios + s) * NR;
        const double* dk = d + ((size_t)(k < n_samples ? k : 0) * n_scenarios + s) * ND;
        for (int j = 0; j < NR; ++j) rb[j * LANES + l] = rk[j];
        for (int j = 0; j < ND; ++j) db[j * LANES + l] = dk[j];
      }
      if (!n_alive) break;
#if NY
      sample_lanes(alive, z, pb, rb, db, qb, z_next, u, y);
      int n_dying = 0;
      for (int l = 0; l < LANES; ++l) {
        dying[l] = 0;
        for (int j = 0; j < NX && alive[l] && k < n_samples; ++j) {
          double v = z_next[j * LANES + l];
          if (!isfinite(v) || v <= low[row[l] * NX + j] || v >= high[row[l] * NX + j]) dying[l] = 1;
        }
        n_dying += dying[l];
      }
      if (n_dying) outputs_lanes(dying, z, u, qb, y_frozen);
#else
      sample_lanes(alive, z, pb, rb, db, qb, z_next, u);
#endif
      for (int l = 0; l < LANES; ++l) {
        if (!alive[l]) continue;
#if NY
        int dead = dying[l];
#else
        int dead = 0;
        for (int j = 0; j < NX && k < n_samples; ++j) {
          double v = z_next[j * LANES + l];
          if (!isfinite(v) || v <= low[row[l] * NX + j] || v >= high[row[l] * NX + j]) dead = 1;
        }
#endif
        /* a failed row holds its last good state and inputs to the end */
        if (xs) {
          int last = dead ? n_samples : k;
          double* x_out = xs + (size_t)row[l] * (n_samples + 1) * NX;
          double* u_out = us + (size_t)row[l] * (n_samples + 1) * NU;
          for (int m = k; m <= last; ++m) {
            for (int j = 0; j < NX; ++j) x_out[(size_t)m * NX + j] = z[j * LANES + l];
            for (int j = 0; j < NU; ++j) u_out[(size_t)m * NU + j] = u[j * LANES + l];
          }
#if NY
          double* y_out = ys + (size_t)row[l] * (n_samples + 1) * NY;
          for (int j = 0; j < NY; ++j) y_out[(size_t)k * NY + j] = y[j * LANES + l];
          for (int m = k + 1; m <= last; ++m)
            for (int j = 0; j < NY; ++j) y_out[(size_t)m * NY + j] = y_frozen[j * LANES + l];
#endif
        } else {
          long s = scenario[row[l]];
          double* buffer = buffers + (size_t)l * buffer_size;
          feed(l, row[l], s, k, z, u, y, first, probe_ints, probe_reals, leaves, ref,
               n_scenarios, t, acc, buffer, n_slots, values);
          for (long m = k + 1; dead && m <= stop[s]; ++m)
            feed(l, row[l], s, m, z, u, y_frozen, first, probe_ints, probe_reals, leaves, ref,
                 n_scenarios, t, acc, buffer, n_slots, values);
        }
        if (dead) {
          failed_at[row[l]] = (k + 1) * dt;
          alive[l] = 0;
          --n_alive;
        } else {
          for (int j = 0; j < NZ; ++j) z[j * LANES + l] = z_next[j * LANES + l];
        }
      }
    }
  }
  free(acc);
  free(buffers);
  }
}
