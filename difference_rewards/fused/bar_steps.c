/* Steps of the value-table learner on the bar problem, fused: the same math as
 * difference_rewards/learners/value_table.py (epsilon-greedy), domains/bar.py and,
 * for D_hat, approximators/table.py, in one loop per trial instead of a dozen numpy
 * passes per step. The uniforms are the learner's numpy streams' (pcg64.c), so a seed
 * explores the same way on both paths. tests/test_fused.py checks it against the
 * numpy reference. Compiled with -ffp-contract=off: float32 updates round as numpy's.
 *
 *   V, G_hat [T][N][K] float32, updated in place (G_hat NULL unless D_hat)
 *   u        the learner's uniform block [T][block][N]; steps use rows first..first+n-1
 *   greedy   [T][N] int32: argmax_a V (ties to the lowest action), kept current here
 *   window   [T] float64: each step's G is added to it, in step order
 *   actions [T][N], r [T][N]: the last step's
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    int32_t T, N, K, block, first, n;
    int32_t reward;        /* 0 G, 1 D, 2 D_hat */
    int32_t counterfactual; /* D_hat's entry: 0 default, 1 taken, 2 expected under the policy */
    int32_t default_action;
    int32_t ema, approx_ema; /* 0 eq: old + alpha (target - old); 1 algorithm2: alpha old + (1 - alpha) target */
    float epsilon, scale;   /* scale = float32(K / epsilon): u / epsilon picks the random action */
    float alpha, approx_alpha;
    float alpha_c, approx_alpha_c; /* 1 - alpha rounded from double, as numpy's (1.0 - alpha) */
    float p_other, p_greedy; /* the policy's probabilities: epsilon / K, (1 - epsilon) + epsilon / K */
    double capacity;
} BarParams;

/* Float32 arithmetic on tiny values, without the CPU's slow path.
 *
 * Under D, the agents on a crowded night earn f(x) - f(x - 1) ~ 1e-40, and their table
 * entries end between 2^-125 and 2^-110: an EMA step then has subnormal operands or
 * intermediates, and every float op with a subnormal input or result takes a microcode
 * assist (measured: the updates of a 500,000-step D run spent most of their time on one
 * add). Flushing them to zero would change which night is greedy. So ema() computes
 * with both values scaled by 2^64, where nothing is subnormal, and rounds as the
 * unscaled float32 ops would:
 * - scaling is exact: an exponent add for a normal value, the integer mantissa times
 *   2^-85 for a subnormal one (every float32 is a multiple of 2^-149, 2^-85 scaled);
 * - an op whose unscaled result is normal rounds the same at both scales;
 * - a sum or difference whose unscaled result is subnormal is exact at both scales;
 * - a product that would be subnormal (below 2^-62 scaled) is rounded instead to the
 *   original subnormal grid, in double: the exact product plus and minus 1.5 * 2^-33,
 *   whose binade has that ulp, ties to even; its sign is the product's (a product
 *   that rounds to zero is a signed zero);
 * - unscaling is an exponent subtract, or, below 2^-62, the integer grid value.
 * Values below 2^63 in magnitude (so nothing overflows at scale) and alpha in [0, 1]
 * take this path, with no branch on the data but a rare one for a subnormal result;
 * others take the plain float ops. One method for every case, both EMA forms: the
 * integer emulation this replaces was a long dependency chain.
 * tests/test_fused.py checks the two against numpy on tiny, mixed, huge, non-finite
 * and boundary values. */
static inline uint32_t f2u(float f) { uint32_t u; memcpy(&u, &f, sizeof u); return u; }
static inline float u2f(uint32_t u) { float f; memcpy(&f, &u, sizeof f); return f; }

#define TINY_EXP 17 /* biased float32 exponents below this: |x| < 2^-110 */

static inline int tiny(float x) { return ((f2u(x) >> 23) & 0xFF) < TINY_EXP; }

