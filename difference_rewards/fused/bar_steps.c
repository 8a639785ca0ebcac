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
 *   second   [T][N] int32: the best action but the greedy one, kept current here
 *            (computed first where second_fresh is set)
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
    int32_t second_fresh;   /* 1: second_tab is to be computed from V and greedy (else it is current) */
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

#if defined(__AVX512F__) && !defined(DR_NO_SIMD)
#include <immintrin.h>
#define DR_SIMD 1
/* The same choice and updates, 16 agents at a time in AVX-512 lanes (compiled where
 * the CPU has it; DR_NO_SIMD builds the scalar loops only, as tests/test_fused.py does
 * too). ema_v() rounds as ema() does; the greedy bookkeeping is beats() on order keys
 * (a float comparison never disagrees with them); a lane whose row must be touched or
 * whose runner-up must be rescanned is done in scalar after the vector stores. */
typedef __m512 f16;
typedef __m512i i16;

static inline i16 bits(f16 x) { return _mm512_castps_si512(x); }
static inline f16 flt(i16 x) { return _mm512_castsi512_ps(x); }
static inline i16 splat(int32_t v) { return _mm512_set1_epi32(v); }

static inline f16 up64_v(f16 x) {
    const i16 b = bits(x), sign = _mm512_and_si512(b, splat((int32_t)0x80000000u));
    const f16 m = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_and_si512(b, splat(0x7FFFFF))), _mm512_set1_ps(0x1p-85f));
    const i16 sub = _mm512_or_si512(sign, bits(m));
    const __mmask16 normal = _mm512_test_epi32_mask(b, splat(0x7F800000));
    return flt(_mm512_mask_blend_epi32(normal, sub, _mm512_add_epi32(b, splat(64 << 23))));
}

static inline f16 down64_v(f16 r) {
    const i16 b = bits(r);
    const __mmask16 normal = _mm512_cmpge_epi32_mask(_mm512_and_si512(_mm512_srli_epi32(b, 23), splat(0xFF)), splat(65));
    const f16 mag = _mm512_mul_ps(_mm512_abs_ps(r), _mm512_set1_ps(0x1p85f));
    const i16 sub = _mm512_or_si512(_mm512_and_si512(b, splat((int32_t)0x80000000u)), _mm512_cvttps_epi32(mag));
    return flt(_mm512_mask_blend_epi32(normal, sub, _mm512_sub_epi32(b, splat(64 << 23))));
}

/* c * x in double, plus and minus 1.5 * 2^-33: the product on the subnormal grid */
static inline __m256 grid_half(__m512d c, __m256 x) {
    const __m512d M = _mm512_set1_pd(0x1.8p-33);
    return _mm512_cvtpd_ps(_mm512_sub_pd(_mm512_add_pd(_mm512_mul_pd(c, _mm512_cvtps_pd(x)), M), M));
}

static inline f16 mul_scaled_v(float c, f16 x) {
    const f16 p = _mm512_mul_ps(_mm512_set1_ps(c), x);
    const __m512d cd = _mm512_set1_pd((double)c);
    const __m256 lo = grid_half(cd, _mm512_castps512_ps256(x));
    const __m256 hi = grid_half(cd, _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(x), 1)));
    const f16 q = _mm512_castpd_ps(_mm512_insertf64x4(_mm512_castps_pd(_mm512_castps256_ps512(lo)), _mm256_castps_pd(hi), 1));
    const i16 qs = _mm512_or_si512(_mm512_and_si512(bits(q), splat(0x7FFFFFFF)),
                                   _mm512_and_si512(bits(p), splat((int32_t)0x80000000u)));
    const __mmask16 sub = _mm512_cmp_ps_mask(_mm512_abs_ps(p), _mm512_set1_ps(0x1p-62f), _CMP_LT_OQ);
    return _mm512_mask_blend_ps(sub, p, flt(qs));
}

static inline f16 plain_ema_v(f16 old, f16 target, float alpha, float alpha_c, int form) {
    const f16 a = _mm512_set1_ps(alpha);
    return form == 0 ? _mm512_add_ps(old, _mm512_mul_ps(a, _mm512_sub_ps(target, old)))
                     : _mm512_add_ps(_mm512_mul_ps(a, old), _mm512_mul_ps(_mm512_set1_ps(alpha_c), target));
}

