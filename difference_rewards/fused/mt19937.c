/* torch.rand's float32 numbers, drawn in C from a torch CPU Generator's own state.
 *
 * The state is the bytes of Generator.get_state(), whose layout starts as torch's
 * CPUGeneratorImplState (aten/src/ATen/CPUGeneratorImpl.cpp): the seed, left, seeded,
 * next, then the 624 mt19937 words, each stored in 64 bits. The engine and the
 * float conversion (the low 24 bits times 2^-24) are those of torch's
 * MT19937RNGEngine.h and TransformationHelper.h. torch_uniforms.py checks the numbers
 * and the state afterwards against torch.rand before it uses this.
 */
#include <stdint.h>

#define NN 624
#define MM 397

typedef struct {
    int64_t seed;
    int32_t left;   /* draws left + 1 before the words are regenerated */
    int32_t seeded;
    uint64_t next;  /* index of the next word */
    uint64_t words[NN];
} State;

static inline uint32_t twist(uint32_t u, uint32_t v) {
    return (((u & 0x80000000u) | (v & 0x7fffffffu)) >> 1) ^ ((v & 1u) ? 0x9908b0dfu : 0u);
}

static void regenerate(uint32_t *s) {
    int k = 0;
    for (; k < NN - MM; k++) s[k] = s[k + MM] ^ twist(s[k], s[k + 1]);
    for (; k < NN - 1; k++) s[k] = s[k + MM - NN] ^ twist(s[k], s[k + 1]);
    s[NN - 1] = s[MM - 1] ^ twist(s[NN - 1], s[0]);
}

/* n numbers into out, advancing the state as n calls of torch's engine would */
void dr_mt_rand_f32(State *st, float *out, int64_t n) {
    uint32_t s[NN];
    for (int k = 0; k < NN; k++) s[k] = (uint32_t)st->words[k];
    int64_t left = st->left, next = (int64_t)st->next;
    while (n > 0) {
        if (left == 1) { /* the engine regenerates on the draw that takes left to 0 */
            regenerate(s);
            left = NN + 1;
            next = 0;
        }
        int64_t m = left - 1 < n ? left - 1 : n;
        const uint32_t *w = s + next;
#pragma omp simd
        for (int64_t k = 0; k < m; k++) {
            uint32_t y = w[k];
            y ^= y >> 11;
            y ^= (y << 7) & 0x9d2c5680u;
            y ^= (y << 15) & 0xefc60000u;
            y ^= y >> 18;
            out[k] = (float)(y & 0xffffffu) * (1.0f / 16777216.0f);
        }
        next += m;
        left -= m;
        out += m;
        n -= m;
    }
    for (int k = 0; k < NN; k++) st->words[k] = s[k];
    st->left = (int32_t)left;
    st->next = (uint64_t)next;
}
