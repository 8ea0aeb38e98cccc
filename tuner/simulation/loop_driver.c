/* The driver of the compiled closed loop: runs the generated sample_lanes over blocks of
   LANES rows (OpenMP threads over the blocks) and over the samples, freezing a row that leaves
   its state limits or stops being finite. tuner/simulation/compiled.py prepends <math.h>,
   <stdlib.h>, <string.h>, the #defines of LANES, NZ, NX, NP, NR, ND, NQ, NU, NY and NL (loops),
   the generated sample_lanes (and, for a plant with NY > 0 outputs, outputs_lanes:
   y = outputs(x, u, q)). With outputs, the sample's last NU states are the inputs held since
   the sample before, and ys receives y_k = outputs(x_k, u_{k-1}); after a failure at sample k,
   the outputs of the frozen state under the frozen inputs.

   Given xs, the driver writes the traces (xs, us, ys) of every row to the last sample. Given
   channels instead, it writes no trace: each row runs to its scenario's last sample stop[s]
   and feeds each channel of its scenario (channels first[s] to first[s + 1] - 1) the samples
   of the channel's window as they are computed, a failed row the frozen values its trace
   would hold; at the window's end it writes the channel's metrics to
   values[row * n_slots + slot]. The metrics are those of tuner/objectives/metrics.py, each
   row's operations in the same order, so the values are the same bit for bit; a channel's
   state is kept for the block's lanes side by side (a lane of another scenario computes
   values nobody reads). */

enum { RISE_TIME, SETTLING_TIME, OVERSHOOT, PEAK_ERROR, STEADY_STATE_ERROR, IAE, ISE, ITAE,
       EFFORT, PEAK_ABS, SATURATION_TIME, N_METRICS };
/* a channel's ints: what it reads (0 the outputs, the states without them; 1 the inputs),
   column, reference (loop index, -1 zero, -2 the window's own last value), window begin and
   end (samples), the metrics it computes (bit m for metric m), offset of its pairwise-sum
   leaves, offset of its buffer (reference -2), then per metric its slot (-1 none) and per
   integral (IAE, ISE, ITAE, EFFORT) its accumulator (-1 none) */
enum { C_SOURCE, C_COLUMN, C_REFERENCE, C_BEGIN, C_END, C_METRICS, C_LEAVES, C_BUFFER, C_SLOT,
       C_INTEGRAL = C_SLOT + N_METRICS, C_INTS = C_INTEGRAL + 4 };
/* its doubles: scale (NaN: the size of the move), band, saturation thresholds low and high,
   dt_hold */
enum { C_SCALE, C_BAND, C_LOW, C_HIGH, C_HOLD, C_REALS };
#define STACK 32
#define EACH for (int l = 0; l < LANES; ++l)

typedef struct {
  double y0[LANES], rf[LANES], size[LANES], sign[LANES], rise_low[LANES], rise_high[LANES],
      band[LANES], over[LANES], peak[LANES], last[LANES], first_low[LANES], first_high[LANES],
      last_outside[LANES], count[LANES];
} Channel;

/* NumPy's pairwise sum (add.reduce over a contiguous row) of one integral, lane by lane: the
   terms of each leaf of at most 128 go to 8 partial sums by index mod 8 (the last n mod 8
   added after them in turn), a leaf of fewer than 8 in turn; leaves[2 i] is leaf i's length,
   leaves[2 i + 1] the pairs of sums joined after it */
typedef struct {
  double r8[8][LANES], sum[LANES], stack[STACK][LANES], previous[LANES];
  int leaf, position, depth;
} Integral;

static void join8(Integral* a) {
  EACH a->sum[l] = ((a->r8[0][l] + a->r8[1][l]) + (a->r8[2][l] + a->r8[3][l]))
                   + ((a->r8[4][l] + a->r8[5][l]) + (a->r8[6][l] + a->r8[7][l]));
}

static void pairwise_add(Integral* a, const int* leaves, const double* x) {
  int n = leaves[2 * a->leaf], main = n - n % 8, i = a->position;
  if (n < 8) {
    if (!i) EACH a->sum[l] = 0.0;
    EACH a->sum[l] += x[l];
  } else if (i < 8) {
    EACH a->r8[i][l] = x[l];
  } else if (i < main) {
    EACH a->r8[i % 8][l] += x[l];
  } else {
    if (i == main) join8(a);
    EACH a->sum[l] += x[l];
  }
  if (++a->position < n) return;
  if (n >= 8 && main == n) join8(a);
  EACH a->stack[a->depth][l] = a->sum[l];
  ++a->depth;
  for (int c = leaves[2 * a->leaf + 1]; c > 0; --c) {
    --a->depth;
    EACH a->stack[a->depth - 1][l] += a->stack[a->depth][l];
  }
  ++a->leaf;
  a->position = 0;
}

