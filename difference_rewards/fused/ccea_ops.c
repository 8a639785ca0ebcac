/* A CCEA generation's bookkeeping around the episodes (learners/ccea.py), in C: the
 * mutation, the successors' approximator copies, the starts, the survivors and the
 * champion. The random numbers come in already drawn, from the learner's torch
 * generators in the eager order, so both engines draw the same mutations, teams and
 * picks. Built with -ffp-contract=off (build.py): the mutation's noise * std, then +
 * weight, and the starts round as torch's float32 operations do.
 *
 * Shapes (per trial r, population i, member j): pop [R][N][k][P], params [R][N][k][NA]
 * (individual-scope approximators; NA = 0 without), u [R][N][k][P] and z [R][N][k][m]
 * the mutation's uniforms and normals; a trial's other uniforms are one row of
 * `rest` (stride `rs`): team keys, starts, greedy draws, pick keys, in that order.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* The mutation's weights (CCEALearner.mutate): per row of u [rows][P], the indices of
 * its m largest values, largest first (torch.topk's order: NaN above every number;
 * ties, which torch leaves unspecified, to the lower index). idx [rows][m] out.
 * Each value becomes a distinct 64-bit key, the float's order in the high half and
 * P - 1 - its index in the low one, so a max names its pick. A tournament over blocks
 * of 16 keys: each pick takes the best block maximum, then rescans only that block
 * (an insertion list took 4-5x as long: its shifts and branches do not vectorise).
 * key: P + ceil(P / 16) scratch. */
#define TOP_BLOCK 16
static inline int64_t max_keys(const int64_t *k, int n) {
    int64_t best = INT64_MIN;
    for (int j = 0; j < n; j++) best = k[j] > best ? k[j] : best;
    return best;
}

static void top_m_row(int32_t P, int32_t m, const float *v, int64_t *out, int64_t *key) {
    const int nb = (P + TOP_BLOCK - 1) / TOP_BLOCK;
    int64_t *block = key + P;
#pragma omp simd
    for (int j = 0; j < P; j++) {
        float x = v[j];
        int32_t b;
        memcpy(&b, &x, sizeof b);
        b = x != x ? 0x7fc00000 : (x == 0.0f ? 0 : b); /* one NaN, one zero */
        b = b >= 0 ? b : b ^ 0x7fffffff;               /* ordered as the floats, above INT32_MIN */
        key[j] = (int64_t)b * 4294967296LL + (P - 1 - j);
    }
    for (int c = 0; c < nb; c++) {
        const int lo = c * TOP_BLOCK, n = P - lo < TOP_BLOCK ? P - lo : TOP_BLOCK;
        block[c] = max_keys(key + lo, n);
    }
    for (int k = 0; k < m; k++) {
        const int j = P - 1 - (int)(max_keys(block, nb) & 0xffffffff);
        out[k] = j;
        key[j] = INT64_MIN; /* taken */
        const int c = j / TOP_BLOCK, lo = c * TOP_BLOCK, n = P - lo < TOP_BLOCK ? P - lo : TOP_BLOCK;
        block[c] = max_keys(key + lo, n);
    }
}

static int64_t *top_m_scratch(int32_t P) {
    return malloc(sizeof(int64_t) * ((size_t)P + (P + TOP_BLOCK - 1) / TOP_BLOCK));
}

/* top-m of each of `rows` rows; returns -1 (nothing written) for a bad m or no memory */
int dr_top_m(int64_t rows, int32_t P, int32_t m, const float *u, int64_t *idx) {
    if (m <= 0 || m > P) return -1;
    int64_t *key = top_m_scratch(P);
    if (!key) return -1;
    for (int64_t row = 0; row < rows; row++) top_m_row(P, m, u + row * P, idx + row * m, key);
    free(key);
    return 0;
}

/* The first index of the largest value of f [n], NaN above every number (torch.argmax);
 * `taken` entries (if given) are skipped as -inf would be. */
static int arg_best(const float *f, int n, const uint8_t *taken) {
    int pick = 0;
    float best = taken && taken[0] ? -INFINITY : f[0];
    for (int j = 1; j < n; j++) {
        float v = taken && taken[j] ? -INFINITY : f[j];
        if ((isnan(v) && !isnan(best)) || (!isnan(best) && v > best)) { best = v; pick = j; }
    }
    return pick;
}

