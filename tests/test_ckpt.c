/* test_ckpt.c — half precision by hand (cnc_half.h) against known bit patterns and an
 * independent nearest-half search, and the weights-only float16 checkpoints (model_save_fp16):
 * a round trip whose outputs stay within a stated tolerance, and the refusals of a truncated,
 * garbled or non-finite file and of an out-of-range weight. */
#include "gen/gen.h"
#include "train/model.h"
#include "voxel/norm.h"
#include "util/cnc_error.h"
#include "util/cnc_half.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static float bits_f(uint32_t x)
{
    float f;
    memcpy(&f, &x, sizeof f);
    return f;
}

/* Known answers: the bit patterns are IEEE 754's, written out by hand (not computed here). */
static void test_known(void)
{
    struct {
        float f;
        uint16_t h;
        const char *what;
    } k[] = {
        {0.0f, 0x0000, "+0"},
        {-0.0f, 0x8000, "-0"},
        {1.0f, 0x3c00, "1"},
        {-2.0f, 0xc000, "-2"},
        {0.5f, 0x3800, "0.5"},
        {65504.0f, 0x7bff, "max 65504"},
        {65519.0f, 0x7bff, "65519: below the tie, to max"},
        {65520.0f, 0x7c00, "65520: the tie between 65504 and 65536, to even = inf"},
        {1e6f, 0x7c00, "1e6 overflows to inf"},
        {-1e6f, 0xfc00, "-1e6 overflows to -inf"},
        {0x1p-24f, 0x0001, "smallest subnormal 2^-24"},
        {0x1p-25f, 0x0000, "2^-25: the tie between 0 and 2^-24, to even = 0"},
        {0x1.8p-25f, 0x0001, "1.5 * 2^-25: above the tie"},
        {0x1.8p-24f, 0x0002, "1.5 * 2^-24: the tie between 1 and 2 ulps, to even = 2"},
        {0x1p-26f, 0x0000, "2^-26 underflows to 0"},
        {1023 * 0x1p-24f, 0x03ff, "largest subnormal"},
        {0x1p-14f, 0x0400, "smallest normal 2^-14"},
        {1023.75f * 0x1p-24f, 0x0400, "a subnormal that rounds up into the smallest normal"},
        {1.0f + 0x1p-11f, 0x3c00, "1 + 2^-11: tie, to even (1)"},
        {1.0f + 3 * 0x1p-11f, 0x3c02, "1 + 3 * 2^-11: tie, to even (0x3c02)"},
        {1.0f + 0x1p-11f + 0x1p-20f, 0x3c01, "1 + 2^-11 + 2^-20: above the tie"},
        {1.0f / 3, 0x3555, "1/3"},
        {0.1f, 0x2e66, "0.1"},
        {-1e-40f, 0x8000, "a float subnormal to -0"},
        {INFINITY, 0x7c00, "inf"},
        {-INFINITY, 0xfc00, "-inf"},
    };
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++) {
        uint16_t h = cnc_float_to_half(k[i].f);
        CHECK(h == k[i].h, "%s: %a -> 0x%04x, expected 0x%04x", k[i].what, (double)k[i].f, h, k[i].h);
    }
    uint16_t nan = cnc_float_to_half(bits_f(0x7fc00001u));
    CHECK((nan & 0x7c00) == 0x7c00 && (nan & 0x3ff) != 0, "NaN -> 0x%04x is not a NaN", nan);
    nan = cnc_float_to_half(bits_f(0x7f800001u)); /* a payload only in the low bits */
    CHECK((nan & 0x3ff) != 0, "signalling NaN 0x7f800001 -> 0x%04x became inf", nan);
    CHECK(cnc_half_is_nonfinite(0x7c00) && cnc_half_is_nonfinite(0xfe00) && !cnc_half_is_nonfinite(0x7bff),
          "non-finite test");

    struct {
        uint16_t h;
        double f;
    } b[] = {{0x0001, 0x1p-24},   {0x03ff, 1023 * 0x1p-24}, {0x0400, 0x1p-14}, {0x7bff, 65504},
             {0x3555, 0.333251953125}, {0xc000, -2},     {0x3c01, 1 + 0x1p-10}, {0xfbff, -65504}};
    for (size_t i = 0; i < sizeof b / sizeof b[0]; i++)
        CHECK(cnc_half_to_float(b[i].h) == b[i].f, "0x%04x -> %a, expected %a", b[i].h,
              (double)cnc_half_to_float(b[i].h), b[i].f);
    CHECK(signbit(cnc_half_to_float(0x8000)) && cnc_half_to_float(0x8000) == 0, "0x8000 is -0");
    CHECK(isinf(cnc_half_to_float(0xfc00)) && cnc_half_to_float(0xfc00) < 0, "0xfc00 is -inf");
    CHECK(isnan(cnc_half_to_float(0x7e00)), "0x7e00 is NaN");

    /* every finite half survives the trip through float */
    int bad = 0;
    for (uint32_t h = 0; h < 65536; h++)
        if (!cnc_half_is_nonfinite((uint16_t)h) && cnc_float_to_half(cnc_half_to_float((uint16_t)h)) != h)
            bad++;
    CHECK(bad == 0, "%d finite halves do not round-trip", bad);
}

