/* export_harness.c -- replay recorded controller inputs through an exported spherectl library:
 * time every step (C build) or count its arithmetic operations (C++ build with -DHARNESS_COUNT and
 * export_opcount.hpp force-included). Built and run by benchmarks/bench_export.py.
 *
 *   harness INPUT OUTPUT REPETITIONS
 *
 * INPUT: int64 steps, int64 horizon, then per step doubles: reset flag, t, the 11 measurements
 * (quat w x y z, omega x y z, drive angle, tilt, drive rate, tilt rate), the reference (speed,
 * heading, yaw rate, hold), has-preview, horizon x 4 preview values, the 2 expected torques.
 * OUTPUT: doubles: per repetition and step the step time [ns] (or, counting, the operation counts
 * add, mul, div, sqrt, cmp, libm per step), then per step the 2 torques of the first repetition.
 */
#ifndef HARNESS_COUNT
#define _POSIX_C_SOURCE 199309L
#endif
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include HARNESS_HEADER

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define FN(name) CAT(HARNESS_PREFIX, name)
typedef FN(_real) real;
typedef FN(_state) state_t;
typedef FN(_measurement) measurement_t;
typedef FN(_reference) reference_t;

static state_t st;

static void to_reference(const double *v, reference_t *r)
{
    r->speed = (real)v[0]; r->heading = (real)v[1]; r->yaw_rate = (real)v[2]; r->hold_heading = v[3] != 0.0;
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    long long n, horizon, i, rep, reps, width;
    double *rec, *times, *torques;
    reference_t *preview;
    int k;
    if (argc != 4) { fprintf(stderr, "usage: %s INPUT OUTPUT REPETITIONS\n", argv[0]); return 2; }
    reps = atoll(argv[3]);
    in = fopen(argv[1], "rb");
    if (!in || fread(&n, 8, 1, in) != 1 || fread(&horizon, 8, 1, in) != 1) { fprintf(stderr, "bad input\n"); return 2; }
    width = 2 + 11 + 4 + 1 + 4 * horizon + 2;
    rec = (double *)malloc((size_t)(n * width) * sizeof(double));
    if (fread(rec, sizeof(double), (size_t)(n * width), in) != (size_t)(n * width)) { fprintf(stderr, "short input\n"); return 2; }
    fclose(in);
#ifdef HARNESS_COUNT
    times = (double *)malloc((size_t)(n * 6 * reps) * sizeof(double));
#else
    times = (double *)malloc((size_t)(n * reps) * sizeof(double));
#endif
    torques = (double *)malloc((size_t)(2 * n) * sizeof(double));
    preview = (reference_t *)malloc((size_t)(horizon > 0 ? horizon : 1) * sizeof(reference_t));
    FN(_init)(&st);
    for (rep = 0; rep < reps; ++rep) {
        for (i = 0; i < n; ++i) {
            const double *r = rec + i * width;
            measurement_t y;
            reference_t ref;
            real u[2];
            int code;
#ifdef HARNESS_COUNT
            opcount::Counts before;
#else
            struct timespec t0, t1;
#endif
            if (r[0] != 0.0) FN(_reset)(&st);
            for (k = 0; k < 4; ++k) y.quat[k] = (real)r[2 + k];
            for (k = 0; k < 3; ++k) y.omega[k] = (real)r[6 + k];
            y.drive_angle = (real)r[9]; y.tilt = (real)r[10]; y.drive_rate = (real)r[11]; y.tilt_rate = (real)r[12];
            to_reference(r + 13, &ref);
            for (k = 0; k < horizon; ++k) to_reference(r + 18 + 4 * k, &preview[k]);
#ifdef HARNESS_COUNT
            before = opcount::counts;
#else
            clock_gettime(CLOCK_MONOTONIC, &t0);
#endif
#ifdef HARNESS_MPC
            code = FN(_step)(&st, (real)r[1], &y, &ref, r[17] != 0.0 ? preview : NULL, u);
#else
            code = FN(_step)(&st, (real)r[1], &y, &ref, u);
#endif
#ifdef HARNESS_COUNT
            {
                double *c = times + 6 * (rep * n + i);
                c[0] = (double)(opcount::counts.add - before.add); c[1] = (double)(opcount::counts.mul - before.mul);
                c[2] = (double)(opcount::counts.div - before.div); c[3] = (double)(opcount::counts.sqrt - before.sqrt);
                c[4] = (double)(opcount::counts.cmp - before.cmp); c[5] = (double)(opcount::counts.libm - before.libm);
            }
#else
            clock_gettime(CLOCK_MONOTONIC, &t1);
            times[rep * n + i] = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
#endif
            if (code < 0) { fprintf(stderr, "step %lld refused (code %d)\n", i, code); return 1; }
            if (rep == 0) { torques[2 * i] = (double)u[0]; torques[2 * i + 1] = (double)u[1]; }
        }
    }
    out = fopen(argv[2], "wb");
#ifdef HARNESS_COUNT
    fwrite(times, sizeof(double), (size_t)(n * 6 * reps), out);
#else
    fwrite(times, sizeof(double), (size_t)(n * reps), out);
#endif
    fwrite(torques, sizeof(double), (size_t)(2 * n), out);
    fclose(out);
    return 0;
}
