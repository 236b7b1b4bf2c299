/* Timing harness of an exported EKF (benchmarks/bench_export_ekf.py): replays logged filter inputs
 * through <prefix>_ekf_step, clock_gettime around each call.
 *
 *   harness INPUTS OUTPUTS REPETITIONS
 *
 * INPUTS (little-endian): int64 n, nz, ny; double z0[nz], P0[nz*nz] (column-major); then n rows of
 * double y[ny], u_prev[2], u[2]. OUTPUTS: double ns[repetitions][n], then the posterior estimate of
 * every step of the last repetition double z[n][nz], then the final covariance P[nz*nz].
 * Compile with -DHARNESS_PREFIX=<prefix> -DHARNESS_HEADER="<prefix>_ekf.h". */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include HARNESS_HEADER

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define API(name) CAT(HARNESS_PREFIX, name)
typedef API(_real) real;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    int64_t head[3];
    long n, nz, ny, i, k, r, reps, width;
    double *rows, *z0, *P0, *times, *est;
    static API(_ekf_state) s;
    if (argc != 4) return 2;
    reps = atol(argv[3]);
    in = fopen(argv[1], "rb");
    if (!in || fread(head, sizeof head, 1, in) != 1) return 3;
    n = (long)head[0]; nz = (long)head[1]; ny = (long)head[2];
    width = ny + 4;
    z0 = malloc(sizeof(double) * nz); P0 = malloc(sizeof(double) * nz * nz);
    rows = malloc(sizeof(double) * n * width);
    times = malloc(sizeof(double) * n * reps); est = malloc(sizeof(double) * n * nz);
    if (fread(z0, sizeof(double), nz, in) != (size_t)nz || fread(P0, sizeof(double), nz * nz, in) != (size_t)(nz * nz)
        || fread(rows, sizeof(double), n * width, in) != (size_t)(n * width)) return 4;
    fclose(in);
    for (r = 0; r < reps; ++r) {
        real zr[64], Pr[64 * 64];
        for (i = 0; i < nz; ++i) zr[i] = (real)z0[i];
        for (i = 0; i < nz * nz; ++i) Pr[i] = (real)P0[i];
        API(_ekf_reset)(&s, zr, Pr);
        for (k = 0; k < n; ++k) {
            real y[64], up[2], u[2], e[64];
            double t0, t1;
            for (i = 0; i < ny; ++i) y[i] = (real)rows[k * width + i];
            up[0] = (real)rows[k * width + ny]; up[1] = (real)rows[k * width + ny + 1];
            u[0] = (real)rows[k * width + ny + 2]; u[1] = (real)rows[k * width + ny + 3];
            t0 = now_ns();
            if (API(_ekf_step)(&s, y, up, u, e) != 0) return 5;
            t1 = now_ns();
            times[r * n + k] = t1 - t0;
            for (i = 0; i < nz; ++i) est[k * nz + i] = (double)e[i];
        }
    }
    out = fopen(argv[2], "wb");
    if (!out) return 6;
    fwrite(times, sizeof(double), n * reps, out);
    fwrite(est, sizeof(double), n * nz, out);
    for (i = 0; i < nz * nz; ++i) { double v = (double)s.P[i]; fwrite(&v, sizeof v, 1, out); }
    fclose(out);
    return 0;
}