/* The nearest half by search over the ordered positive halves 0 .. 0x7bff, ties to the even bit
 * pattern: a definition of round-to-nearest-even that shares nothing with the bit tricks. */
static uint16_t nearest_half(float f)
{
    double a = fabs((double)f);
    uint16_t sign = signbit(f) ? 0x8000 : 0;
    if (a >= 65520.0)
        return sign | 0x7c00;
    uint32_t lo = 0, hi = 0x7bff; /* largest h with value(h) <= a */
    while (lo < hi) {
        uint32_t mid = (lo + hi + 1) / 2;
        if ((double)cnc_half_to_float((uint16_t)mid) <= a)
            lo = mid;
        else
            hi = mid - 1;
    }
    if (lo == 0x7bff)
        return sign | 0x7bff; /* between 65504 and the tie at 65520 */
    double d0 = a - cnc_half_to_float((uint16_t)lo), d1 = cnc_half_to_float((uint16_t)(lo + 1)) - a;
    uint32_t h = d0 < d1 ? lo : d1 < d0 ? lo + 1 : (lo & 1) ? lo + 1 : lo;
    return (uint16_t)(sign | h);
}

static void test_random_rounding(void)
{
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 42);
    int bad = 0;
    for (int i = 0; i < 200000; i++) {
        /* magnitudes 2^-30 .. 2^17: underflow, subnormals, normals, overflow */
        double e = -30 + 47 * cnc_rng_uniform(&rng);
        float f = (float)(ldexp(1 + cnc_rng_uniform(&rng), (int)floor(e)));
        if (i & 1)
            f = -f;
        if (i % 7 == 0) /* exact ties: a half plus half an ulp of it */
            f = cnc_half_to_float((uint16_t)(i % 0x7bff)) +
                (float)(0.5 * (cnc_half_to_float((uint16_t)(i % 0x7bff + 1)) -
                               cnc_half_to_float((uint16_t)(i % 0x7bff))));
        uint16_t want = nearest_half(f), got = cnc_float_to_half(f);
        if (got != want && bad++ < 5)
            printf("  %a: 0x%04x, nearest-even 0x%04x\n", (double)f, got, want);
    }
    CHECK(bad == 0, "%d of 200000 random floats rounded differently from the search", bad);
}

static long long file_size(const char *p)
{
    FILE *f = fopen(p, "rb");
    if (!f)
        return -1;
    fseek(f, 0, SEEK_END);
    long long n = ftell(f);
    fclose(f);
    return n;
}

static int copy_head(const char *from, const char *to, long long n)
{
    FILE *a = fopen(from, "rb"), *b = fopen(to, "wb");
    int rc = a && b ? 0 : -1;
    for (long long i = 0; rc == 0 && i < n; i++) {
        int c = fgetc(a);
        if (c == EOF || fputc(c, b) == EOF)
            rc = -1;
    }
    if (a)
        fclose(a);
    if (b)
        fclose(b);
    return rc;
}

/* 16-byte prefix, header length L: the first weight is at 16 + L. */
static long weights_offset(const char *p)
{
    FILE *f = fopen(p, "rb");
    uint32_t hl = 0;
    if (!f)
        return -1;
    fseek(f, 12, SEEK_SET);
    if (fread(&hl, 4, 1, f) != 1)
        hl = 0;
    fclose(f);
    return 16 + (long)hl;
}

