/* Throughput of a packed multiply-add as two instructions (mul, then add: what the
 * sweep kernels use, for bit-identity with the scalar kernels) against one fused
 * multiply-add, on one core, with 14 independent AVX2 chains (enough to hide the
 * latency of either form, few enough to stay in the 16 ymm registers).
 *
 *   gcc -O2 -mavx2 -mfma -ffp-contract=off benches/fma_probe.c -o /tmp/fma_probe && /tmp/fma_probe
 */
#include <immintrin.h>
#include <stdio.h>
#include <time.h>

#define CHAINS 14
#define ROUNDS 10000000L

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(void) {
    __m256d acc[CHAINS], m = _mm256_set1_pd(0.999999), x = _mm256_set1_pd(1e-9);
    for (int i = 0; i < CHAINS; i++) acc[i] = _mm256_set1_pd(i);
    double separate = 1e9, fused = 1e9;
    for (int rep = 0; rep < 5; rep++) {
        double t = now();
        for (long k = 0; k < ROUNDS; k++) {
#pragma GCC unroll 14
            for (int i = 0; i < CHAINS; i++) acc[i] = _mm256_add_pd(_mm256_mul_pd(acc[i], m), x);
        }
        t = now() - t;
        if (t < separate) separate = t;
        t = now();
        for (long k = 0; k < ROUNDS; k++) {
#pragma GCC unroll 14
            for (int i = 0; i < CHAINS; i++) acc[i] = _mm256_fmadd_pd(acc[i], m, x);
        }
        t = now() - t;
        if (t < fused) fused = t;
    }
    double check = 0;
    for (int i = 0; i < CHAINS; i++) {
        double o[4];
        _mm256_storeu_pd(o, acc[i]);
        check += o[0];
    }
    double macs = 4.0 * CHAINS * ROUNDS;
    printf("mul + add: %.1f G multiply-adds/s, fused: %.1f G/s, ratio %.2f (check %g)\n",
           macs / separate / 1e9, macs / fused / 1e9, separate / fused, check);
    return 0;
}