static inline __mmask16 small_v(f16 x) {
    return _mm512_cmple_epi32_mask(_mm512_and_si512(_mm512_srli_epi32(bits(x), 23), splat(0xFF)), splat(189));
}

/* lanes of ordinary size: zero, or 2^-100 <= |x| < inf */
static inline __mmask16 ordinary_v(f16 x) {
    const i16 e = _mm512_and_si512(_mm512_srli_epi32(bits(x), 23), splat(0xFF));
    return (_mm512_cmpge_epi32_mask(e, splat(27)) & _mm512_cmple_epi32_mask(e, splat(254))) |
           _mm512_testn_epi32_mask(bits(x), splat(0x7FFFFFFF));
}

/* alpha and alpha_c as ema_v() needs them: ``scaled`` both in [0, 1] (else every lane
 * takes ema()'s plain ops in scalar), ``plain`` also each 0 or at least 2^-20 */
typedef struct { int scaled, plain; } Alphas;

static inline int ordinary_alpha(float a) { return a == 0.0f || a >= 0x1p-20f; }

static inline Alphas alphas(float alpha, float alpha_c) {
    const Alphas m = {unit(alpha) && unit(alpha_c), unit(alpha) && unit(alpha_c) && ordinary_alpha(alpha) &&
                                                        ordinary_alpha(alpha_c)};
    return m;
}

/* ema() in 16 lanes. Where every old value and target is of ordinary size (and so
 * are the alphas), no operand or intermediate of the plain ops is subnormal but by a
 * rare cancellation, which costs time and not exactness: the plain ops, whose chain is
 * short. Otherwise the scaled method; huge or non-finite lanes take ema()'s plain ops
 * one by one, so a NaN keeps the operand order's payload. */
static inline f16 ema_v(f16 old, f16 target, float alpha, float alpha_c, int form, Alphas m) {
    if (m.plain && (ordinary_v(old) & ordinary_v(target)) == 0xFFFF) return plain_ema_v(old, target, alpha, alpha_c, form);
    const __mmask16 ok = m.scaled ? small_v(old) & small_v(target) : 0;
    const f16 o = up64_v(old), t = up64_v(target);
    f16 res = down64_v(form == 0 ? _mm512_add_ps(o, mul_scaled_v(alpha, _mm512_sub_ps(t, o)))
                                 : _mm512_add_ps(mul_scaled_v(alpha, o), mul_scaled_v(alpha_c, t)));
    if (__builtin_expect(ok != 0xFFFF, 0)) {
        float o16[16], t16[16], r16[16];
        _mm512_storeu_ps(o16, old);
        _mm512_storeu_ps(t16, target);
        _mm512_storeu_ps(r16, res);
        for (int j = 0; j < 16; j++)
            if (!((ok >> j) & 1)) r16[j] = plain_ema(o16[j], t16[j], alpha, alpha_c, form);
        res = _mm512_loadu_ps(r16);
    }
    return res;
}

static inline i16 key_v(f16 v) {
    const i16 i = bits(v);
    return _mm512_xor_si512(i, _mm512_and_si512(_mm512_srai_epi32(i, 31), splat(0x7FFFFFFF)));
}

/* beats(): x's key above y's, or equal keys and x's action lower */
static inline __mmask16 beats_v(i16 kx, i16 ax, i16 ky, i16 ay) {
    return _mm512_cmpgt_epi32_mask(kx, ky) | (_mm512_cmpeq_epi32_mask(kx, ky) & _mm512_cmplt_epi32_mask(ax, ay));
}

static inline f16 gather(i16 idx, const float *base) { return _mm512_i32gather_ps(idx, base, 4); }

/* update_agents() for agents 0..16*floor(N/16)-1; returns how many it did.
 *
 * Each agent's greedy and runner-up entries of V (its pair) live in gv and sv while
 * the call runs, and for D_hat its G_hat entry at the greedy action in hg; V and G_hat
 * hold the rest and get these back when the call ends. Most agents take their greedy
 * action, so they need no gather and no scatter (each costs about as much with one
 * lane on as with 16): only a lane that explores or whose greedy action or runner-up
 * changes touches the tables, in scalar. */
