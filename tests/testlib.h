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

#ifdef MODEL_H /* for the tests that include train/model.h (before this header) */
#include <string.h>
/* The whole architecture at unit-test size (a 16³ grid, encoder widths 2..4, an LSTM and
 * decoders of width 8 with one ResNet block) and n_path path samples; the rest as the default. */
static inline void test_small_model_config(model_config_t *c, int n_path)
{
    static const int widths[5] = {2, 3, 3, 4, 4};
    model_config_default(c);
    c->enc.res = 16;
    memcpy(c->enc.width, widths, sizeof widths);
    c->hidden = 8;
    c->head_width = 8;
    c->n_res = 1;
    c->n_path = n_path;
}
#endif
#endif