/* |x| < 2^63, finite: scaled by 2^64 it stays below 2^127 */
static inline int small(float x) { return ((f2u(x) >> 23) & 0xFF) <= 189; }

/* x * 2^64, exactly */
static inline float up64(float x) {
    const uint32_t b = f2u(x), sign = b & 0x80000000u;
    const uint32_t sub = sign | f2u((float)(int32_t)(b & 0x7FFFFF) * 0x1p-85f);
    return u2f((b & 0x7F800000u) ? b + (64u << 23) : sub);
}

/* r / 2^64 for r on the 2^-85 grid, exactly; a subnormal result is rare, and a branch
 * the predictor learns */
static inline float down64(float r) {
    const uint32_t b = f2u(r);
    if (__builtin_expect(((b >> 23) & 0xFF) >= 65, 1)) return u2f(b - (64u << 23));
    return u2f((b & 0x80000000u) | (uint32_t)(fabsf(r) * 0x1p85f));
}

/* cond ? x : y as a bit select: the compiler turns a ternary here into a branch, which
 * the data makes unpredictable */
static inline float pick(int cond, float x, float y) {
    const uint32_t m = 0u - (uint32_t)cond;
    return u2f((f2u(x) & m) | (f2u(y) & ~m));
}

/* c * x for x scaled by 2^64 and 0 <= c <= 1, rounded as the unscaled float32 product */
static inline float mul_scaled(float c, float x) {
    const float p = c * x;
    const double M = 0x1.8p-33;
    const float q = copysignf((float)(((double)c * (double)x + M) - M), p);
    return pick(fabsf(p) < 0x1p-62f, q, p);
}

/* The plain float32 form: form 0 eq: old + alpha (target - old); 1 algorithm2:
 * alpha old + (1 - alpha) target. The same result as ema(), only slower where an
 * operand or an intermediate is subnormal. */
static inline float plain_ema(float old, float target, float alpha, float alpha_c, int form) {
    return form == 0 ? old + alpha * (target - old) : alpha * old + alpha_c * target;
}

/* the scaled form, for small old and target; alpha, alpha_c in [0, 1] */
static inline float scaled_ema(float old, float target, float alpha, float alpha_c, int form) {
    const float o = up64(old), t = up64(target);
    return down64(form == 0 ? o + mul_scaled(alpha, t - o) : mul_scaled(alpha, o) + mul_scaled(alpha_c, t));
}

static inline int unit(float a) { return a >= 0.0f && a <= 1.0f; }

static inline float ema(float old, float target, float alpha, float alpha_c, int form) {
    if (small(old) && small(target) && unit(alpha) && unit(alpha_c))
        return scaled_ema(old, target, alpha, alpha_c, form);
    return plain_ema(old, target, alpha, alpha_c, form);
}

/* For tests: ema over arrays, as the kernel computes it. */
void dr_bar_ema(int64_t n, const float *old, const float *target, float alpha, float alpha_c, int32_t form,
                float *out) {
    for (int64_t i = 0; i < n; i++) out[i] = ema(old[i], target[i], alpha, alpha_c, form);
}

static inline double night_value(double x, double c) { return x * exp(-x / c); }

/* numpy's summation order for a contiguous row (pairwise_sum in its loops): eight
 * running sums below 128 entries, so G rounds exactly as the numpy path's */
static double pairwise_sum(const double *a, int n) {
    if (n < 8) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += a[i];
        return s;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; j++) r[j] = a[j];
        int i = 8;
        for (; i < n - n % 8; i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[i + j];
        double s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) s += a[i];
        return s;
    }
    int half = n / 2;
    half -= half % 8;
    return pairwise_sum(a, half) + pairwise_sum(a + half, n - half);
}

/* The reference's action order (learners/value_table.py order_keys): float32 bits as
 * a signed integer whose order is the float's (-0.0 below +0.0, NaN above +inf);
 * between equal keys the lower action comes first. */
static inline int32_t order_key(float v) {
    const int32_t i = (int32_t)f2u(v);
    return i ^ ((i >> 31) & 0x7FFFFFFF);
}

