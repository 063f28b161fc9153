/* A harness around a generated Neural IDA-PBC controller (nidapbc's tests
 * and measurements). Reads states from stdin, NIDAPBC_STATES numbers per
 * line separated by commas or blanks.
 *   harness          prints "status,h_d,u1,...,um" per state (17 digits,
 *                    flushed per line: a caller can close a loop through it)
 *   harness bench R  times R passes of nidapbc_control over every state read
 *                    and prints the nanoseconds per call
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "controller.h"

#define MAX_BENCH_STATES 100000

static int read_state(double *x)
{
    int i;
    for (i = 0; i < NIDAPBC_STATES; i++) {
        int c;
        while ((c = getchar()) == ',' || c == ' ' || c == '\t' || c == '\r' || c == '\n')
            ;
        if (c == EOF) return 0;
        ungetc(c, stdin);
        if (scanf("%lf", &x[i]) != 1) return 0;
    }
    return 1;
}

static int bench(long passes)
{
    static double states[MAX_BENCH_STATES][NIDAPBC_STATES];
    double u[NIDAPBC_INPUTS] = {0}, sink = 0;
    long count = 0, pass, k;
    clock_t start, stop;
    while (count < MAX_BENCH_STATES && read_state(states[count])) count++;
    if (count == 0 || passes <= 0) {
        fprintf(stderr, "bench: no states read, or no passes\n");
        return 2;
    }
    start = clock();
    for (pass = 0; pass < passes; pass++) {
        for (k = 0; k < count; k++) {
            nidapbc_control(states[k], u);
            sink += u[0];
        }
    }
    stop = clock();
    printf("%.3f ns per call (%ld calls; checksum %g)\n",
           1e9 * (double)(stop - start) / CLOCKS_PER_SEC / (double)(passes * count),
           passes * count, sink);
    return 0;
}

int main(int argc, char **argv)
{
    double x[NIDAPBC_STATES], u[NIDAPBC_INPUTS];
    if (argc == 3 && strcmp(argv[1], "bench") == 0) return bench(atol(argv[2]));
    if (argc != 1) {
        fprintf(stderr, "usage: %s [bench PASSES] < states\n", argv[0]);
        return 2;
    }
    while (read_state(x)) {
        int i, status;
        for (i = 0; i < NIDAPBC_INPUTS; i++) u[i] = 0;
        status = nidapbc_control(x, u);
        printf("%d,%.17g", status, nidapbc_desired_energy(x));
        for (i = 0; i < NIDAPBC_INPUTS; i++) printf(",%.17g", u[i]);
        printf("\n");
        fflush(stdout);
    }
    return 0;
}