/* NumPy's np.max along a row: NaN as soon as one value is NaN */
static double running_max(double best, double x) { return isnan(best) || x <= best ? best : x; }
static double valid(double scale) { return isfinite(scale) && scale != 0 ? scale : NAN; }

/* sample i of channel c's window into its state: values v, references r, final references
   rf; at the window's end, its metrics into the rows of the lanes marked mine */
static void channel_add(Channel* a, Integral* integrals, const int* ci, const double* cr,
                        const int* leaves, const double* t, long i, const double* v,
                        const double* r, const double* rf, const int* mine, const long* row,
                        int n_slots, double* values) {
  int metrics = ci[C_METRICS];
  long b = ci[C_BEGIN], n = ci[C_END] - b;
  double index = (double)i;
  if (i == 0) {
    EACH {
      double delta = rf[l] - v[l];
      a->y0[l] = v[l];
      a->rf[l] = rf[l];
      a->sign[l] = delta < 0 ? -1.0 : 1.0;
      a->rise_low[l] = 0.1 * fabs(delta);
      a->rise_high[l] = 0.9 * fabs(delta);
      a->size[l] = valid(isnan(cr[C_SCALE]) ? fabs(delta) : cr[C_SCALE]);
      a->band[l] = cr[C_BAND] * a->size[l];
      a->over[l] = a->peak[l] = -INFINITY;
      a->first_low[l] = a->first_high[l] = a->last_outside[l] = -1.0;
      a->count[l] = 0.0;
    }
    for (int j = 0; j < 4; ++j)
      if (ci[C_INTEGRAL + j] >= 0) {
        Integral* g = integrals + ci[C_INTEGRAL + j];
        g->leaf = g->position = g->depth = 0;
      }
  }
  if (metrics & 1 << RISE_TIME) EACH {
    double progress = a->sign[l] * (v[l] - a->y0[l]);
    if (a->first_low[l] < 0 && progress >= a->rise_low[l]) a->first_low[l] = index;
    if (a->first_high[l] < 0 && progress >= a->rise_high[l]) a->first_high[l] = index;
  }
  if (metrics & 1 << SETTLING_TIME) EACH
    a->last_outside[l] = fabs(v[l] - a->rf[l]) < a->band[l] ? a->last_outside[l] : index;
  if (metrics & 1 << OVERSHOOT) EACH
    a->over[l] = running_max(a->over[l], a->sign[l] * (v[l] - a->rf[l]));
  if (metrics & 1 << PEAK_ERROR) EACH a->peak[l] = running_max(a->peak[l], fabs(r[l] - v[l]));
  if (metrics & 1 << PEAK_ABS) EACH a->peak[l] = running_max(a->peak[l], fabs(v[l]));
  if (metrics & 1 << SATURATION_TIME) EACH
    a->count[l] += v[l] <= cr[C_LOW] || v[l] >= cr[C_HIGH];
  EACH a->last[l] = v[l];
  for (int j = 0; j < 4; ++j) {
    if (ci[C_INTEGRAL + j] < 0) continue;
    Integral* g = integrals + ci[C_INTEGRAL + j];
    double f[LANES], term[LANES];
    switch (IAE + j) {
      case IAE: EACH f[l] = fabs(r[l] - v[l]); break;
      case ISE: EACH f[l] = (r[l] - v[l]) * (r[l] - v[l]); break;
      case ITAE: EACH f[l] = (t[b + i] - t[b]) * fabs(r[l] - v[l]); break;
      default: EACH f[l] = v[l] * v[l]; break;
    }
    if (i) {  /* np.trapezoid: the sum of (t[i] - t[i - 1]) * (f[i] + f[i - 1]) / 2 */
      double dt = t[b + i] - t[b + i - 1];
      EACH term[l] = dt * (f[l] + g->previous[l]) / 2.0;
      pairwise_add(g, leaves + ci[C_LEAVES], term);
    }
    EACH g->previous[l] = f[l];
  }
  if (i < n - 1) return;
  for (int m = 0; m < N_METRICS; ++m) {
    int slot = ci[C_SLOT + m];
    if (slot < 0) continue;
    EACH {
      if (!mine[l]) continue;
      double value;
      switch (m) {
        case RISE_TIME: {
          double low = a->first_low[l] < 0 ? INFINITY : t[b + (long)a->first_low[l]] - t[b];
          double high = a->first_high[l] < 0 ? INFINITY : t[b + (long)a->first_high[l]] - t[b];
          value = isnan(valid(fabs(a->rf[l] - a->y0[l]))) ? NAN : high - low;
          break;
        }
        case SETTLING_TIME: {
          long after = (long)a->last_outside[l] + 1;
          value = isnan(a->size[l]) ? NAN : after < n ? t[b + after] - t[b] : INFINITY;
          break;
        }
        case OVERSHOOT: value = 100.0 * (0.0 >= a->over[l] ? 0.0 : a->over[l]) / a->size[l]; break;
        case STEADY_STATE_ERROR: value = 100.0 * fabs(a->rf[l] - a->last[l]) / a->size[l]; break;
        case PEAK_ERROR: case PEAK_ABS: value = a->peak[l]; break;
        case SATURATION_TIME: value = cr[C_HOLD] * a->count[l]; break;
        default: value = 0.0 + integrals[ci[C_INTEGRAL + m - IAE]].stack[0][l]; break;
      }
      values[(size_t)row[l] * n_slots + slot] = value;
    }
  }
}