static inline __attribute__((always_inline)) int
update_agents_v(const int REWARD, const int LAST, const BarParams P, const int N, const int K,
                const int32_t *restrict a, float *restrict Vt, float *restrict Ht, int32_t *restrict greedy,
                int32_t *restrict second, float *restrict gv, float *restrict sv, float *restrict hg, float *restrict hd,
                const float *restrict df, const double g, int64_t *restrict actions, float *restrict r_out) {
    const Alphas m_v = alphas(P.alpha, P.alpha_c), m_h = alphas(P.approx_alpha, P.approx_alpha_c);
    const f16 gf = _mm512_set1_ps((float)g);
    const __m512d gd = _mm512_set1_pd(g);
    const f16 df16 = K <= 16 ? _mm512_loadu_ps(df) : _mm512_setzero_ps(); /* df holds 16 entries at least */
    const i16 dflt = splat(P.default_action);
    const int n16 = N - N % 16;
    for (int i = 0; i < n16; i += 16) {
        const i16 ai = _mm512_loadu_si512(a + i), gi = _mm512_loadu_si512(greedy + i), si = _mm512_loadu_si512(second + i);
        const __mmask16 isg = _mm512_cmpeq_epi32_mask(ai, gi), iss = K > 1 ? _mm512_cmpeq_epi32_mask(ai, si) : 0;
        const __mmask16 other = (__mmask16)~(isg | iss);
        const f16 vg = _mm512_loadu_ps(gv + i);
        const f16 vs = K > 1 ? _mm512_loadu_ps(sv + i) : vg;
        f16 old = _mm512_mask_blend_ps(isg, vs, vg);
        f16 hga = _mm512_setzero_ps(), entry = hga, h_old = hga; /* D_hat: G_hat at greedy, the new entry */
        if (REWARD == 2) {
            hga = _mm512_loadu_ps(hg + i);
            h_old = hga;
        }
        /* lanes off the greedy action read the rows, each by a masked broadcast (a
         * vector reload of lanes stored one by one would wait for the stores) */
        for (unsigned m = (__mmask16)~isg; m; m &= m - 1) {
            const int j = __builtin_ctz(m);
            const __mmask16 one = (__mmask16)(1u << j);
            const size_t at = (size_t)(i + j) * K + a[i + j];
            if (other & one) old = _mm512_mask_broadcastss_ps(old, one, _mm_load_ss(Vt + at));
            if (REWARD == 2) h_old = _mm512_mask_broadcastss_ps(h_old, one, _mm_load_ss(Ht + at));
        }
        f16 r;
        if (REWARD == 0) {
            r = gf;
        } else if (REWARD == 1) {
            r = K <= 16 ? _mm512_permutexvar_ps(ai, df16) : gather(ai, df);
        } else {
            entry = ema_v(h_old, gf, P.approx_alpha, P.approx_alpha_c, P.approx_ema, m_h);
            f16 cf = entry; /* taken */
            if (P.counterfactual == 0) { /* G_hat at the default action, after this update: hd mirrors it */
                const __mmask16 took = _mm512_cmpeq_epi32_mask(ai, dflt);
                cf = _mm512_mask_blend_ps(took, _mm512_loadu_ps(hd + i), entry);
                _mm512_storeu_ps(hd + i, cf);
            }
            const __m256 lo = _mm512_cvtpd_ps(_mm512_sub_pd(gd, _mm512_cvtps_pd(_mm512_castps512_ps256(cf))));
            const __m256 hi = _mm512_cvtpd_ps(_mm512_sub_pd(
                gd, _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(cf), 1)))));
            r = _mm512_castpd_ps(_mm512_insertf64x4(_mm512_castps_pd(_mm512_castps256_ps512(lo)), _mm256_castps_pd(hi), 1));
        }
        const f16 nv = ema_v(old, r, P.alpha, P.alpha_c, P.ema, m_v);
        __mmask16 s_wins = 0, a_wins = 0, a_second = 0, fell = 0;
        if (K > 1) {
            const i16 kn = key_v(nv);
            const i16 kg = _mm512_mask_blend_epi32(isg, key_v(vg), kn), ks = _mm512_mask_blend_epi32(iss, key_v(vs), kn);
            s_wins = beats_v(ks, si, kg, gi) & (isg | iss);
            a_wins = beats_v(kn, ai, kg, gi) & other;
            a_second = beats_v(kn, ai, ks, si) & other & (__mmask16)~a_wins;
            fell = iss & (__mmask16)~s_wins & _mm512_cmplt_epi32_mask(kn, key_v(old));
            i16 ng = _mm512_mask_blend_epi32(s_wins, gi, si);
            ng = _mm512_mask_blend_epi32(a_wins, ng, ai);
            i16 ns = _mm512_mask_blend_epi32(s_wins & iss, si, gi);
            ns = _mm512_mask_blend_epi32(a_wins, ns, gi);
            ns = _mm512_mask_blend_epi32(a_second, ns, ai);
            _mm512_storeu_si512(greedy + i, ng);
            _mm512_storeu_si512(second + i, ns);
            const __mmask16 s_old_g = (iss & s_wins) | a_wins;
            _mm512_storeu_ps(sv + i, _mm512_mask_blend_ps(s_old_g, _mm512_mask_blend_ps((iss & (__mmask16)~s_wins) | a_second, vs, nv), vg));
        }
        /* the lanes whose action is, or becomes, the greedy one: their new entry is greedy */
        const __mmask16 to_greedy = (isg & (__mmask16)~s_wins) | (iss & s_wins) | a_wins;
        _mm512_storeu_ps(gv + i, _mm512_mask_blend_ps(to_greedy, _mm512_mask_blend_ps(isg & s_wins, vg, vs), nv));
        if (REWARD == 2) _mm512_storeu_ps(hg + i, _mm512_mask_blend_ps(to_greedy, hga, entry));
        /* the lanes that touch the rows: an entry leaves an agent's pair, one outside it
         * changes, or (the greedy entry lost its place, the runner-up fell) the pair goes
         * back to the row and the runner-up is rescanned: the best but the greedy */
        const unsigned fix = (unsigned)(other | (s_wins & isg) | fell | (REWARD == 2 ? iss : 0));
        if (fix) {
            float n16[16], g16[16], s16[16], e16[16], h16[16];
            int32_t gi16[16], si16[16];
            _mm512_storeu_ps(n16, nv);
            _mm512_storeu_ps(g16, vg);
            _mm512_storeu_ps(s16, vs);
            _mm512_storeu_si512(gi16, gi);
            _mm512_storeu_si512(si16, si);
            if (REWARD == 2) {
                _mm512_storeu_ps(e16, entry);
                _mm512_storeu_ps(h16, hga);
            }
            for (unsigned m = fix; m; m &= m - 1) {
                const int j = __builtin_ctz(m), ij = i + j;
                float *row = Vt + (size_t)ij * K;
                if ((other >> j) & 1) {
                    if (((a_wins | a_second) >> j) & 1) row[si16[j]] = s16[j]; /* the old runner-up leaves */
                    else row[a[ij]] = n16[j];
                } else if (((s_wins & isg) | fell) >> j & 1) {
                    row[gi16[j]] = (isg >> j) & 1 ? n16[j] : g16[j];
                    row[si16[j]] = (iss >> j) & 1 ? n16[j] : s16[j];
                    second[ij] = best_but(row, K, greedy[ij]);
                    sv[ij] = row[second[ij]];
                }
                if (REWARD == 2) {
                    float *h = Ht + (size_t)ij * K;
                    if (greedy[ij] != gi16[j]) { /* the greedy action moved: its G_hat entry goes back */
                        h[gi16[j]] = (isg >> j) & 1 ? e16[j] : h16[j];
                        if ((isg >> j) & 1) hg[ij] = h[greedy[ij]];
                    }
                    if (!((to_greedy >> j) & 1) && !((isg >> j) & 1)) h[a[ij]] = e16[j];
                }
            }
        }
        if (LAST) {
            _mm512_storeu_si512(actions + i, _mm512_cvtepi32_epi64(_mm512_castsi512_si256(ai)));
            _mm512_storeu_si512(actions + i + 8, _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64(ai, 1)));
            _mm512_storeu_ps(r_out + i, r);
        }
    }
    return n16;
}

