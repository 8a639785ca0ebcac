/* One CCEA generation's rover episodes, fused: the same math as the eager torch
 * path (difference_rewards/domains/rover.py, nets.py, approximators/mlp.py,
 * learners/ccea.py), written as loops over the teams of a trial so the compiler
 * vectorises across teams. tests/test_fused.py checks it against the eager path.
 *
 * Layouts are "lane-last": the B teams of a set of lanes (16 teams, of one trial or
 * two; a whole trial in population scope) are the innermost axis. The teams' networks
 * are tiled by blocks of V lanes, so a block's weights are one contiguous run:
 *   policy  [N][B/V][NP][V] flat 8 -> H tanh -> 2 tanh networks (nets.py layout)
 *   approx  [N][B/V][NA][V] individual scope, or [R][N][NA] population scope;
 *                           10 -> HA tanh -> 1 networks
 *   pos     [N][B]          x and y, from the starts
 *   pois    [P][B]          x, y and value, each lane its trial's
 *   fitness [N][B], g_sum [B]; out to [R][N][Bv], [R][Bv], and d_err [T][R] (measure only)
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* glibc's libmvec has SIMD tanhf; without -DDR_NO_MVEC the loops call it. */
#ifndef DR_NO_MVEC
#pragma omp declare simd notinbranch
#endif
extern float tanhf(float);

#define OBS 8
#define ACT 2
#define XIN (OBS + ACT)

typedef struct {
    int32_t R, B, Bv, N, P, T, H, HA; /* B lanes (padded to whole vectors), Bv of them real teams */
    int32_t reward;         /* -1 none (evaluation), 0 G, 1 D, 2 D_hat, 3 fitness critic */
    int32_t clip_axis;      /* 0: clip the move's norm, 1: each coordinate */
    int32_t population;     /* approximator scope: 1 one network per population */
    int32_t cf_actual;      /* counterfactual state: 0 zero, 1 the agent's sensors */
    int32_t measure;        /* write d_err */
    int32_t local;          /* D_hat's first term: 0 the broadcast G_t, 1 the agent's own G_hat(s_i, a_i) */
    int32_t before;         /* G_hat terms from the network before this step's update (1) or after (0) */
    int32_t critic;         /* reward 3, the fitness critic: its aggregate over the steps, 1 max, 2 mean */
    float world, move_limit, delta_min, radius, sensor_radius; /* radius <= 0: none */
    float lr;
} Params;

#define V 8 /* lanes per block: the Python side pads B to a multiple */
/* V floats as one value: GCC and clang map it to whatever vectors the CPU has */
typedef float vf __attribute__((vector_size(4 * V), aligned(4)));
#define LD(ptr) (*(const vf *)(ptr))
#define ST(ptr) (*(vf *)(ptr))
typedef int32_t vi __attribute__((vector_size(4 * V), aligned(4)));
/* m ? a : b, lane by lane, for a comparison's mask m (GCC and clang lower it to a blend) */
#define SEL(m, a, b) ((vf)(((m) & (vi)(a)) | (~(m) & (vi)(b))))

/* the quadrant (0-3) masks of an object seen at sign(dx) = sx, sign(dy) = sy, as the
 * eager path tests them, so an object on an axis goes where it goes there */
static inline void quadrant(vi sx, vi sy, vi *up, vi *right) {
    *up = sx + 2 * sy >= 0;
    *right = 2 * sx - sy >= 0;
}

/* add c to the quadrant sums q[4] by the masks */
static inline void add_quadrant(vf c, vi up, vi right, vf *q) {
    const vf zero = {0};
    vf cu = SEL(up, c, zero), cd = c - cu;
    q[0] += SEL(right, cu, zero);
    q[1] += SEL(right, zero, cu);
    q[2] += SEL(right, zero, cd);
    q[3] += SEL(right, cd, zero);
}

/* value / max(d2, delta_min^2) of an object (dx, dy) away, 0 past a sensor radius */
static inline vf closeness(vf dx, vf dy, vf val, float dmin2, int limit, float r2) {
    const vf zero = {0};
    vf d2 = dx * dx + dy * dy;
    vf c = val / SEL(d2 > dmin2, d2, zero + dmin2);
    return limit ? SEL(d2 <= r2, c, zero) : c;
}

/* sensors of every rover at (x, y) [N][B], POIs at (px, py) of values pv [P][B]
 * -> s [N][OBS][B] (POI quadrants, then rover ones), V lanes at a time so a rover's
 * sums stay in registers. Each pair of rovers is measured once: j sees i at minus the offset at which i sees j (the same d2, the
 * opposite signs), and its sums take the terms in the same ascending order as i's. */
