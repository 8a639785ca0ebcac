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
#if defined(__AVX512F__) && defined(__AVX512DQ__) && !defined(DR_NO_SIMD)
#include <immintrin.h>
#define DR_SIMD 1
#endif

typedef unsigned __int128 u128;
static const u128 MULT = ((u128)2549297995355413924ULL << 64) | 4865540595714422341ULL;
#ifdef DR_SIMD
#define LANES 16 /* two AVX-512 registers of 64-bit halves per state word: two chains */
#else
#define LANES 4
#endif

static inline uint64_t output(u128 s) {
    const uint64_t x = (uint64_t)(s >> 64) ^ (uint64_t)s;
    const unsigned rot = (unsigned)(s >> 122);
    return (x >> rot) | (x << ((-rot) & 63));
}

/* numpy's next_float: the top 24 of 32 bits */
static inline float to_float(uint32_t u) { return (float)(u >> 8) * (1.0f / 16777216.0f); }

#ifdef DR_SIMD
typedef __m512i u64x8;

/* the low and high 64 bits of a * b, per lane, from 32-bit products */
static inline void mul_full(u64x8 a, u64x8 b, u64x8 *lo, u64x8 *hi) {
    const u64x8 m32 = _mm512_set1_epi64(0xFFFFFFFFLL);
    const u64x8 a1 = _mm512_srli_epi64(a, 32), b1 = _mm512_srli_epi64(b, 32);
    const u64x8 p00 = _mm512_mul_epu32(a, b), p01 = _mm512_mul_epu32(a, b1);
    const u64x8 p10 = _mm512_mul_epu32(a1, b), p11 = _mm512_mul_epu32(a1, b1);
    const u64x8 mid = _mm512_add_epi64(_mm512_add_epi64(_mm512_srli_epi64(p00, 32), _mm512_and_si512(p01, m32)),
                                       _mm512_and_si512(p10, m32)); /* below 3 * 2^32 */
    *lo = _mm512_or_si512(_mm512_slli_epi64(mid, 32), _mm512_and_si512(p00, m32));
    *hi = _mm512_add_epi64(_mm512_add_epi64(p11, _mm512_srli_epi64(mid, 32)),
                           _mm512_add_epi64(_mm512_srli_epi64(p01, 32), _mm512_srli_epi64(p10, 32)));
}

/* (hi, lo) = (hi, lo) * (Ah, Al) + (Ch, Cl) mod 2^128, per lane */
static inline void lcg_step(u64x8 *hi, u64x8 *lo, u64x8 Ah, u64x8 Al, u64x8 Ch, u64x8 Cl) {
    u64x8 plo, phi;
    mul_full(*lo, Al, &plo, &phi);
    phi = _mm512_add_epi64(phi, _mm512_add_epi64(_mm512_mullo_epi64(*hi, Al), _mm512_mullo_epi64(*lo, Ah)));
    const u64x8 nlo = _mm512_add_epi64(plo, Cl);
    const __mmask8 carry = _mm512_cmplt_epu64_mask(nlo, plo);
    *hi = _mm512_mask_add_epi64(_mm512_add_epi64(phi, Ch), carry, _mm512_add_epi64(phi, Ch), _mm512_set1_epi64(1));
    *lo = nlo;
}

/* XSL-RR of 8 states, then their 16 float32 uniforms in draw order (each 64-bit
 * output's low half first: its memory order) */
static inline void output_floats(u64x8 hi, u64x8 lo, float *out) {
    const u64x8 x = _mm512_rorv_epi64(_mm512_xor_si512(hi, lo), _mm512_srli_epi64(hi, 58));
    const __m512 f = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_srli_epi32(x, 8)), _mm512_set1_ps(1.0f / 16777216.0f));
    _mm512_storeu_ps(out, f);
}
#endif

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
#ifdef DR_SIMD
        uint64_t h8[LANES], l8[LANES];
        for (int j = 0; j < LANES; j++) {
            h8[j] = (uint64_t)(lane[j] >> 64);
            l8[j] = (uint64_t)lane[j];
        }
        u64x8 hi = _mm512_loadu_si512(h8), lo = _mm512_loadu_si512(l8);
        u64x8 hi2 = _mm512_loadu_si512(h8 + 8), lo2 = _mm512_loadu_si512(l8 + 8), last_hi = hi2, last_lo = lo2;
        const u64x8 Ah = _mm512_set1_epi64((int64_t)(uint64_t)(A >> 64)), Al = _mm512_set1_epi64((int64_t)(uint64_t)A);
        const u64x8 Ch = _mm512_set1_epi64((int64_t)(uint64_t)(C >> 64)), Cl = _mm512_set1_epi64((int64_t)(uint64_t)C);
        for (; d + LANES <= draws; d += LANES) {
            output_floats(hi, lo, out + i);
            output_floats(hi2, lo2, out + i + 16);
            last_hi = hi2;
            last_lo = lo2;
            lcg_step(&hi, &lo, Ah, Al, Ch, Cl);
            lcg_step(&hi2, &lo2, Ah, Al, Ch, Cl);
            i += 2 * LANES;
        }
        /* the state after the last round's draws: its last lane */
        _mm512_storeu_si512(h8 + 8, last_hi);
        _mm512_storeu_si512(l8 + 8, last_lo);
        s = ((u128)h8[LANES - 1] << 64) | l8[LANES - 1];
#else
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
#endif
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