/* The epsilon-greedy choice of agents 0..16*floor(N/16)-1 and their histogram into
 * cnt[0..K-1], for K <= 16: one compare per night and a popcount per 16 agents (a
 * memory histogram's increments on a busy night form a chain). Returns how many. */
static int choose_and_count_v(const float *restrict ut, const int32_t *restrict greedy, const int N, const int K,
                              const float eps, const float scale, const int explore, int32_t *restrict a,
                              int32_t *restrict cnt) {
    const int n16 = N - N % 16;
    const f16 e = _mm512_set1_ps(eps), sc = _mm512_set1_ps(scale);
    const i16 top = splat(K - 1);
    int32_t c[16] = {0};
    for (int i = 0; i < n16; i += 16) {
        const f16 u = _mm512_loadu_ps(ut + i);
        /* u / eps picks the random action; only lanes with u < eps use it, and there the
         * product is below K + 1 (validation keeps K / eps finite) */
        const i16 rnd = _mm512_max_epi32(_mm512_min_epi32(_mm512_cvttps_epi32(_mm512_mul_ps(u, sc)), top),
                                         _mm512_setzero_si512()); /* never outside the row, whatever scale is */
        const __mmask16 ex = explore ? _mm512_cmp_ps_mask(u, e, _CMP_LT_OQ) : 0;
        const i16 av = _mm512_mask_blend_epi32(ex, _mm512_loadu_si512(greedy + i), rnd);
        _mm512_storeu_si512(a + i, av);
        for (int k = 0; k < K; k++) c[k] += __builtin_popcount((unsigned)_mm512_cmpeq_epi32_mask(av, splat(k)));
    }
    for (int k = 0; k < K; k++) cnt[k] += c[k];
    return n16;
}
#endif