/* Epsilon-greedy survival of one population (CCEALearner.select): k picks of 2k members
 * in order; a greedy pick takes the best remaining, else the remaining member with the
 * largest random key. greedy [k] (0/1), keys [k][2k] (one row per pick), keep [k] out. */
static void select_one(int k, const float *f, const uint8_t *greedy, const float *keys, int64_t *keep,
                       uint8_t *taken) {
    const int K2 = 2 * k;
    memset(taken, 0, (size_t)K2);
    for (int slot = 0; slot < k; slot++) {
        int pick;
        if (greedy[slot]) {
            pick = arg_best(f, K2, taken);
        } else {
            const float *key = keys + (size_t)slot * K2;
            pick = 0;
            float best = taken[0] ? -1.0f : key[0];
            for (int j = 1; j < K2; j++) {
                float v = taken[j] ? -1.0f : key[j];
                if (v > best) { best = v; pick = j; }
            }
        }
        taken[pick] = 1;
        keep[slot] = pick;
    }
}

/* select_one for M populations: fitness [M][2k], greedy [M][k], keys [M][k][2k] */
void dr_select(int32_t M, int32_t k, const float *fitness, const uint8_t *greedy, const float *keys, int64_t *keep) {
    uint8_t *taken = malloc((size_t)2 * k);
    if (!taken) return;
    for (int m = 0; m < M; m++)
        select_one(k, fitness + (size_t)m * 2 * k, greedy + (size_t)m * k, keys + (size_t)m * k * 2 * k,
                   keep + (size_t)m * k, taken);
    free(taken);
}

/* Steps 1 and 3 of a generation before the episodes:
 *   pop2 [R][N][2k][P]: the parents, then each parent's successor, N(0, std) added to
 *   the m weights of the largest uniforms (z[..][q] * std to weight idx[q]);
 *   params2 [R][N][2k][NA]: each successor starts from its parent's approximator;
 *   starts [R][B][N][2] = world/2 + box * (u - 0.5) from rest[r][s0 ...].
 * Returns -1 (nothing written) if scratch memory could not be allocated. */
int dr_ccea_prepare(int32_t R, int32_t N, int32_t k, int32_t P, int32_t m, int32_t NA, const float *pop,
                    const float *u, const float *z, float std, const float *params, float *pop2, float *params2,
                    const float *rest, int64_t rs, int64_t s0, int32_t B, float half, float box, float *starts) {
    int64_t *key = m > 0 ? top_m_scratch(P) : NULL;
    int64_t *idx = m > 0 ? malloc(sizeof(int64_t) * (size_t)m) : NULL;
    if (m > 0 && (!key || !idx)) { free(key); free(idx); return -1; }
    for (size_t ri = 0; ri < (size_t)R * N; ri++) {
        const float *src = pop + ri * k * P;
        float *dst = pop2 + ri * 2 * k * P;
        memcpy(dst, src, sizeof(float) * (size_t)k * P);
        memcpy(dst + (size_t)k * P, src, sizeof(float) * (size_t)k * P);
        for (int j = 0; j < k && m > 0; j++) {
            const size_t row = ri * k + j;
            float *child = dst + (size_t)(k + j) * P;
            top_m_row(P, m, u + row * P, idx, key);
            for (int q = 0; q < m; q++) {
                const float noise = z[row * m + q] * std;
                child[idx[q]] = child[idx[q]] + noise;
            }
        }
        if (NA > 0) {
            memcpy(params2 + ri * 2 * k * NA, params + ri * k * NA, sizeof(float) * (size_t)k * NA);
            memcpy(params2 + (ri * 2 + 1) * k * NA, params + ri * k * NA, sizeof(float) * (size_t)k * NA);
        }
    }
    for (int r = 0; r < R; r++) {
        const float *us = rest + r * rs + s0;
        float *out = starts + (size_t)r * B * N * 2;
        for (size_t q = 0; q < (size_t)B * N * 2; q++) {
            const float off = box * (us[q] - 0.5f);
            out[q] = half + off;
        }
    }
    free(key);
    free(idx);
    return 0;
}

/* Steps 4 and 5 after the episodes: team b's fitness of population i, tf [R][N][2k],
 * to its member perm[r][i][b] (fitness [R][N][2k] out); epsilon-greedy survival with
 * greedy = rest[r][g0 + i*k + s] >= eps and pick keys rest[r][k0 + (i*k + s)*2k ...]
 * (keep [R][N][k] out); the survivors' networks (pop_new, params_new) and each
 * population's fittest member (champion [R][N][P]).
 * Returns -1 (nothing written) if scratch memory could not be allocated. */