/* Overwrites 2 bytes at off and, if fix_crc, the trailing CRC so that only the value is wrong. */
static void poke16(const char *p, long off, uint16_t v, int fix_crc)
{
    long long n = file_size(p);
    unsigned char *buf = malloc((size_t)n);
    FILE *f = fopen(p, "rb");
    if (!buf || !f || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        if (f)
            fclose(f);
        free(buf);
        return;
    }
    fclose(f);
    buf[off] = (unsigned char)(v & 0xff);
    buf[off + 1] = (unsigned char)(v >> 8);
    if (fix_crc) {
        uint32_t crc = cnc_crc32(0, buf, (size_t)n - 4);
        memcpy(buf + n - 4, &crc, 4);
    }
    f = fopen(p, "wb");
    if (f) {
        fwrite(buf, 1, (size_t)n, f);
        fclose(f);
    }
    free(buf);
}

static void expect_refused(const char *path, const char *what, const char *needle)
{
    model_t *m = NULL;
    int rc = model_load(path, &m);
    const char *msg = cnc_last_error();
    CHECK(rc == CNC_EFORMAT && !m, "%s: load gave %d", what, rc);
    CHECK(strstr(msg, path) && strstr(msg, needle), "%s: message '%s' lacks the file or '%s'", what,
          msg, needle);
    model_free(m);
}