static void sense(const Params *p, const float *x, const float *y, const float *px, const float *py,
                  const float *pv, float *s) {
    const int B = p->B, N = p->N, P = p->P;
    const float dmin2 = p->delta_min * p->delta_min;
    const int limit = p->sensor_radius > 0;
    const float r2 = p->sensor_radius * p->sensor_radius;
    const vf zero = {0};
    const vi none = {0};
    for (int i = 0; i < N; i++)
        for (int k = 4; k < OBS; k++) memset(s + ((size_t)i * OBS + k) * B, 0, sizeof(float) * B);
    for (int b0 = 0; b0 < B; b0 += V)
        for (int i = 0; i < N; i++) {
            const vf xi = LD(x + (size_t)i * B + b0), yi = LD(y + (size_t)i * B + b0);
            float *si = s + (size_t)i * OBS * B + b0;
            vf q[OBS];
            for (int k = 0; k < OBS; k++) q[k] = k < 4 ? zero : LD(si + (size_t)k * B); /* rovers before i */
            for (int j = 0; j < P; j++) {
                vf dx = LD(px + (size_t)j * B + b0) - xi, dy = LD(py + (size_t)j * B + b0) - yi;
                vi up, right;
                quadrant((dx < 0) - (dx > 0), (dy < 0) - (dy > 0), &up, &right); /* true is -1 */
                add_quadrant(closeness(dx, dy, LD(pv + (size_t)j * B + b0), dmin2, limit, r2), up, right, q);
            }
            for (int j = i + 1; j < N; j++) {
                float *sj = s + (size_t)j * OBS * B + b0;
                vf dx = LD(x + (size_t)j * B + b0) - xi, dy = LD(y + (size_t)j * B + b0) - yi;
                vf c = closeness(dx, dy, zero + 1.0f, dmin2, limit, r2);
                vi sx = (dx < 0) - (dx > 0), sy = (dy < 0) - (dy > 0), up, right;
                quadrant(sx, sy, &up, &right);
                add_quadrant(c, up, right, q + 4);
                quadrant(none - sx, none - sy, &up, &right); /* i as j sees it */
                vf qj[4];
                for (int k = 0; k < 4; k++) qj[k] = LD(sj + (size_t)(4 + k) * B);
                add_quadrant(c, up, right, qj);
                for (int k = 0; k < 4; k++) ST(sj + (size_t)(4 + k) * B) = qj[k];
            }
            for (int k = 0; k < OBS; k++) ST(si + (size_t)k * B) = q[k];
        }
}

/* G_t [B] and, if d != NULL, D_i,t [N][B] at (x, y) (POIs as in sense); V lanes at a
 * time, each POI's nearest and second-nearest rover kept in registers */
static void evaluate(const Params *p, const float *x, const float *y, const float *px, const float *py,
                     const float *pv, float *g, float *d) {
    const int B = p->B, N = p->N, P = p->P;
    const float dmin2 = p->delta_min * p->delta_min;
    const int limit = p->radius > 0;
    const float r2 = p->radius * p->radius;
    const vf zero = {0}, inf = zero + INFINITY;
    if (d) memset(d, 0, sizeof(float) * (size_t)N * B);
    for (int b0 = 0; b0 < B; b0 += V) {
        vf gb = zero;
        for (int j = 0; j < P; j++) {
            const vf pxj = LD(px + (size_t)j * B + b0), pyj = LD(py + (size_t)j * B + b0),
                     pvj = LD(pv + (size_t)j * B + b0);
            vf first = inf, second = inf;
            vi near = {0};
            for (int i = 0; i < N; i++) {
                vf dx = pxj - LD(x + (size_t)i * B + b0), dy = pyj - LD(y + (size_t)i * B + b0);
                vf d2 = dx * dx + dy * dy;
                vf v = SEL(d2 > dmin2, d2, zero + dmin2);
                if (limit) v = SEL(d2 > r2, inf, v);
                vi closer = v < first;
                second = SEL(closer, first, SEL(v < second, v, second));
                near = (closer & i) | (~closer & near);
                first = SEL(closer, v, first);
            }
            vf near_term = pvj / first;
            gb += near_term;
            if (d) {
                vf gap = near_term - pvj / second;
                for (int l = 0; l < V; l++) d[(size_t)near[l] * B + b0 + l] += gap[l];
            }
        }
        ST(g + b0) = gb;
    }
}

/* tanh of V lanes, inline: within 2 ulp of the correctly rounded value for every
 * float (96% exact; checked exhaustively), odd, NaN to NaN; not monotonic at the last
 * ulp (adjacent floats can come out 1 ulp out of order). tanh|x| = m / (m + 2) with
 * m = e^(2|x|) - 1, which keeps small |x| accurate; e^r - 1's polynomial is a
 * least-squares fit in relative error. Inline, so the units stay in registers (a
 * libmvec call clobbers every vector register), and 1.3-1.6x as fast as one. */
static inline vf vtanh(vf x) {
    const vf zero = {0};
    const vi sign = (vi)x & (int32_t)0x80000000;
    const vf a = (vf)((vi)x & 0x7fffffff);
    const vf y = 2.0f * SEL(a > 9.0f, zero + 9.0f, a); /* tanh(9) rounds to 1; NaN stays NaN to the end */
    const vf n = (y * 1.44269504088896341f + 12582912.0f) - 12582912.0f; /* round(y / ln 2) */
    const vf r = (y - n * 0.693359375f) - n * -2.12194440e-4f;           /* ln 2 in two parts */
    const vf er = r + r * r * (0.5f + r * (0.16666577756404877f + r * (0.04166685417294502f
                  + r * (0.008363140746951103f + r * 0.0013901268830522895f)))); /* e^r - 1 */
    const vf scale = (vf)((__builtin_convertvector(n, vi) + 127) << 23); /* 2^n */
    const vf m = scale * er + (scale - 1.0f);
    return (vf)((vi)(m / (m + 2.0f)) | sign);
}

/* vtanh of G blocks at once, step by step across them: the same operations, so the same
 * values, but the G independent chains side by side. One tanh is a chain of about 70
 * cycles; in program order the core overlapped too few of them (29 cycles a tanh here,
 * 12 interleaved by 4). */