/* For tests: ema over arrays, as the kernel computes it: ``simd`` 1 in 16 lanes where
 * this build has them (returns 1 then), 0 in scalar. */
int32_t dr_bar_ema(int64_t n, const float *old, const float *target, float alpha, float alpha_c, int32_t form,
                   int32_t simd, float *out) {
    int64_t i = 0;
    (void)simd;
#ifdef DR_SIMD
    if (simd)
        for (; i + 16 <= n; i += 16)
            _mm512_storeu_ps(out + i, ema_v(_mm512_loadu_ps(old + i), _mm512_loadu_ps(target + i), alpha, alpha_c,
                                            form, alphas(alpha, alpha_c)));
#endif
    for (; i < n; i++) out[i] = ema(old[i], target[i], alpha, alpha_c, form);
#ifdef DR_SIMD
    return simd != 0;
#else
    return 0;
#endif
}

/* Returns 0, or -1 if scratch memory could not be allocated.
 *
 * Loop order: one trial at a time through its n steps, so its tables stay in cache.
 * Each agent's greedy action g and runner-up s (the best action other than g) are
 * kept current through the updates; a full scan of a row is needed only when the
 * greedy entry falls below the runner-up or the runner-up itself falls. */
int dr_bar_steps(const BarParams *p, float *V, float *G_hat, const float *u, int32_t *greedy_tab, int32_t *second_tab,
                 double *window, double *g_last, int64_t *actions, float *r_out) {
    const BarParams P = *p;
    const int T = P.T, N = P.N, K = P.K;
    int32_t *a = malloc(sizeof(int32_t) * (size_t)N);
    /* V at each agent's greedy action and runner-up, G_hat at the greedy action */
    float *gv = malloc(sizeof(float) * 4 * (size_t)N), *sv = gv ? gv + N : NULL, *hg = gv ? gv + 2 * (size_t)N : NULL;
    float *hd = gv ? gv + 3 * (size_t)N : NULL; /* G_hat at the default action, mirrored */
    int32_t *cnt = malloc(sizeof(int32_t) * 4 * (size_t)K);
    double *x = malloc(sizeof(double) * 2 * (size_t)K);
    double *F = malloc(sizeof(double) * ((size_t)N + 1)); /* each attendance's night value, once per call */
    float *df = calloc((size_t)(K > 16 ? K : 16), sizeof(float));
    uint8_t *dtiny = malloc((size_t)K);
    if (!a || !gv || !cnt || !x || !F || !df || !dtiny) {
        free(a); free(gv); free(cnt); free(x); free(F); free(df); free(dtiny);
        return -1;
    }
    for (int c = 0; c <= N; c++) F[c] = night_value((double)c, P.capacity);
    double *d = x + K;
    const float eps = P.epsilon, scale = P.scale;
    const int explore = eps > 0;
#ifdef DR_SIMD
    /* the lanes' indices are int32; D_hat's expected counterfactual runs in scalar */
    const int simd = (int64_t)N * K < INT32_MAX - 16 && !(P.reward == 2 && P.counterfactual == 2);
    const int n_pair = simd ? N - N % 16 : 0; /* the agents whose pair is in gv, sv */
#else
    const int n_pair = 0;
#endif
    for (int t = 0; t < T; t++) {
        float *Vt = V + (size_t)t * N * K;
        float *Ht = G_hat ? G_hat + (size_t)t * N * K : NULL;
        int32_t *greedy = greedy_tab + (size_t)t * N;
        int32_t *second = second_tab + (size_t)t * N;
        if (P.second_fresh)
            for (int i = 0; i < N; i++) second[i] = K > 1 ? best_but(Vt + (size_t)i * K, K, greedy[i]) : 0;
        for (int i = 0; i < n_pair; i++) {
            gv[i] = Vt[(size_t)i * K + greedy[i]];
            sv[i] = Vt[(size_t)i * K + second[i]];
            if (Ht) {
                hg[i] = Ht[(size_t)i * K + greedy[i]];
                hd[i] = Ht[(size_t)i * K + P.default_action];
            }
        }
        for (int s = 0; s < P.n; s++) {
            const float *restrict ut = u + ((size_t)t * P.block + P.first + s) * N;
            memset(cnt, 0, sizeof(int32_t) * 4 * (size_t)K);
            int i = 0;
#ifdef DR_SIMD
            if (K <= 16) i = choose_and_count_v(ut, greedy, N, K, eps, scale, explore, a, cnt);
#endif
            /* branch-free and vectorized: exploring is a coin flip the predictor cannot learn */
            for (int j = i; j < N; j++) {
                const int64_t ra = (int64_t)(ut[j] * scale);
                const int rnd = ra < 0 ? 0 : ra < K - 1 ? (int)ra : K - 1;
                a[j] = (explore && ut[j] < eps) ? rnd : greedy[j];
            }
            /* four histograms: no store-to-load chain on a busy night */
            for (; i + 4 <= N; i += 4) {
                cnt[a[i]]++;
                cnt[K + a[i + 1]]++;
                cnt[2 * K + a[i + 2]]++;
                cnt[3 * K + a[i + 3]]++;
            }
            for (; i < N; i++) cnt[a[i]]++;
            for (int k = 0; k < K; k++) {
                x[k] = (double)(cnt[k] + cnt[K + k] + cnt[2 * K + k] + cnt[3 * K + k]);
                const int c = (int)x[k];
                const double f = F[c];
                d[k] = c > 0 ? f - F[c - 1] : 0.0;
                x[k] = f; /* x now holds each night's share of G */
                df[k] = (float)d[k];
                dtiny[k] = (uint8_t)tiny(df[k]);
            }
            const double g = pairwise_sum(x, K);
            window[t] += g;
            int64_t *act_t = actions + (size_t)t * N;
            float *r_t = r_out + (size_t)t * N;
#ifdef DR_SIMD
#define UPDATE(R, L)                                                                                      \
    do {                                                                                                  \
        const int v = simd ? update_agents_v(R, L, P, N, K, a, Vt, Ht, greedy, second, gv, sv, hg, hd, df, g, act_t, r_t) : 0; \
        update_agents(R, L, P, N - v, K, a + v, Vt + (size_t)v * K, Ht ? Ht + (size_t)v * K : NULL, greedy + v,  \
                      second + v, df, dtiny, g, act_t + v, r_t + v);                                      \
    } while (0)
#else
#define UPDATE(R, L) update_agents(R, L, P, N, K, a, Vt, Ht, greedy, second, df, dtiny, g, act_t, r_t)
#endif
            if (s == P.n - 1) {
                g_last[t] = g;
                if (P.reward == 0) UPDATE(0, 1); else if (P.reward == 1) UPDATE(1, 1); else UPDATE(2, 1);
            } else {
                if (P.reward == 0) UPDATE(0, 0); else if (P.reward == 1) UPDATE(1, 0); else UPDATE(2, 0);
            }
#undef UPDATE
        }
        for (int i = 0; i < n_pair; i++) { /* the pairs back into V (second first: with one action they coincide) */
            Vt[(size_t)i * K + second[i]] = sv[i];
            Vt[(size_t)i * K + greedy[i]] = gv[i];
            if (Ht) Ht[(size_t)i * K + greedy[i]] = hg[i];
        }
    }
    free(a);
    free(gv);
    free(cnt);
    free(x);
    free(F);
    free(df);
    free(dtiny);
    return 0;
}