static void test_checkpoint(void)
{
    model_config_t c;
    test_small_model_config(&c, 8);
    c.max_mill = 3;
    c.max_drill = 2;
    c.fixed_steps = 1;
    model_t *m = model_new(&c, 7);
    CHECK(m != NULL, "model_new: %s", cnc_last_error());
    if (!m)
        return;
    /* weights of a trained model's sizes: the fresh init's zero blocks get values too */
    size_t n = model_num_params(m);
    nn_real *p = model_params(m);
    cnc_rng_t rng;
    cnc_rng_seed(&rng, 3);
    for (size_t i = 0; i < n; i++)
        p[i] += (nn_real)(0.2 * (cnc_rng_uniform(&rng) - 0.5));
    char dir[] = "/tmp/test_ckpt.XXXXXX";
    CHECK(mkdtemp(dir) != NULL, "mkdtemp");
    char f32[256], f16[256], bad[256];
    snprintf(f32, sizeof f32, "%s/m32.ckpt", dir);
    snprintf(f16, sizeof f16, "%s/m16.ckpt", dir);
    snprintf(bad, sizeof bad, "%s/bad.ckpt", dir);
    CHECK(model_save(m, f32, 1) == 0, "save float32: %s", cnc_last_error());
    double err = -1;
    CHECK(model_save_fp16(m, f16, &err) == 0, "save float16: %s", cnc_last_error());
    /* round to nearest: at most half the spacing of |w|'s binade, <= |w| 2^-11 */
    double wmax = 0;
    for (size_t i = 0; i < n; i++)
        wmax = fmax(wmax, fabs((double)p[i]));
    CHECK(err > 0 && err <= wmax * 0x1p-11, "largest rounding error %g (largest |w| %g)", err, wmax);
    long long s32 = file_size(f32), s16 = file_size(f16), hl = weights_offset(f16) - 16;
    CHECK(s16 == 16 + hl + 2 * (long long)n + 4, "float16 file is %lld bytes for %zu parameters", s16, n);
    CHECK(s32 > 6 * (long long)n && s16 < s32 / 5, "float32+Adam %lld bytes, float16 %lld", s32, s16);

    model_t *a = NULL, *b = NULL;
    model_ckpt_info_t ia, ib;
    CHECK(model_load_info(f32, &a, &ia) == 0, "load float32: %s", cnc_last_error());
    CHECK(model_load_info(f16, &b, &ib) == 0, "load float16: %s", cnc_last_error());
    if (!a || !b) {
        model_free(a);
        model_free(b);
        model_free(m);
        return;
    }
    CHECK(ia.has_adam && !ia.fp16 && ia.version == MODEL_CKPT_VERSION, "float32 info");
    CHECK(!ib.has_adam && ib.fp16 && ib.version == MODEL_CKPT_VERSION_FP16 && ib.bytes == s16,
          "float16 info");
    /* every weight within half an ulp of half precision: 2^-11 relative, 2^-25 absolute */
    const nn_real *pb = model_params(b);
    int far = 0;
    for (size_t i = 0; i < n; i++)
        if (fabs((double)pb[i] - (double)p[i]) > fmax(fabs((double)p[i]) * 0x1p-11, 0x1p-25))
            far++;
    CHECK(far == 0, "%d weights moved more than half an ulp", far);

    /* the outputs: the loss terms and training-grid IoU of one forward pass. Tolerance: each of
     * L^M, L^S, L^C within 1e-2 relative (+1e-4), the IoU within 0.01 */
    mesh_t part = {0};
    CHECK(gen_part("step", 2, &part) == 0, "gen");
    norm_t nm;
    norm_from_mesh(&part, &nm);
    norm_mesh_to_unit(&nm, &part);
    model_target_t *ta = model_target_new(a, &part, nm.half), *tb = model_target_new(b, &part, nm.half);
    model_stats_t sa, sb;
    CHECK(ta && tb, "targets: %s", cnc_last_error());
    if (ta && tb) {
        CHECK(model_forward_backward(a, ta, NULL, 1, &sa) == 0, "forward float32");
        CHECK(model_forward_backward(b, tb, NULL, 1, &sb) == 0, "forward float16");
        double ta_[4] = {sa.lm, sa.ls, sa.lc, sa.ld}, tb_[4] = {sb.lm, sb.ls, sb.lc, sb.ld};
        const char *nm_[4] = {"L^M", "L^S", "L^C", "L^D"};
        for (int k = 0; k < 4; k++)
            CHECK(fabs(ta_[k] - tb_[k]) <= 1e-2 * fabs(ta_[k]) + 1e-4, "%s %.6g (float32) vs %.6g (float16)",
                  nm_[k], ta_[k], tb_[k]);
        CHECK(fabs(sa.iou - sb.iou) <= 0.01, "IoU %.5f vs %.5f", sa.iou, sb.iou);
        CHECK(sa.n_mill == sb.n_mill && sa.n_drill == sb.n_drill, "steps %d,%d vs %d,%d", sa.n_mill,
              sa.n_drill, sb.n_mill, sb.n_drill);
        printf("round trip: L^M %.6g/%.6g L^S %.6g/%.6g L^C %.6g/%.6g iou %.5f/%.5f\n", sa.lm, sb.lm,
               sa.ls, sb.ls, sa.lc, sb.lc, sa.iou, sb.iou);
    }
    model_target_free(ta);
    model_target_free(tb);
    mesh_free(&part);
    model_free(a);
    model_free(b);

    /* refusals, each message naming the file */
    long off = weights_offset(f16);
    copy_head(f16, bad, s16 - 100);
    expect_refused(bad, "truncated float16", "truncated");
    copy_head(f16, bad, s16);
    poke16(bad, off + 10, 0x1234, 0);
    expect_refused(bad, "garbled float16", "CRC mismatch");
    copy_head(f16, bad, s16);
    poke16(bad, off + 6, 0x7c00, 1); /* +inf with a valid CRC */
    expect_refused(bad, "inf in float16", "non-finite");
    copy_head(f16, bad, s16);
    poke16(bad, off + 6, 0xfe01, 1); /* a NaN */
    expect_refused(bad, "NaN in float16", "non-finite");
    copy_head(f16, bad, s16);
    poke16(bad, 8, 3, 1); /* version 3 */
    expect_refused(bad, "version 3", "version 3");

    /* a weight half precision cannot hold: refused, no file left behind */
    char big[256];
    snprintf(big, sizeof big, "%s/big.ckpt", dir);
    p[5] = (nn_real)7e4;
    CHECK(model_save_fp16(m, big, NULL) == CNC_EINVAL, "a weight of 7e4 was written");
    CHECK(strstr(cnc_last_error(), "parameter 5") != NULL, "message: %s", cnc_last_error());
    CHECK(file_size(big) < 0, "a refused export left %s", big);
    model_free(m);
    remove(f32);
    remove(f16);
    remove(bad);
    remove(dir);
}

int main(void)
{
    test_known();
    test_random_rounding();
    test_checkpoint();
    return test_report("test_ckpt");
}