/* sample k into the channels of scenario s, the block's lanes of which are marked mine;
   response values from y (the states z without outputs), input values from u */
static void feed(long s, long k, const double* z, const double* u, const double* y,
                 const int* mine, const long* row, const int* first, const int* channel_ints,
                 const double* channel_reals, const int* leaves, const double* ref,
                 int n_scenarios, const double* t, Channel* channels, Integral* integrals,
                 double* buffers, int n_slots, double* values) {
  for (int c = first[s]; c < first[s + 1]; ++c) {
    const int* ci = channel_ints + (size_t)c * C_INTS;
    const double* cr = channel_reals + (size_t)c * C_REALS;
    long b = ci[C_BEGIN], e = ci[C_END];
    if (k < b || k >= e) continue;
    int reference = ci[C_REFERENCE];
    const double* v = (ci[C_SOURCE] ? u : NY ? y : z) + ci[C_COLUMN] * LANES;
    double r[LANES], rf[LANES];
    if (reference == -2) {  /* the window's own last value is the reference: replay at the end */
      double* window = buffers + (size_t)ci[C_BUFFER] * LANES;
      EACH window[(k - b) * LANES + l] = v[l];
      if (k == e - 1)
        for (long i = 0; i < e - b; ++i)
          channel_add(channels + c, integrals, ci, cr, leaves, t, i, window + i * LANES, v, v,
                      mine, row, n_slots, values);
      continue;
    }
    double rk = reference < 0 ? 0.0 : ref[((size_t)k * n_scenarios + s) * NL + reference];
    double rl = reference < 0 ? 0.0 : ref[((size_t)(e - 1) * n_scenarios + s) * NL + reference];
    EACH { r[l] = rk; rf[l] = rl; }
    channel_add(channels + c, integrals, ci, cr, leaves, t, k - b, v, r, rf, mine, row, n_slots,
                values);
  }
}

