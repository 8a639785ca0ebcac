/* numpy's float32 uniforms from its PCG64 stream, drawn here: the same numbers and
 * the same final state as Generator.random(out=..., dtype=float32), without numpy's
 * call through a function pointer per number. PCG64 is a 128-bit LCG with the XSL-RR
 * output; its step is one long dependency chain, so LANES copies of the stream run
 * interleaved, each jumping LANES steps per round (state * MULT^LANES + C).
 *
 *   st      [state high, state low, inc high, inc low], the state updated in place
 *   has,buf numpy's spare 32 bits (each 64-bit draw gives two float32 uniforms)
 */
#include <stdint.h>

typedef unsigned __int128 u128;
static const u128 MULT = ((u128)2549297995355413924ULL << 64) | 4865540595714422341ULL;
#define LANES 4

static inline uint64_t output(u128 s) {
    const uint64_t x = (uint64_t)(s >> 64) ^ (uint64_t)s;
    const unsigned rot = (unsigned)(s >> 122);
    return (x >> rot) | (x << ((-rot) & 63));
}

/* numpy's next_float: the top 24 of 32 bits */
static inline float to_float(uint32_t u) { return (float)(u >> 8) * (1.0f / 16777216.0f); }

void dr_pcg64_fill_f32(uint64_t *st, int32_t *has, uint32_t *buf, float *out, int64_t n) {
    u128 s = ((u128)st[0] << 64) | st[1];
    const u128 inc = ((u128)st[2] << 64) | st[3];
    int64_t i = 0;
    if (n > 0 && *has) {
        out[i++] = to_float(*buf);
        *has = 0;
    }
    const int64_t draws = (n - i) / 2;
    int64_t d = 0;
    if (draws >= 2 * LANES) {
        u128 lane[LANES], A = 1, C = 0;
        for (int j = 0; j < LANES; j++) {
            C = C * MULT + inc;
            A *= MULT;
        }
        lane[0] = s * MULT + inc;
        for (int j = 1; j < LANES; j++) lane[j] = lane[j - 1] * MULT + inc;
        for (; d + LANES <= draws; d += LANES) {
            s = lane[LANES - 1]; /* the state after this round's draws */
            for (int j = 0; j < LANES; j++) {
                const uint64_t v = output(lane[j]);
                out[i + 2 * j] = to_float((uint32_t)v);
                out[i + 2 * j + 1] = to_float((uint32_t)(v >> 32));
                lane[j] = lane[j] * A + C;
            }
            i += 2 * LANES;
        }
        *buf = (uint32_t)(output(s) >> 32); /* numpy keeps the last high half, used or not */
    }
    for (; d < draws; d++) {
        s = s * MULT + inc;
        const uint64_t v = output(s);
        out[i++] = to_float((uint32_t)v);
        out[i++] = to_float((uint32_t)(v >> 32));
        *buf = (uint32_t)(v >> 32);
    }
    if (i < n) {
        s = s * MULT + inc;
        const uint64_t v = output(s);
        out[i] = to_float((uint32_t)v);
        *has = 1;
        *buf = (uint32_t)(v >> 32);
    }
    st[0] = (uint64_t)(s >> 64);
    st[1] = (uint64_t)s;
}