int dr_ccea_finish(int32_t R, int32_t N, int32_t k, int32_t P, int32_t NA, float eps, const float *tf,
                   const int64_t *perm, const float *rest, int64_t rs, int64_t g0, int64_t k0, const float *pop2,
                   const float *params2, float *fitness, int64_t *keep, float *pop_new, float *params_new,
                   float *champion) {
    const int K2 = 2 * k;
    uint8_t *scratch = malloc((size_t)K2 + k);
    if (!scratch) return -1;
    uint8_t *taken = scratch, *greedy = scratch + K2;
    for (int r = 0; r < R; r++)
        for (int i = 0; i < N; i++) {
            const size_t ri = (size_t)r * N + i;
            float *f = fitness + ri * K2;
            for (int b = 0; b < K2; b++) f[perm[ri * K2 + b]] = tf[ri * K2 + b];
            const float *ug = rest + r * rs + g0 + (size_t)i * k;
            for (int s = 0; s < k; s++) greedy[s] = ug[s] >= eps;
            int64_t *kp = keep + ri * k;
            select_one(k, f, greedy, rest + r * rs + k0 + (size_t)i * k * K2, kp, taken);
            for (int s = 0; s < k; s++) {
                memcpy(pop_new + (ri * k + s) * P, pop2 + (ri * K2 + kp[s]) * P, sizeof(float) * P);
                if (NA > 0)
                    memcpy(params_new + (ri * k + s) * NA, params2 + (ri * K2 + kp[s]) * NA, sizeof(float) * NA);
            }
            memcpy(champion + ri * P, pop2 + (ri * K2 + arg_best(f, K2, NULL)) * P, sizeof(float) * P);
        }
    free(scratch);
    return 0;
}

/* rover_episode.c's dr_rover_episode_hooked, passed in by address (its own build's
 * flags), and its per-trial hook */
typedef int (*trial_hook)(void *ctx, int32_t r, int32_t done);
typedef int (*episode_fn)(const void *p, const float *members, int32_t M, const int64_t *perm, float *approx,
                          const float *starts, const float *pois, const float *poi_val, float *fitness, float *g_sum,
                          double *sq_err, float *d_err, const float *noise, trial_hook hook, void *ctx);

/* Each population's teams: perm [R][N][2k] = the argsort of its team keys rest[r][i*2k
 * ...] (ascending, as torch.argsort). Returns 1, with perm unspecified, if a row has two
 * equal keys (or a NaN): torch orders those its own way, so the caller sorts with torch. */
static int team_order(int32_t R, int32_t N, int32_t K2, const float *rest, int64_t rs, int64_t *perm) {
    for (int r = 0; r < R; r++)
        for (int i = 0; i < N; i++) {
            const float *key = rest + r * rs + (size_t)i * K2;
            int64_t *out = perm + ((size_t)r * N + i) * K2;
            for (int b = 0; b < K2; b++) { /* insertion sort of the indices by key */
                int q = b;
                while (q > 0 && key[out[q - 1]] > key[b]) { out[q] = out[q - 1]; q--; }
                out[q] = b;
            }
            for (int b = 0; b < K2; b++)
                if ((b > 0 && !(key[out[b - 1]] < key[out[b]])) || key[out[b]] != key[out[b]]) return 1;
        }
    return 0;
}

/* dr_ccea_generation's arrays, for its hook */
typedef struct {
    const int32_t *dims;
    const int64_t *at;
    const float *hyper, *pop, *u, *z, *params, *rest;
    const int64_t *perm;
    float *pop2, *params2, *starts, *team_fitness, *fitness, *pop_new, *params_new, *champion;
    int64_t *keep;
} Generation;

/* the episodes' hook: trial r's mutation and starts (dr_ccea_prepare) just before its
 * teams run, its survivors and champion (dr_ccea_finish) just after */