void rollout(int rows, int n_samples, int n_threads,
             const double* z0, const double* p, const double* q,
             const double* r, const double* d, const long* scenario, int n_scenarios,
             const double* low, const double* high, double dt,
             double* xs, double* us, double* ys, double* failed_at,
             const long* stop, const int* first, const int* channel_ints,
             const double* channel_reals, const int* leaves, const double* ref, const double* t,
             int n_integrals, int buffer_size, int n_slots, double* values) {
  int blocks = (rows + LANES - 1) / LANES;
  #pragma omp parallel num_threads(n_threads)
  {
  /* the channels' state, allocated once per thread and call */
  int n_channels = xs ? 0 : first[n_scenarios];
  Channel* channels = xs ? NULL : malloc(sizeof(Channel) * (n_channels ? n_channels : 1));
  Integral* integrals = xs ? NULL : malloc(sizeof(Integral) * (n_integrals ? n_integrals : 1));
  double* buffers = xs ? NULL : malloc(sizeof(double) * LANES * (buffer_size ? buffer_size : 1));
  #pragma omp for schedule(dynamic, 1)
  for (int b = 0; b < blocks; ++b) {
    double z[NZ * LANES], z_next[NZ * LANES], u[NU * LANES];
    double pb[NP * LANES], qb[NQ * LANES], rb[NR * LANES], db[ND * LANES];
    double y[(NY ? NY : 1) * LANES], y_frozen[(NY ? NY : 1) * LANES];
    /* what the lanes' traces hold at the sample: the live values, or the frozen ones */
    double held_z[NX * LANES], held_u[NU * LANES], held_y[(NY ? NY : 1) * LANES];
    int dying[LANES];
    long row[LANES], lane_scenario[LANES], scenarios[LANES];
    int alive[LANES], feeding[LANES], mine[LANES], n_alive = 0, n_feeding = 0, n_in_block = 0;
    for (int l = 0; l < LANES; ++l) {
      long i = (long)b * LANES + l;
      alive[l] = feeding[l] = i < rows;  /* lanes past the last row repeat it, record nothing */
      n_alive += alive[l];
      row[l] = alive[l] ? i : rows - 1;
      lane_scenario[l] = scenario[row[l]];
      int known = 0;
      for (int m = 0; m < n_in_block; ++m) known |= scenarios[m] == lane_scenario[l];
      if (!known) scenarios[n_in_block++] = lane_scenario[l];
      for (int j = 0; j < NZ; ++j) z[j * LANES + l] = z0[row[l] * NZ + j];
      for (int j = 0; j < NP; ++j) pb[j * LANES + l] = p[row[l] * NP + j];
      for (int j = 0; j < NQ; ++j) qb[j * LANES + l] = q[row[l] * NQ + j];
      if (alive[l]) failed_at[i] = INFINITY;
    }
    n_feeding = n_alive;
    for (int k = 0; k <= n_samples && (xs ? n_alive : n_feeding); ++k) {
      for (int l = 0; l < LANES; ++l) {
        long s = lane_scenario[l];
        if (feeding[l] && k > stop[s]) {  /* past its scenario's end: done */
          n_alive -= alive[l];
          --n_feeding;
          alive[l] = feeding[l] = 0;
        }
        const double* rk = r + ((size_t)k * n_scenarios + s) * NR;
        const double* dk = d + ((size_t)(k < n_samples ? k : 0) * n_scenarios + s) * ND;
        for (int j = 0; j < NR; ++j) rb[j * LANES + l] = rk[j];
        for (int j = 0; j < ND; ++j) db[j * LANES + l] = dk[j];
      }
      if (!(xs ? n_alive : n_feeding)) break;
      if (n_alive) {
#if NY
        sample_lanes(alive, z, pb, rb, db, qb, z_next, u, y);
#else
        sample_lanes(alive, z, pb, rb, db, qb, z_next, u);
#endif
      }
      int n_dying = 0;
      for (int l = 0; l < LANES; ++l) {
        dying[l] = 0;
        for (int j = 0; j < NX && alive[l] && k < n_samples; ++j) {
          double v = z_next[j * LANES + l];
          if (!isfinite(v) || v <= low[row[l] * NX + j] || v >= high[row[l] * NX + j]) dying[l] = 1;
        }
        n_dying += dying[l];
      }
#if NY
      if (n_dying) outputs_lanes(dying, z, u, qb, y_frozen);
#endif
      if (xs) {
        for (int l = 0; l < LANES; ++l) {
          if (!alive[l]) continue;
          /* a failed row holds its last good state and inputs to the end */
          int last = dying[l] ? n_samples : k;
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
        }
      } else {
        for (int j = 0; j < NX; ++j) EACH
          if (alive[l]) held_z[j * LANES + l] = z[j * LANES + l];
        for (int j = 0; j < NU; ++j) EACH
          if (alive[l]) held_u[j * LANES + l] = u[j * LANES + l];
#if NY
        for (int j = 0; j < NY; ++j) EACH
          if (alive[l]) held_y[j * LANES + l] = y[j * LANES + l];
#endif
        for (int m = 0; m < n_in_block; ++m) {
          long s = scenarios[m];
          if (k > stop[s]) continue;
          EACH mine[l] = feeding[l] && lane_scenario[l] == s;
          feed(s, k, held_z, held_u, held_y, mine, row, first, channel_ints, channel_reals,
               leaves, ref, n_scenarios, t, channels, integrals, buffers, n_slots, values);
        }
#if NY
        for (int j = 0; j < NY; ++j) EACH
          if (dying[l]) held_y[j * LANES + l] = y_frozen[j * LANES + l];
#endif
      }
      for (int l = 0; l < LANES; ++l) {
        if (!alive[l]) continue;
        if (dying[l]) {
          failed_at[row[l]] = (k + 1) * dt;
          alive[l] = 0;
          --n_alive;
        } else {
          for (int j = 0; j < NZ; ++j) z[j * LANES + l] = z_next[j * LANES + l];
        }
      }
    }
  }
  free(channels);
  free(integrals);
  free(buffers);
  }
}