#define G 4
static inline void vtanh_group(vf *x) {
    const vf zero = {0};
    vi sign[G];
    vf y[G], n[G], r[G], er[G], m[G];
    for (int q = 0; q < G; q++) {
        sign[q] = (vi)x[q] & (int32_t)0x80000000;
        const vf a = (vf)((vi)x[q] & 0x7fffffff);
        y[q] = 2.0f * SEL(a > 9.0f, zero + 9.0f, a);
    }
    for (int q = 0; q < G; q++) n[q] = (y[q] * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
    for (int q = 0; q < G; q++) r[q] = (y[q] - n[q] * 0.693359375f) - n[q] * -2.12194440e-4f;
    for (int q = 0; q < G; q++)
        er[q] = r[q] + r[q] * r[q] * (0.5f + r[q] * (0.16666577756404877f + r[q] * (0.04166685417294502f
                + r[q] * (0.008363140746951103f + r[q] * 0.0013901268830522895f))));
    for (int q = 0; q < G; q++) {
        const vf scale = (vf)((__builtin_convertvector(n[q], vi) + 127) << 23);
        m[q] = scale * er[q] + (scale - 1.0f);
    }
    for (int q = 0; q < G; q++) x[q] = (vf)((vi)(m[q] / (m[q] + 2.0f)) | sign[q]);
}

static inline void vtanh_n(vf *x, int n) {
    int u = 0;
    for (; u + G <= n; u += G) vtanh_group(x + u);
    for (; u < n; u++) x[u] = vtanh(x[u]);
}
#undef G

/* move(), for V lanes in registers: the displacement (mx, my) clipped, the position
 * (x, y) moved and kept in the world, and the move made written to (ax, ay) */
static inline void move_lanes(const Params *p, vf mx, vf my, float *x, float *y, float *ax, float *ay) {
    const vf zero = {0}, lim = zero + p->move_limit, w = zero + p->world;
    if (p->clip_axis) {
        mx = SEL(mx < -lim, -lim, SEL(mx > lim, lim, mx));
        my = SEL(my < -lim, -lim, SEL(my > lim, lim, my));
    } else {
        vf norm = mx * mx + my * my;
        for (int l = 0; l < V; l++) norm[l] = sqrtf(norm[l]);
        vf scale = lim / SEL(norm > 1e-12f, norm, zero + 1e-12f);
        scale = SEL(scale < 1.0f, scale, zero + 1.0f);
        mx *= scale;
        my *= scale;
    }
    const vf x0 = LD(x), y0 = LD(y);
    vf nx = x0 + mx, ny = y0 + my;
    nx = SEL(nx < 0.0f, zero, SEL(nx > w, w, nx));
    ny = SEL(ny < 0.0f, zero, SEL(ny > w, w, ny));
    ST(ax) = nx - x0;
    ST(ay) = ny - y0;
    ST(x) = nx;
    ST(y) = ny;
}

/* policy of rover i: s [OBS][B] -> move [ACT][B] (tanh, times the move limit),
 * V lanes at a time so each unit's sum stays in a register; with the rover's position
 * (rx, ry) (no action noise to add first) the move is made too, and `out` holds the
 * move made */
static void act(const Params *p, const float *w, const float *s, float *out, vf *hid, float *rx, float *ry) {
    const int B = p->B, H = p->H;
    const size_t NP = (size_t)OBS * H + H + (size_t)H * ACT + ACT;
    for (int b0 = 0; b0 < B; b0 += V) {
        const float *W1 = w + (size_t)b0 * NP, *b1 = W1 + (size_t)OBS * H * V, *W2 = b1 + (size_t)H * V,
                    *b2 = W2 + (size_t)H * ACT * V; /* this block's networks */
        vf x[OBS];
        for (int k = 0; k < OBS; k++) x[k] = LD(s + (size_t)k * B + b0);
        vf o[ACT];
        for (int h = 0; h < H; h++) {
            vf acc = LD(b1 + (size_t)h * V);
            for (int k = 0; k < OBS; k++) acc += x[k] * LD(W1 + ((size_t)k * H + h) * V);
            hid[h] = acc;
        }
        vtanh_n(hid, H);
        o[0] = LD(b2);
        o[1] = LD(b2 + V);
        for (int h = 0; h < H; h++) {
            o[0] += hid[h] * LD(W2 + ((size_t)h * ACT) * V);
            o[1] += hid[h] * LD(W2 + ((size_t)h * ACT + 1) * V);
        }
        vtanh_n(o, ACT);
        if (rx) {
            move_lanes(p, o[0] * p->move_limit, o[1] * p->move_limit, rx + b0, ry + b0, out + b0, out + B + b0);
            continue;
        }
        ST(out + b0) = o[0] * p->move_limit;
        ST(out + B + b0) = o[1] * p->move_limit;
    }
}

static void move(const Params *p, float *x, float *y, float *ax, float *ay) {
    const int B = p->B;
    const float lim = p->move_limit, w = p->world;
#pragma omp simd
    for (int b = 0; b < B; b++) {
        float mx = ax[b], my = ay[b];
        if (p->clip_axis) {
            mx = mx < -lim ? -lim : (mx > lim ? lim : mx);
            my = my < -lim ? -lim : (my > lim ? lim : my);
        } else {
            float norm = sqrtf(mx * mx + my * my);
            float scale = lim / (norm > 1e-12f ? norm : 1e-12f);
            scale = scale < 1.0f ? scale : 1.0f;
            mx *= scale;
            my *= scale;
        }
        float nx = x[b] + mx, ny = y[b] + my;
        nx = nx < 0.0f ? 0.0f : (nx > w ? w : nx);
        ny = ny < 0.0f ? 0.0f : (ny > w ? w : ny);
        ax[b] = nx - x[b]; /* the displacement the approximator sees */
        ay[b] = ny - y[b];
        x[b] = nx;
        y[b] = ny;
    }
}

/* G_hat of one block of V lanes on the first n_in inputs (the rest 0); pre: H blocks */
static vf forward_lanes(const Params *p, const float *w, const vf *x, int n_in, int b0, vf *pre) {
    const int H = p->HA;
    const size_t NA = (size_t)XIN * H + 2 * (size_t)H + 1;
    const float *W1 = w + (size_t)b0 * NA, *b1 = W1 + (size_t)XIN * H * V, *W2 = b1 + (size_t)H * V, *b2 = W2 + (size_t)H * V;
    for (int j = 0; j < H; j++) {
        vf acc = LD(b1 + (size_t)j * V);
        for (int k = 0; k < n_in; k++) acc += x[k] * LD(W1 + ((size_t)k * H + j) * V);
        pre[j] = acc;
    }
    vtanh_n(pre, H);
    vf y = LD(b2);
    for (int j = 0; j < H; j++) y += pre[j] * LD(W2 + (size_t)j * V);
    return y;
}

/* approx_step for one network per lane (individual scope), V lanes at a time; each
 * lane's error G_hat - G_t to err [B] (the caller sums their squares trial by trial) */
static void approx_step_lanes(const Params *p, float *w, const float *s, const float *a, const float *g,
                              float *r, float *err_out, vf *hid, vf *pre) {
    const int B = p->B, H = p->HA;
    const size_t NA = (size_t)XIN * H + 2 * (size_t)H + 1;
    const float lr = p->lr;
    for (int b0 = 0; b0 < B; b0 += V) {
        float *W1 = w + (size_t)b0 * NA, *b1 = W1 + (size_t)XIN * H * V, *W2 = b1 + (size_t)H * V,
              *b2 = W2 + (size_t)H * V; /* this block's networks */
        vf x[XIN];
        for (int k = 0; k < XIN; k++) x[k] = LD((k < OBS ? s + (size_t)k * B : a + (size_t)(k - OBS) * B) + b0);
        vf y = LD(b2);
        for (int j = 0; j < H; j++) {
            vf acc = LD(b1 + (size_t)j * V);
            for (int k = 0; k < XIN; k++) acc += x[k] * LD(W1 + ((size_t)k * H + j) * V);
            hid[j] = acc;
        }
        vtanh_n(hid, H);
        for (int j = 0; j < H; j++) y += hid[j] * LD(W2 + (size_t)j * V);
        vf err = y - LD(g + b0);
        ST(err_out + b0) = err;
        const int n_cf = p->cf_actual ? OBS : 0;
        vf first = p->local ? y : LD(g + b0), cf_before = y;
        if (p->before) cf_before = forward_lanes(p, w, x, n_cf, b0, pre);
        /* backpropagation (dh with W2 before its update), then G_hat(c) with the updated net */
        vf c2 = LD(b2) - lr * err;
        ST(b2) = c2;
        vf y0 = c2;
        for (int j = 0; j < H; j++) {
            float *wj = W2 + (size_t)j * V, *bj = b1 + (size_t)j * V;
            vf w2 = LD(wj);
            vf dh = err * w2 * (1.0f - hid[j] * hid[j]);
            w2 -= lr * err * hid[j];
            ST(wj) = w2;
            vf bias = LD(bj) - lr * dh;
            ST(bj) = bias;
            vf acc = bias;
            for (int k = 0; k < XIN; k++) {
                float *wk = W1 + ((size_t)k * H + j) * V;
                vf wv = LD(wk) - lr * x[k] * dh;
                ST(wk) = wv;
                if (k < OBS) acc += x[k] * wv;
            }
            pre[j] = p->cf_actual ? acc : bias;
        }
        if (p->before) {
            ST(r + b0) = first - cf_before;
            continue;
        }
        vtanh_n(pre, H);
        for (int j = 0; j < H; j++) y0 += pre[j] * LD(W2 + (size_t)j * V);
        if (p->local) first = forward_lanes(p, w, x, XIN, b0, pre);
        ST(r + b0) = first - y0;
    }
}

/* G_hat on the first n_in inputs (the rest 0), any scope: y [B]; h: H*B scratch */
static void forward_generic(const Params *p, const float *w, const float *s, const float *a, int n_in, float *y,
                            float *h) {
    const int B = p->B, H = p->HA, pop = p->population;
    const size_t L = pop ? 0 : (size_t)B, st = pop ? 1 : (size_t)B;
    const float *W1 = w, *b1 = w + (size_t)XIN * H * st, *W2 = b1 + (size_t)H * st, *b2 = W2 + (size_t)H * st;
    for (int b = 0; b < B; b++) y[b] = b2[L ? b : 0];
    for (int j = 0; j < H; j++) {
        float *hj = h + (size_t)j * B;
        for (int b = 0; b < B; b++) hj[b] = b1[j * st + (L ? b : 0)];
        for (int k = 0; k < n_in; k++) {
            const float *xk = k < OBS ? s + (size_t)k * B : a + (size_t)(k - OBS) * B;
            const float *wk = W1 + ((size_t)k * H + j) * st;
#pragma omp simd
            for (int b = 0; b < B; b++) hj[b] += xk[b] * wk[L ? b : 0];
        }
        const float *w2 = W2 + (size_t)j * st;
#pragma omp simd
        for (int b = 0; b < B; b++) y[b] += tanhf(hj[b]) * w2[L ? b : 0];
    }
}

/* One SGD step of rover i's approximator towards G_t on (s, a), then D_hat_i = G_t - G_hat(c).
 * Individual scope: one network per lane (w [NA][B]); population: one shared (w [NA]). */
static void approx_step(const Params *p, float *w, const float *s, const float *a, const float *g,
                        float *r, float *scratch, double *sq_err) {
    const int B = p->B, Bv = p->Bv, H = p->HA, pop = p->population;
    const size_t L = pop ? 0 : (size_t)B; /* a weight's stride over lanes */
    const size_t st = pop ? 1 : (size_t)B; /* stride between weights */
    float *W1 = w, *b1 = w + (size_t)XIN * H * st, *W2 = b1 + (size_t)H * st, *b2 = W2 + (size_t)H * st;
    float *h = scratch, *err = scratch + (size_t)H * B, *y = err + B;
    const float lr = p->lr;
    for (int b = 0; b < B; b++) y[b] = b2[0];
    if (!pop) memcpy(y, b2, sizeof(float) * B);
    for (int j = 0; j < H; j++) {
        float *hj = h + (size_t)j * B;
        for (int b = 0; b < B; b++) hj[b] = b1[j * st + (L ? b : 0)];
        for (int k = 0; k < XIN; k++) {
            const float *xk = k < OBS ? s + (size_t)k * B : a + (size_t)(k - OBS) * B;
            const float *wk = W1 + ((size_t)k * H + j) * st;
            if (pop) {
                float wv = wk[0];
#pragma omp simd
                for (int b = 0; b < B; b++) hj[b] += xk[b] * wv;
            } else {
#pragma omp simd
                for (int b = 0; b < B; b++) hj[b] += xk[b] * wk[b];
            }
        }
#pragma omp simd
        for (int b = 0; b < B; b++) hj[b] = tanhf(hj[b]);
    }
    for (int j = 0; j < H; j++) {
        const float *hj = h + (size_t)j * B;
        if (pop) {
            float wv = W2[j];
#pragma omp simd
            for (int b = 0; b < B; b++) y[b] += hj[b] * wv;
        } else {
            const float *wj = W2 + (size_t)j * B;
#pragma omp simd
            for (int b = 0; b < B; b++) y[b] += hj[b] * wj[b];
        }
    }
    double sq = 0.0;
    for (int b = 0; b < B; b++) err[b] = y[b] - g[b];
    for (int b = 0; b < Bv; b++) sq += (double)err[b] * err[b];
    *sq_err += sq;
    /* D_hat's two terms: first (G_t, or G_hat(s, a)) and cf = G_hat(c_s, 0) */
    float *first = y + B, *cf = first + B, *h2 = cf + B;
    for (int b = 0; b < B; b++) first[b] = p->local ? y[b] : g[b];
    if (p->before) forward_generic(p, w, s, a, p->cf_actual ? OBS : 0, cf, h2);
    /* backpropagation: dh_j = err * W2_j * (1 - h_j^2), with W2 before its update */
    for (int j = 0; j < H; j++) {
        float *hj = h + (size_t)j * B; /* overwritten by dh_j once W2_j is updated */
        if (pop) {
            float w2 = W2[j], gw2 = 0.0f;
            for (int b = 0; b < Bv; b++) gw2 += err[b] * hj[b];
            for (int b = 0; b < B; b++) hj[b] = err[b] * w2 * (1.0f - hj[b] * hj[b]);
            W2[j] -= lr * (gw2 / Bv);
        } else {
            float *w2 = W2 + (size_t)j * B;
#pragma omp simd
            for (int b = 0; b < B; b++) {
                float dh = err[b] * w2[b] * (1.0f - hj[b] * hj[b]);
                w2[b] -= lr * err[b] * hj[b];
                hj[b] = dh;
            }
        }
    }
    for (int j = 0; j < H; j++) {
        const float *dh = h + (size_t)j * B;
        for (int k = 0; k < XIN; k++) {
            const float *xk = k < OBS ? s + (size_t)k * B : a + (size_t)(k - OBS) * B;
            float *wk = W1 + ((size_t)k * H + j) * st;
            if (pop) {
                float gsum = 0.0f;
                for (int b = 0; b < Bv; b++) gsum += xk[b] * dh[b];
                wk[0] -= lr * (gsum / Bv);
            } else {
#pragma omp simd
                for (int b = 0; b < B; b++) wk[b] -= lr * xk[b] * dh[b];
            }
        }
        if (pop) {
            float gsum = 0.0f;
            for (int b = 0; b < Bv; b++) gsum += dh[b];
            b1[j] -= lr * (gsum / Bv);
        } else {
            float *bj = b1 + (size_t)j * B;
#pragma omp simd
            for (int b = 0; b < B; b++) bj[b] -= lr * dh[b];
        }
    }
    if (pop) {
        float gsum = 0.0f;
        for (int b = 0; b < Bv; b++) gsum += err[b];
        b2[0] -= lr * (gsum / Bv);
    } else {
#pragma omp simd
        for (int b = 0; b < B; b++) b2[b] -= lr * err[b];
    }
    if (p->before) { /* the terms were taken before the update */
        for (int b = 0; b < B; b++) r[b] = first[b] - cf[b];
        return;
    }
    forward_generic(p, w, s, a, p->cf_actual ? OBS : 0, cf, h);
    if (p->local) forward_generic(p, w, s, a, XIN, first, h);
#pragma omp simd
    for (int b = 0; b < B; b++) r[b] = first[b] - cf[b];
}

/* Lanes per set in the lane-independent settings (a multiple of V): a set runs its T
 * steps on its own, so its networks (policies and approximators, 230 KB at 10 rovers
 * with D_hat) stay in the core's cache over the episode, and a set can take the teams
 * of two trials. 16 lanes ran 0-4% faster than 8 (alternating rounds, 10 and 100
 * rovers with D_hat). */
#define SET (2 * V)

/* one episode call's arrays (see dr_rover_episode_hooked); lane g of the call plays
 * team g % Bv of trial g / Bv */
typedef struct {
    const float *members, *starts, *pois, *poi_val, *noise;
    const int64_t *perm;
    float *approx, *fitness, *g_sum;
    int32_t M;
    int64_t Lv;   /* the call's lanes: R * Bv */
    double *sq;   /* [R][T][N]: each trial's, step's and rover's sum of squared approximator errors */
    double *dabs; /* [R][T][N]: each trial's, step's and rover's sum of |D_hat - D| (measure only) */
} Episode;

/* one set's scratch, for up to W lanes */
typedef struct {
    float *s, *a, *g, *d, *r, *first, *second, *scratch, *X, *Y, *PX, *PY, *PV, *f, *gs, *PL, *AL, *err, *xs;
    vf *units;
    size_t *lane_at; /* each lane's trial's first entry of sq and dabs */
    int *lane_r, *lane_b; /* each lane's trial and team */
    float *buf;
} Lanes;

static int lanes_alloc(const Params *p, int W, int lanes_approx, Lanes *L) {
    const int N = p->N, P = p->P, T = p->T, H = p->H > p->HA ? p->H : p->HA;
    const size_t NP = (size_t)OBS * p->H + p->H + (size_t)p->H * ACT + ACT;
    const size_t NA = (size_t)XIN * p->HA + 2 * (size_t)p->HA + 1;
    const size_t NW = (size_t)N * W, sizes[] = {
        NW * OBS, NW * ACT, W, NW, W, W, W, (size_t)(2 * H + 5) * W, NW, NW, (size_t)P * W, (size_t)P * W,
        (size_t)P * W, NW, W, NW * NP, lanes_approx ? NW * NA : 0, W,
        p->reward == 3 ? (size_t)T * N * XIN * W : 0}; /* in Lanes' order */
    float **at[] = {&L->s, &L->a, &L->g, &L->d, &L->r, &L->first, &L->second, &L->scratch, &L->X, &L->Y, &L->PX,
                    &L->PY, &L->PV, &L->f, &L->gs, &L->PL, &L->AL, &L->err, &L->xs};
    size_t n_float = 0;
    for (size_t q = 0; q < sizeof sizes / sizeof sizes[0]; q++) n_float += sizes[q];
    /* 64-byte aligned: every block of 8 lanes then sits in one cache line (calloc's large
     * blocks start 16 bytes past a page, so every other one split across two) */
    L->buf = aligned_alloc(64, (n_float * sizeof(float) + 63) / 64 * 64);
    if (L->buf) memset(L->buf, 0, n_float * sizeof(float)); /* padded lanes stay zero: finite, never read out */
    L->units = malloc(sizeof(vf) * 2 * (size_t)H); /* hidden units of one block (heap: H is the user's) */
    L->lane_at = malloc(sizeof(size_t) * (size_t)W);
    L->lane_r = malloc(sizeof(int) * 2 * (size_t)W);
    L->lane_b = L->lane_r ? L->lane_r + W : NULL;
    if (!L->buf || !L->units || !L->lane_at || !L->lane_r) {
        free(L->buf);
        free(L->units);
        free(L->lane_at);
        free(L->lane_r);
        return -1;
    }
    float *next = L->buf;
    for (size_t q = 0; q < sizeof sizes / sizeof sizes[0]; q++) { *at[q] = next; next += sizes[q]; }
    return 0;
}

/* v [n] of lanes 0 .. n - 1 (squared, or as they are) to entry `at` of each lane's
 * trial's sums (sums + lane_at[l]): each sum takes its terms in lane order, held in a
 * register while the trial stays the same (a store and reload per term made one chain
 * through memory) */
static inline void add_lanes(double *sums, const size_t *lane_at, const float *v, int n, size_t at, int square) {
    double *to = NULL, acc = 0.0;
    for (int l = 0; l < n; l++) {
        double *sum = sums + lane_at[l] + at;
        if (sum != to) {
            if (to) *to = acc;
            to = sum;
            acc = *sum;
        }
        acc += square ? (double)v[l] * v[l] : (double)v[l];
    }
    if (to) *to = acc;
}

/* lanes g0 .. g1 - 1 of the call, on their own: gather their teams, run the T steps,
 * write out their fitness, G sums and trained approximators. A set of one trial's lanes
 * (population scope, where a step's update averages over the trial's teams) or lanes
 * that need not share one (every other setting) */
static void run_set(const Params *p, const Episode *e, int64_t g0, int64_t g1, const Lanes *L) {
    const int n = (int)(g1 - g0), W = (n + V - 1) / V * V, N = p->N, P = p->P, T = p->T, Bv = p->Bv;
    const int H = p->H > p->HA ? p->H : p->HA;
    Params q = *p;
    q.B = W;
    q.Bv = n;
    const size_t NP = (size_t)OBS * p->H + p->H + (size_t)p->H * ACT + ACT;
    const size_t NA = (size_t)XIN * p->HA + 2 * (size_t)p->HA + 1;
    const size_t NW = (size_t)N * W;
    const int lanes_approx = (p->reward == 2 || p->reward == 3) && !p->population;
    const int want_d = p->reward == 1 || (p->reward == 2 && p->measure);
    const int rr0 = (int)(g0 / Bv); /* the set's first trial: its only one in population scope */
    float *s = L->s, *a = L->a, *g = L->g, *d = L->d, *r = L->r, *X = L->X, *Y = L->Y, *PX = L->PX, *PY = L->PY,
          *PV = L->PV, *f = L->f, *gs = L->gs, *PL = L->PL, *AL = L->AL, *xs = L->xs;
    if (n < W) { /* a short set after a full one: its padded lanes back to zero */
        memset(X, 0, sizeof(float) * NW);
        memset(Y, 0, sizeof(float) * NW);
        memset(PX, 0, sizeof(float) * 3 * (size_t)P * W); /* PX, PY, PV */
        memset(PL, 0, sizeof(float) * NW * NP);
        if (lanes_approx) memset(AL, 0, sizeof(float) * NW * NA);
    }
    int *lr = L->lane_r, *lb = L->lane_b; /* lane l plays team lb[l] of trial lr[l] */
    for (int l = 0; l < n; l++) {
        lr[l] = (int)((g0 + l) / Bv);
        lb[l] = (int)((g0 + l) % Bv);
        L->lane_at[l] = (size_t)lr[l] * T * N;
    }
    for (int i = 0; i < N; i++) /* population by population (its members lie together), networks lane-last */
        for (int l = 0; l < n; l++) {
            const size_t ri = (size_t)lr[l] * N + i, member = ri * e->M + e->perm[ri * Bv + lb[l]];
            const float *src = e->members + member * NP;
            float *dst = PL + (size_t)i * NP * W + (size_t)(l - l % V) * NP + l % V;
            for (size_t k = 0; k < NP; k++) dst[k * V] = src[k];
            if (lanes_approx) {
                const float *sa = e->approx + member * NA;
                float *da = AL + (size_t)i * NA * W + (size_t)(l - l % V) * NA + l % V;
                for (size_t k = 0; k < NA; k++) da[k * V] = sa[k];
            }
            const float *st = e->starts + (((size_t)lr[l] * Bv + lb[l]) * N + i) * 2;
            X[(size_t)i * W + l] = st[0];
            Y[(size_t)i * W + l] = st[1];
        }
    for (int j = 0; j < P; j++)
        for (int l = 0; l < n; l++) {
            PX[(size_t)j * W + l] = e->pois[((size_t)lr[l] * P + j) * 2];
            PY[(size_t)j * W + l] = e->pois[((size_t)lr[l] * P + j) * 2 + 1];
            PV[(size_t)j * W + l] = e->poi_val[(size_t)lr[l] * P + j];
        }
    memset(f, 0, sizeof(float) * NW);
    memset(gs, 0, sizeof(float) * W);
#define ADD_SQ(t, i) add_lanes(e->sq, L->lane_at, L->err, n, (size_t)(t) * N + (i), 1)
    sense(&q, X, Y, PX, PY, PV, s);
    for (int t = 0; t < T; t++) {
        for (int i = 0; i < N; i++) /* moving in act unless the noise is added in between */
            act(&q, PL + (size_t)i * NP * W, s + (size_t)i * OBS * W, a + (size_t)i * ACT * W, L->units,
                e->noise ? NULL : X + (size_t)i * W, e->noise ? NULL : Y + (size_t)i * W);
        if (e->noise) {
            for (int l = 0; l < n; l++) {
                const float *nz = e->noise + (((size_t)lr[l] * T + t) * Bv + lb[l]) * N * 2;
                for (int i = 0; i < N; i++) {
                    a[(size_t)i * ACT * W + l] += nz[(size_t)i * 2];
                    a[(size_t)i * ACT * W + W + l] += nz[(size_t)i * 2 + 1];
                }
            }
            for (int i = 0; i < N; i++)
                move(&q, X + (size_t)i * W, Y + (size_t)i * W, a + (size_t)i * ACT * W, a + (size_t)i * ACT * W + W);
        }
        evaluate(&q, X, Y, PX, PY, PV, g, want_d ? d : NULL);
        for (int l = 0; l < n; l++) gs[l] += g[l];
        for (int i = 0; i < N && p->reward == 3; i++) { /* the critic's score, before it is fitted */
            float *fi = f + (size_t)i * W, *xt = xs + ((size_t)t * N + i) * XIN * W;
            memcpy(xt, s + (size_t)i * OBS * W, sizeof(float) * OBS * W);
            memcpy(xt + (size_t)OBS * W, a + (size_t)i * ACT * W, sizeof(float) * ACT * W);
            if (p->population)
                forward_generic(&q, e->approx + ((size_t)rr0 * N + i) * NA, xt, xt + (size_t)OBS * W, XIN, r,
                                L->scratch);
            else
                for (int b0 = 0; b0 < W; b0 += V) {
                    vf xv[XIN];
                    for (int k = 0; k < XIN; k++) xv[k] = LD(xt + (size_t)k * W + b0);
                    ST(r + b0) = forward_lanes(&q, AL + (size_t)i * NA * W, xv, XIN, b0, L->units);
                }
            for (int b = 0; b < W; b++)
                fi[b] = t == 0 ? r[b] : p->critic == 2 ? fi[b] + r[b] : (r[b] > fi[b] || isnan(r[b])) ? r[b] : fi[b];
        }
        for (int i = 0; i < N && p->reward >= 0 && p->reward != 3; i++) {
            float *fi = f + (size_t)i * W;
            const float *ri = g;
            if (p->reward == 1) ri = d + (size_t)i * W;
            if (p->reward == 2) {
                const float *si = s + (size_t)i * OBS * W, *ai = a + (size_t)i * ACT * W;
                if (p->population) {
                    approx_step(&q, e->approx + ((size_t)rr0 * N + i) * NA, si, ai, g, r, L->scratch,
                                e->sq + ((size_t)rr0 * T + t) * N + i);
                } else {
                    approx_step_lanes(&q, AL + (size_t)i * NA * W, si, ai, g, r, L->err, L->units, L->units + H);
                    ADD_SQ(t, i);
                }
                ri = r;
                if (p->measure) {
                    for (int l = 0; l < n; l++) L->err[l] = fabsf(r[l] - d[(size_t)i * W + l]);
                    add_lanes(e->dabs, L->lane_at, L->err, n, (size_t)t * N + i, 0);
                }
            }
#pragma omp simd
            for (int b = 0; b < W; b++) fi[b] += ri[b];
        }
        if (t + 1 < T) sense(&q, X, Y, PX, PY, PV, s);
    }
    if (p->reward == 3) { /* the critic: mean score, then one SGD step per step towards the mean G_t */
        float *first = L->first;
        if (p->critic == 2)
            for (size_t k = 0; k < NW; k++) f[k] /= (float)T;
        for (int b = 0; b < W; b++) first[b] = b < n ? gs[b] / (float)T : 0.0f;
        for (int t = 0; t < T; t++)
            for (int i = 0; i < N; i++) {
                const float *xt = xs + ((size_t)t * N + i) * XIN * W, *at = xt + (size_t)OBS * W;
                if (p->population) {
                    approx_step(&q, e->approx + ((size_t)rr0 * N + i) * NA, xt, at, first, r, L->scratch,
                                e->sq + ((size_t)rr0 * T + t) * N + i);
                } else {
                    approx_step_lanes(&q, AL + (size_t)i * NA * W, xt, at, first, r, L->err, L->units,
                                      L->units + H);
                    ADD_SQ(t, i);
                }
            }
    }
#undef ADD_SQ
    for (int l = 0; l < n; l++) e->g_sum[(size_t)lr[l] * Bv + lb[l]] = gs[l]; /* back to the trials */
    for (int i = 0; i < N; i++)
        for (int l = 0; l < n; l++) {
            const size_t ri = (size_t)lr[l] * N + i;
            if (e->fitness) e->fitness[ri * Bv + lb[l]] = f[(size_t)i * W + l];
            if (!lanes_approx) continue;
            float *da = e->approx + (ri * e->M + e->perm[ri * Bv + lb[l]]) * NA;
            const float *sa = AL + (size_t)i * NA * W + (size_t)(l - l % V) * NA + l % V;
            for (size_t k = 0; k < NA; k++) da[k] = sa[k * V];
        }
}

/* Called with (ctx, r, 0) before trial r's first team runs and (ctx, r, 1) after its
 * last, so a caller can make each trial's networks just in time and take its results
 * while they are still in the caches; nonzero stops the call (-1). */
typedef int (*trial_hook)(void *ctx, int32_t r, int32_t done);

/* Run T steps of every team of the R trials; B is a trial's lane count
 * (Bv teams, padded).
 *   members [R][N][M][NP]  the populations' policies; team b of trial r takes member
 *                          perm[r][i][b] of population i (perm [R][N][Bv], int64)
 *   approx  [R][N][M][NA]  individual scope, the same members, trained in place; or
 *                          [R][N][NA] population scope
 *   starts  [R][Bv][N][2]
 *   fitness [R][N][Bv] (NULL for evaluation), g_sum [R][Bv]
 *   sq_err  += the approximators' squared errors, trial by trial, step by step, rover by
 *              rover, each sum over the trial's teams in order (as one trial's lanes would)
 *   d_err   [T][R] (measure) each step's mean |D_hat - D| over a trial's rovers and
 *           teams: a sum over its teams in order per rover, then over the rovers
 *   noise   [R][T][Bv][N][2] added to each step's actions before the move clip
 *           (learner.action_noise, already scaled; NULL without)
 * The teams of all the trials are the call's lanes, run SET at a time, so one trial's
 * last partial block of lanes is filled by the next trial's teams; in population scope
 * a trial's teams run together. Returns 0, or -1 if scratch memory could not be
 * allocated. */
int dr_rover_episode_hooked(const Params *p, const float *members, int32_t M, const int64_t *perm, float *approx,
                            const float *starts, const float *pois, const float *poi_val, float *fitness,
                            float *g_sum, double *sq_err, float *d_err, const float *noise, trial_hook hook,
                            void *ctx) {
    const int R = p->R, Bv = p->Bv, N = p->N, T = p->T;
    const int learns = p->reward == 2 || p->reward == 3, pop_scope = learns && p->population;
    const int measure = p->reward == 2 && p->measure;
    Episode e = {members, starts, pois, poi_val, noise, perm, approx, fitness, g_sum, M, (int64_t)R * Bv, NULL, NULL};
    Lanes L;
    if (R <= 0) return 0;
    e.sq = learns ? calloc((size_t)R * T * N, sizeof(double)) : NULL;
    e.dabs = measure ? calloc((size_t)R * T * N, sizeof(double)) : NULL;
    if ((learns && !e.sq) || (measure && !e.dabs) || lanes_alloc(p, pop_scope ? p->B : SET, learns && !p->population, &L)) {
        free(e.sq);
        free(e.dabs);
        return -1;
    }
    int ready = 0, done = 0, rc = 0; /* trials handed to the hook before / after their episodes */
    for (int64_t g0 = 0; g0 < e.Lv && rc == 0;) {
        const int64_t g1 = pop_scope ? g0 + Bv : (g0 + SET < e.Lv ? g0 + SET : e.Lv);
        for (; hook && rc == 0 && ready < R && (int64_t)ready * Bv < g1; ready++) rc = hook(ctx, ready, 0);
        if (rc) break;
        run_set(p, &e, g0, g1, &L);
        for (; hook && rc == 0 && done < R && (int64_t)(done + 1) * Bv <= g1; done++) rc = hook(ctx, done, 1);
        g0 = g1;
    }
    for (size_t k = 0; rc == 0 && sq_err && learns && k < (size_t)R * T * N; k++) *sq_err += e.sq[k];
    for (int rr = 0; rc == 0 && measure && rr < R; rr++) /* each step's mean over the rovers and teams */
        for (int t = 0; t < T; t++) {
            double err_abs = 0.0;
            for (int i = 0; i < N; i++) err_abs += e.dabs[((size_t)rr * T + t) * N + i];
            d_err[(size_t)t * R + rr] = (float)(err_abs / ((double)N * Bv));
        }
    free(e.sq);
    free(e.dabs);
    free(L.buf);
    free(L.units);
    free(L.lane_at);
    free(L.lane_r);
    return rc ? -1 : 0;
}

/* every trial's episodes, with no hook */
int dr_rover_episode(const Params *p, const float *members, int32_t M, const int64_t *perm, float *approx,
                     const float *starts, const float *pois, const float *poi_val, float *fitness, float *g_sum,
                     double *sq_err, float *d_err, const float *noise) {
    return dr_rover_episode_hooked(p, members, M, perm, approx, starts, pois, poi_val, fitness, g_sum, sq_err, d_err,
                                   noise, NULL, NULL);
}