/* x before y in that order; a strict float comparison decides all but equal values
 * (+-0.0 among them) and NaN, which go to the keys */
static inline int key_less(float x, float y) {
    if (x < y) return 1;
    if (x > y) return 0;
    return order_key(x) < order_key(y);
}

static inline int beats(const float *v, int a, int b) {
    const float x = v[a], y = v[b];
    if (x > y) return 1;
    if (x < y) return 0;
    const int32_t ka = order_key(x), kb = order_key(y);
    return ka > kb || (ka == kb && a < b);
}

/* The first in that order among the actions other than ``skip``, branch-free: each
 * action's key with its index below it (lower actions win ties), the largest kept. */
static int best_but(const float *v, int K, int skip) {
    int64_t best = INT64_MIN;
    for (int k = 0; k < K; k++) {
        const int64_t key = k == skip ? INT64_MIN : (int64_t)order_key(v[k]) * 256 + (255 - k);
        best = key > best ? key : best;
    }
    return 255 - (int)(best & 0xFF);
}

/* The updates of one step of one trial after its G: each agent's reward, its value
 * entry, its greedy action and runner-up. Inlined once per reward and for the last
 * step or not (REWARD, LAST constants), with the parameters in a local copy, so no
 * branch on either and no reload of a parameter after each store remains in the loop.
 * An update takes ema()'s exact path only where its target can be tiny: G is one
 * value per step and D one per night, checked once; D_hat's reward per agent. */
static inline __attribute__((always_inline)) void
update_agents(const int REWARD, const int LAST, const BarParams P, const int N, const int K,
              const int32_t *restrict a, float *restrict Vt, float *restrict Ht, int32_t *restrict greedy,
              int32_t *restrict second, const float *restrict df, const uint8_t *restrict dtiny, const double g,
              int64_t *restrict actions, float *restrict r_out) {
    const float gf = (float)g;
    const int gtiny = tiny(gf);
    for (int i = 0; i < N; i++) {
        const int ai = a[i], gi = greedy[i];
        float r;
        int checked;
        if (REWARD == 0) {
            r = gf;
            checked = gtiny;
        } else if (REWARD == 1) {
            r = df[ai];
            checked = dtiny[ai];
        } else {
            float *h = Ht + (size_t)i * K;
            const float entry = gtiny ? ema(h[ai], gf, P.approx_alpha, P.approx_alpha_c, P.approx_ema)
                                      : plain_ema(h[ai], gf, P.approx_alpha, P.approx_alpha_c, P.approx_ema);
            h[ai] = entry;
            float cf;
            if (P.counterfactual == 0) {
                cf = h[P.default_action];
            } else if (P.counterfactual == 1) {
                cf = entry;
            } else {
                cf = 0.0f;
                for (int k = 0; k < K; k++) cf += (k == gi ? P.p_greedy : P.p_other) * h[k];
            }
            r = (float)(g - (double)cf);
            checked = tiny(r);
        }
        float *vi = Vt + (size_t)i * K;
        const float old = vi[ai];
        vi[ai] = checked ? ema(old, r, P.alpha, P.alpha_c, P.ema) : plain_ema(old, r, P.alpha, P.alpha_c, P.ema);
        if (K > 1) {
            const int si = second[i];
            if (ai == gi) {
                if (beats(vi, si, gi)) { greedy[i] = si; second[i] = best_but(vi, K, si); }
            } else if (ai == si) {
                if (beats(vi, si, gi)) { greedy[i] = si; second[i] = gi; }
                else if (key_less(vi[ai], old)) second[i] = best_but(vi, K, gi);
            } else if (beats(vi, ai, gi)) {
                greedy[i] = ai; second[i] = gi;
            } else if (beats(vi, ai, si)) {
                second[i] = ai;
            }
        }
        if (LAST) {
            actions[i] = ai;
            r_out[i] = r;
        }
    }
}

