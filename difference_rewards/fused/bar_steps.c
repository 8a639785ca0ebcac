/* Steps of the value-table learner on the bar problem, fused: the same math as
 * difference_rewards/learners/value_table.py (epsilon-greedy), domains/bar.py and,
 * for D_hat, approximators/table.py, in one loop per trial instead of a dozen numpy
 * passes per step. The uniforms come from the learner's numpy streams, so a seed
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

static inline float ema(float old, float target, float alpha, float alpha_c, int form) {
    return form == 0 ? old + alpha * (target - old) : alpha * old + alpha_c * target;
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

/* Returns 0, or -1 if scratch memory could not be allocated. */
static inline int argmax(const float *v, int K) {
    int best = 0;
    float bv = v[0];
    for (int k = 1; k < K; k++)
        if (v[k] > bv) { bv = v[k]; best = k; } /* ties: the lowest action */
    return best;
}

int dr_bar_steps(const BarParams *p, float *V, float *G_hat, const float *u, int32_t *greedy_tab, double *window,
                 double *g_last, int64_t *actions, float *r_out) {
    const int T = p->T, N = p->N, K = p->K;
    int32_t *a = malloc(sizeof(int32_t) * (size_t)N);
    double *x = malloc(sizeof(double) * 2 * (size_t)K);
    if (!a || !x) { free(a); free(x); return -1; }
    double *d = x + K;
    for (int s = 0; s < p->n; s++) {
        for (int t = 0; t < T; t++) {
            float *Vt = V + (size_t)t * N * K;
            const float *ut = u + ((size_t)t * p->block + p->first + s) * N;
            int32_t *greedy = greedy_tab + (size_t)t * N;
            for (int k = 0; k < K; k++) x[k] = 0.0;
            for (int i = 0; i < N; i++) {
                int act = greedy[i];
                if (p->epsilon > 0 && ut[i] < p->epsilon) {
                    int64_t ra = (int64_t)(ut[i] * p->scale);
                    act = ra < K - 1 ? (int)ra : K - 1;
                }
                a[i] = act;
                x[act] += 1.0;
            }
            for (int k = 0; k < K; k++) {
                double f = night_value(x[k], p->capacity);
                d[k] = x[k] > 0 ? f - night_value(x[k] - 1.0 > 0 ? x[k] - 1.0 : 0.0, p->capacity) : 0.0;
                x[k] = f; /* x now holds each night's share of G */
            }
            double g = pairwise_sum(x, K);
            window[t] += g;
            if (s == p->n - 1) g_last[t] = g;
            const float gf = (float)g;
            float *Ht = G_hat ? G_hat + (size_t)t * N * K : NULL;
            for (int i = 0; i < N; i++) {
                float r;
                if (p->reward == 0) {
                    r = gf;
                } else if (p->reward == 1) {
                    r = (float)d[a[i]];
                } else {
                    float *h = Ht + (size_t)i * K;
                    float entry = ema(h[a[i]], gf, p->approx_alpha, p->approx_alpha_c, p->approx_ema);
                    h[a[i]] = entry;
                    float cf;
                    if (p->counterfactual == 0) {
                        cf = h[p->default_action];
                    } else if (p->counterfactual == 1) {
                        cf = entry;
                    } else {
                        cf = 0.0f;
                        for (int k = 0; k < K; k++) cf += (k == greedy[i] ? p->p_greedy : p->p_other) * h[k];
                    }
                    r = (float)(g - (double)cf);
                }
                float *vi = Vt + (size_t)i * K;
                const int ai = a[i], gi = greedy[i];
                const float old = vi[ai];
                const float nv = ema(old, r, p->alpha, p->alpha_c, p->ema);
                vi[ai] = nv;
                /* the greedy action after this one change: a rescan only if the greedy entry fell */
                if (ai == gi) {
                    if (nv < old) greedy[i] = argmax(vi, K);
                } else if (nv > vi[gi] || (nv == vi[gi] && ai < gi)) {
                    greedy[i] = ai;
                }
                if (s == p->n - 1) {
                    actions[(size_t)t * N + i] = a[i];
                    r_out[(size_t)t * N + i] = r;
                }
            }
        }
    }
    free(a);
    free(x);
    return 0;
}