static int generation_hook(void *ctx, int32_t r, int32_t done) {
    const Generation *c = ctx;
    const int32_t N = c->dims[1], k = c->dims[2], P = c->dims[3], m = c->dims[4], NA = c->dims[5], K2 = 2 * k;
    const size_t nk = (size_t)N * k, nk2 = (size_t)N * K2;
    const int64_t rs = c->at[0];
    const float *rr = c->rest + r * rs;
    float *pop2_r = c->pop2 + r * nk2 * P, *params2_r = NA > 0 ? c->params2 + r * nk2 * NA : NULL;
    if (!done)
        return dr_ccea_prepare(1, N, k, P, m, NA, c->pop + r * nk * P, c->u ? c->u + r * nk * P : NULL,
                               c->z ? c->z + r * nk * m : NULL, c->hyper[0], NA > 0 ? c->params + r * nk * NA : NULL,
                               pop2_r, params2_r, rr, rs, c->at[1], K2, c->hyper[2], c->hyper[3],
                               c->starts + (size_t)r * K2 * N * 2);
    return dr_ccea_finish(1, N, k, P, NA, c->hyper[1], c->team_fitness + r * nk2, c->perm + r * nk2, rr, rs, c->at[2],
                          c->at[3], pop2_r, params2_r, c->fitness + r * nk2, c->keep + r * nk, c->pop_new + r * nk * P,
                          NA > 0 ? c->params_new + r * nk * NA : NULL, c->champion + (size_t)r * N * P);
}

/* A whole generation in one call, for a run's speed at one trial: the teams (unless
 * `perm_given`; returns 1 with nothing else done where torch must sort them), then the
 * episodes of teams perm [R][N][2k], each trial's dr_ccea_prepare just before its teams
 * run and its dr_ccea_finish just after (so a trial's parents and successors, networks
 * and approximators, about 0.75 MB at 10 rovers with D_hat, stay in the caches from the
 * mutation to the survivors, while the episodes fill their blocks of lanes with the
 * next trial's teams),
 * then each trial's best team G, mean member fitness and, if `measured`, mean over the
 * steps of d_err [T][R] (stats [3][R]; the means summed in double) and the
 * approximators' squared-error count (sq_count, R * 2k * N * T more).
 * dims: R, N, k, P, m, NA, T, measured; at: rest's row stride and where its starts, greedy
 * draws and pick keys begin; hyper: mutation std, epsilon, world / 2, start box.
 * `approx` is what the episodes train: params2 in individual scope, else the
 * per-population networks (or NULL). Returns 0, or -1 if scratch memory could not be
 * allocated. */
int dr_ccea_generation(const int32_t *dims, const int64_t *at, const float *hyper, const float *pop, const float *u,
                       const float *z, const float *params, const float *rest, int32_t perm_given, int64_t *perm,
                       float *pop2, float *params2, float *starts, episode_fn episode, const void *ep, float *approx,
                       const float *pois, const float *poi_val, float *team_fitness, float *g_sum, double *sq_err,
                       double *sq_count, float *d_err, const float *noise, float *fitness, int64_t *keep,
                       float *pop_new, float *params_new, float *champion, float *stats) {
    const int32_t R = dims[0], N = dims[1], k = dims[2], T = dims[6], measured = dims[7];
    const int K2 = 2 * k;
    if (!perm_given && team_order(R, N, K2, rest, at[0], perm)) return 1;
    Generation c = {dims, at, hyper, pop, u, z, params, rest, perm, pop2, params2, starts, team_fitness, fitness,
                    pop_new, params_new, champion, keep};
    if (episode(ep, pop2, K2, perm, approx, starts, pois, poi_val, team_fitness, g_sum, sq_err, d_err, noise,
                generation_hook, &c))
        return -1;
    if (sq_count) *sq_count += (double)R * K2 * N * T;
    for (int r = 0; r < R; r++) {
        const float *gr = g_sum + (size_t)r * K2, *fr = fitness + (size_t)r * N * K2;
        float best = gr[0];
        for (int b = 1; b < K2; b++) /* a NaN wins, as in torch's max */
            best = (gr[b] > best || gr[b] != gr[b]) && best == best ? gr[b] : best;
        double sum = 0.0;
        for (int q = 0; q < N * K2; q++) sum += fr[q];
        stats[r] = best;
        stats[R + r] = (float)(sum / ((double)N * K2));
        double d_sum = 0.0; /* each trial's own sum: a torch mean over [T, R] rounds by R */
        for (int t = 0; t < T && measured; t++) d_sum += d_err[(size_t)t * R + r];
        stats[2 * R + r] = measured ? (float)(d_sum / T) : 0.0f;
    }
    return 0;
}