/* Returns 0, or -1 if scratch memory could not be allocated.
 *
 * Loop order: one trial at a time through its n steps, so its tables stay in cache.
 * Each agent's greedy action g and runner-up s (the best action other than g) are
 * kept current through the updates; a full scan of a row is needed only when the
 * greedy entry falls below the runner-up or the runner-up itself falls. */
int dr_bar_steps(const BarParams *p, float *V, float *G_hat, const float *u, int32_t *greedy_tab, double *window,
                 double *g_last, int64_t *actions, float *r_out) {
    const BarParams P = *p;
    const int T = P.T, N = P.N, K = P.K;
    int32_t *a = malloc(sizeof(int32_t) * (size_t)N * 2);
    int32_t *cnt = malloc(sizeof(int32_t) * 4 * (size_t)K);
    double *x = malloc(sizeof(double) * 2 * (size_t)K);
    float *df = malloc(sizeof(float) * (size_t)K);
    uint8_t *dtiny = malloc((size_t)K);
    if (!a || !cnt || !x || !df || !dtiny) { free(a); free(cnt); free(x); free(df); free(dtiny); return -1; }
    int32_t *second = a + N;
    double *d = x + K;
    const float eps = P.epsilon, scale = P.scale;
    const int explore = eps > 0;
    for (int t = 0; t < T; t++) {
        float *Vt = V + (size_t)t * N * K;
        float *Ht = G_hat ? G_hat + (size_t)t * N * K : NULL;
        int32_t *greedy = greedy_tab + (size_t)t * N;
        for (int i = 0; i < N; i++) second[i] = K > 1 ? best_but(Vt + (size_t)i * K, K, greedy[i]) : 0;
        for (int s = 0; s < P.n; s++) {
            const float *restrict ut = u + ((size_t)t * P.block + P.first + s) * N;
            /* branch-free and vectorized: exploring is a coin flip the predictor cannot learn */
            for (int i = 0; i < N; i++) {
                const int64_t ra = (int64_t)(ut[i] * scale);
                const int rnd = ra < K - 1 ? (int)ra : K - 1;
                a[i] = (explore && ut[i] < eps) ? rnd : greedy[i];
            }
            /* four histograms: no store-to-load chain on a busy night */
            memset(cnt, 0, sizeof(int32_t) * 4 * (size_t)K);
            int i = 0;
            for (; i + 4 <= N; i += 4) {
                cnt[a[i]]++;
                cnt[K + a[i + 1]]++;
                cnt[2 * K + a[i + 2]]++;
                cnt[3 * K + a[i + 3]]++;
            }
            for (; i < N; i++) cnt[a[i]]++;
            for (int k = 0; k < K; k++) {
                x[k] = (double)(cnt[k] + cnt[K + k] + cnt[2 * K + k] + cnt[3 * K + k]);
                double f = night_value(x[k], P.capacity);
                d[k] = x[k] > 0 ? f - night_value(x[k] - 1.0 > 0 ? x[k] - 1.0 : 0.0, P.capacity) : 0.0;
                x[k] = f; /* x now holds each night's share of G */
                df[k] = (float)d[k];
                dtiny[k] = (uint8_t)tiny(df[k]);
            }
            const double g = pairwise_sum(x, K);
            window[t] += g;
            int64_t *act_t = actions + (size_t)t * N;
            float *r_t = r_out + (size_t)t * N;
#define UPDATE(R, L) update_agents(R, L, P, N, K, a, Vt, Ht, greedy, second, df, dtiny, g, act_t, r_t)
            if (s == P.n - 1) {
                g_last[t] = g;
                if (P.reward == 0) UPDATE(0, 1); else if (P.reward == 1) UPDATE(1, 1); else UPDATE(2, 1);
            } else {
                if (P.reward == 0) UPDATE(0, 0); else if (P.reward == 1) UPDATE(1, 0); else UPDATE(2, 0);
            }
#undef UPDATE
        }
    }
    free(a);
    free(cnt);
    free(x);
    free(df);
    free(dtiny);
    return 0;
}
