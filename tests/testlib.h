/* testlib.h — a tiny test harness (redis testhelp.h style): CHECK records a failure with its
 * file and line; test_report() prints totals and returns 1 on any failure, so every test binary
 * exits non-zero when something fails. */
#ifndef TESTLIB_H
#define TESTLIB_H
#include <math.h>
#include <stdio.h>

static int tl_checks, tl_failed;

#define CHECK(cond, ...)                                                                         \
    do {                                                                                         \
        tl_checks++;                                                                             \
        if (!(cond)) {                                                                           \
            tl_failed++;                                                                         \
            printf("FAILED %s:%d: %s: ", __FILE__, __LINE__, #cond);                             \
            printf(__VA_ARGS__);                                                                 \
            printf("\n");                                                                        \
        }                                                                                        \
    } while (0)

#define CHECK_NEAR(a, b, tol, what)                                                              \
    do {                                                                                         \
        double tl_a_ = (a), tl_b_ = (b);                                                         \
        CHECK(fabs(tl_a_ - tl_b_) <= (tol), "%s: %.9g vs %.9g (tol %g)", what, tl_a_, tl_b_,     \
              (double)(tol));                                                                    \
    } while (0)

static inline int test_report(const char *name)
{
    printf("%s: %d checks, %d failed\n", name, tl_checks, tl_failed);
    return tl_failed ? 1 : 0;
}
#endif
