/* checkpoint.c — model checkpoints (model.h, docs/checkpoint.md). */
#include "train/model.h"
#include "model_internal.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "util/cnc_half.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MAGIC "CNCNETCK"


static cJSON *config_json(const model_config_t *c)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "grid", c->enc.res);
    cJSON_AddItemToObject(o, "encoder_widths", cJSON_CreateIntArray(c->enc.width, 5));
    cJSON_AddNumberToObject(o, "encoder_slope", c->enc.slope);
    cJSON_AddNumberToObject(o, "hidden", c->hidden);
    cJSON_AddNumberToObject(o, "head_width", c->head_width);
    cJSON_AddNumberToObject(o, "n_res", c->n_res);
    cJSON_AddNumberToObject(o, "n_path", c->n_path);
    cJSON_AddNumberToObject(o, "max_mill", c->max_mill);
    cJSON_AddNumberToObject(o, "max_drill", c->max_drill);
    cJSON_AddNumberToObject(o, "stop_voxels", c->stop_voxels);
    cJSON_AddNumberToObject(o, "w", c->w);
    cJSON_AddItemToObject(o, "milling_radii", cJSON_CreateDoubleArray(c->mill_radii, c->n_mill_tools));
    cJSON_AddItemToObject(o, "drilling_radii", cJSON_CreateDoubleArray(c->drill_radii, c->n_drill_tools));
    cJSON_AddNumberToObject(o, "lr", c->lr);
    cJSON_AddNumberToObject(o, "beta1", c->beta1);
    cJSON_AddNumberToObject(o, "beta2", c->beta2);
    cJSON_AddNumberToObject(o, "lr_decay", c->lr_decay);
    cJSON_AddNumberToObject(o, "lr_step", (double)c->lr_step);
    return o;
}

/* The parameters as float16 little-endian bit patterns, i.e. what a weights-only file stores;
 * refuses a value half precision cannot hold (beyond 65504, or not finite), since the file would
 * then be refused on load. */
static int to_half(const nn_real *s, size_t k, size_t base, unsigned char *out, double *max_err,
                   const char *path)
{
    for (size_t j = 0; j < k; j++) {
        float f = (float)s[j];
        uint16_t h = cnc_float_to_half(f);
        if (!isfinite(f) || cnc_half_is_nonfinite(h))
            return cnc_error_set(CNC_EINVAL, "%s: parameter %zu is %g: beyond half precision's "
                                 "range (%g)", path, base + j, (double)f, (double)CNC_HALF_MAX);
        double err = fabs((double)cnc_half_to_float(h) - (double)s[j]);
        if (err > *max_err)
            *max_err = err;
        out[2 * j] = (unsigned char)(h & 0xff);
        out[2 * j + 1] = (unsigned char)(h >> 8);
    }
    return 0;
}

/* fp16: version 2, weights only, float16; else version 1, float32, Adam's moments if asked. */
static int save_common(const model_t *m, const char *path, int with_adam, int fp16,
                       double *max_err)
{
    const model_config_t *c = model_config(m);
    if (fp16)
        with_adam = 0;
    cJSON *h = cJSON_CreateObject();
    cJSON_AddStringToObject(h, "format", "cncnet-checkpoint");
    cJSON_AddItemToObject(h, "config", config_json(c));
    cJSON_AddNumberToObject(h, "n_params", (double)model_num_params(m));
    cJSON_AddNumberToObject(h, "iterations", (double)model_iterations(m));
    cJSON_AddNumberToObject(h, "adam_step", fp16 ? 0 : (double)model_adam_step(m));
    cJSON_AddBoolToObject(h, "adam", with_adam);
    cJSON_AddStringToObject(h, "dtype", fp16 ? "float16-le" : "float32-le");
    char *js = cJSON_PrintUnformatted(h);
    cJSON_Delete(h);
    if (!js)
        return CNC_ENOMEM;
    size_t n = model_slab_n(m);
    float *buf = malloc(65536 * sizeof *buf); /* also holds 65536 halves' bytes */
    if (!buf) {
        free(js);
        return CNC_ENOMEM;
    }
    cnc_afile_t f;
    int rc = cnc_afile_open(&f, path, "wb");
    if (rc < 0) {
        free(js);
        free(buf);
        return rc;
    }
    /* float32 files stay version 1, so that an older cncnet still reads them */
    uint32_t ver = fp16 ? MODEL_CKPT_VERSION_FP16 : MODEL_CKPT_VERSION, hl = (uint32_t)strlen(js);
    uint32_t crc = 0;
    crc = cnc_crc32(crc, MAGIC, 8);
    crc = cnc_crc32(crc, &ver, 4);
    crc = cnc_crc32(crc, &hl, 4);
    crc = cnc_crc32(crc, js, hl);
    fwrite(MAGIC, 1, 8, f.fp);
    fwrite(&ver, 4, 1, f.fp);
    fwrite(&hl, 4, 1, f.fp);
    fwrite(js, 1, hl, f.fp);
    free(js);
    double err = 0;
    for (int which = 0; which < (with_adam ? 3 : 1) && rc == 0; which++) {
        const nn_real *s = model_slab((model_t *)m, which);
        for (size_t i = 0; i < n && rc == 0; i += 65536) {
            size_t k = n - i < 65536 ? n - i : 65536;
            if (fp16) {
                unsigned char *b = (unsigned char *)buf;
                if ((rc = to_half(s + i, k, i, b, &err, path)) < 0)
                    break;
                crc = cnc_crc32(crc, b, 2 * k);
                fwrite(b, 1, 2 * k, f.fp);
                continue;
            }
            for (size_t j = 0; j < k; j++)
                buf[j] = (float)s[i + j];
            crc = cnc_crc32(crc, buf, k * sizeof *buf);
            fwrite(buf, sizeof *buf, k, f.fp);
        }
    }
    free(buf);
    if (rc < 0) {
        cnc_afile_abort(&f);
        return rc;
    }
    if (max_err)
        *max_err = err;
    fwrite(&crc, 4, 1, f.fp);
    return cnc_afile_commit(&f);
}

int model_save(const model_t *m, const char *path, int with_adam)
{
    return save_common(m, path, with_adam, 0, NULL);
}

int model_save_fp16(const model_t *m, const char *path, double *max_abs_err)
{
    return save_common(m, path, 0, 1, max_abs_err);
}

static int read_config(const char *path, const cJSON *c, model_config_t *mc)
{
    model_config_default(mc);
#define NUM(key, dst)                                                                              \
    do {                                                                                           \
        const cJSON *it_ = cJSON_GetObjectItemCaseSensitive(c, key);                               \
        if (!cJSON_IsNumber(it_))                                                                  \
            return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header lacks config.%s", path, key); \
        if (!(fabs(it_->valuedouble) < 1e9)) /* before any (int) cast: UB out of range */         \
            return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header's config.%s is out of range", \
                                 path, key);                                                       \
        dst = it_->valuedouble;                                                                    \
    } while (0)
    double v;
    NUM("grid", v);
    mc->enc.res = (int)v;
    NUM("encoder_slope", mc->enc.slope);
    NUM("hidden", v);
    mc->hidden = (int)v;
    NUM("head_width", v);
    mc->head_width = (int)v;
    NUM("n_res", v);
    mc->n_res = (int)v;
    NUM("n_path", v);
    mc->n_path = (int)v;
    NUM("max_mill", v);
    mc->max_mill = (int)v;
    NUM("max_drill", v);
    mc->max_drill = (int)v;
    NUM("stop_voxels", v);
    mc->stop_voxels = (int)v;
    NUM("w", mc->w);
    NUM("lr", mc->lr);
    NUM("beta1", mc->beta1);
    NUM("beta2", mc->beta2);
    NUM("lr_decay", mc->lr_decay);
    NUM("lr_step", v);
    mc->lr_step = (long)v;
#undef NUM
    const cJSON *wd = cJSON_GetObjectItemCaseSensitive(c, "encoder_widths");
    if (!cJSON_IsArray(wd) || cJSON_GetArraySize(wd) != 5)
        return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header lacks config.encoder_widths", path);
    for (int i = 0; i < 5; i++)
        mc->enc.width[i] = cJSON_GetArrayItem(wd, i)->valueint;
    const char *keys[2] = {"milling_radii", "drilling_radii"};
    for (int t = 0; t < 2; t++) {
        const cJSON *r = cJSON_GetObjectItemCaseSensitive(c, keys[t]);
        int n = cJSON_IsArray(r) ? cJSON_GetArraySize(r) : 0;
        if (n < 1 || n > MODEL_MAX_TOOLS)
            return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header has a bad config.%s", path, keys[t]);
        double *dst = t ? mc->drill_radii : mc->mill_radii;
        for (int i = 0; i < n; i++)
            dst[i] = cJSON_GetArrayItem(r, i)->valuedouble;
        if (t)
            mc->n_drill_tools = n;
        else
            mc->n_mill_tools = n;
    }
    /* a header is data: a width of 10^9 would have model_new allocate before the size check */
    if (mc->hidden > 4096 || mc->head_width > 4096 || mc->enc.res > 256)
        return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header's sizes are out of range (hidden "
                             "%d, width %d, grid %d)", path, mc->hidden, mc->head_width, mc->enc.res);
    return model_config_check(mc);
}

int model_load_info(const char *path, model_t **out, model_ckpt_info_t *info)
{
    *out = NULL;
    if (info)
        memset(info, 0, sizeof *info);
    long long size;
    CNC_TRY(cnc_file_check(path, &size));
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return cnc_error_set(CNC_ENOENT, "%s: %s", path, strerror(errno));
    char magic[8];
    uint32_t ver = 0, hl = 0;
    int rc = 0;
    char *js = NULL;
    cJSON *h = NULL;
    model_t *m = NULL;
    float *buf = NULL;
    if (fread(magic, 1, 8, fp) != 8 || memcmp(magic, MAGIC, 8) != 0) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: not a cncnet checkpoint (bad magic)", path);
        goto done;
    }
    if (fread(&ver, 4, 1, fp) != 1 || fread(&hl, 4, 1, fp) != 1) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: truncated checkpoint header", path);
        goto done;
    }
    if (ver != MODEL_CKPT_VERSION && ver != MODEL_CKPT_VERSION_FP16) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint version %u (this cncnet reads versions %d "
                           "and %d)", path, ver, MODEL_CKPT_VERSION, MODEL_CKPT_VERSION_FP16);
        goto done;
    }
    if (hl == 0 || (long long)hl > size - 20) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: truncated checkpoint header", path);
        goto done;
    }
    js = cnc_calloc((size_t)hl + 1, 1);
    if (!js || fread(js, 1, hl, fp) != hl) {
        rc = js ? cnc_error_set(CNC_EFORMAT, "%s: truncated checkpoint header", path) : CNC_ENOMEM;
        goto done;
    }
    uint32_t crc = 0;
    crc = cnc_crc32(crc, MAGIC, 8);
    crc = cnc_crc32(crc, &ver, 4);
    crc = cnc_crc32(crc, &hl, 4);
    crc = cnc_crc32(crc, js, hl);
    h = cJSON_Parse(js);
    const cJSON *fmt = h ? cJSON_GetObjectItemCaseSensitive(h, "format") : NULL;
    if (!cJSON_IsString(fmt) || strcmp(fmt->valuestring, "cncnet-checkpoint") != 0) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint header is not valid", path);
        goto done;
    }
    /* version 1 is float32 (its dtype was always "float32-le"); version 2 says which */
    const cJSON *dt = cJSON_GetObjectItemCaseSensitive(h, "dtype");
    const char *dtype = cJSON_IsString(dt) ? dt->valuestring : "";
    int fp16 = ver == MODEL_CKPT_VERSION_FP16;
    if (strcmp(dtype, fp16 ? "float16-le" : "float32-le") != 0) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint version %u with dtype '%s' (expected %s)",
                           path, ver, dtype, fp16 ? "float16-le" : "float32-le");
        goto done;
    }
    model_config_t mc;
    if ((rc = read_config(path, cJSON_GetObjectItemCaseSensitive(h, "config"), &mc)) < 0)
        goto done;
    const cJSON *np = cJSON_GetObjectItemCaseSensitive(h, "n_params");
    const cJSON *ad = cJSON_GetObjectItemCaseSensitive(h, "adam");
    const cJSON *itn = cJSON_GetObjectItemCaseSensitive(h, "iterations");
    const cJSON *ast = cJSON_GetObjectItemCaseSensitive(h, "adam_step");
    int with_adam = cJSON_IsTrue(ad);
    if (fp16 && with_adam) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: a float16 checkpoint cannot hold Adam's moments", path);
        goto done;
    }
    if (cJSON_IsNumber(itn) && !(itn->valuedouble >= 0 && itn->valuedouble < 1e15)) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: bad iteration count %g", path, itn->valuedouble);
        goto done;
    }
    m = model_new(&mc, 0);
    if (!m) {
        rc = CNC_ENOMEM;
        goto done;
    }
    size_t n = model_slab_n(m);
    if (!cJSON_IsNumber(np) || (size_t)np->valuedouble != n) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: parameter count does not match its configuration", path);
        goto done;
    }
    int es = fp16 ? 2 : 4; /* bytes per stored real */
    long long want = 16 + (long long)hl + (long long)n * es * (with_adam ? 3 : 1) + 4;
    if (size != want) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: truncated or padded checkpoint (%lld bytes, expected %lld)",
                           path, size, want);
        goto done;
    }
    buf = malloc(65536 * sizeof *buf);
    if (!buf) {
        rc = CNC_ENOMEM;
        goto done;
    }
    for (int which = 0; which < (with_adam ? 3 : 1); which++) {
        nn_real *s = model_slab(m, which);
        for (size_t i = 0; i < n; i += 65536) {
            size_t k = n - i < 65536 ? n - i : 65536;
            if (fread(buf, (size_t)es, k, fp) != k) {
                rc = cnc_error_set(CNC_EFORMAT, "%s: truncated checkpoint", path);
                goto done;
            }
            crc = cnc_crc32(crc, buf, k * (size_t)es);
            const unsigned char *b = (const unsigned char *)buf;
            for (size_t j = 0; j < k; j++) {
                uint16_t hv = fp16 ? (uint16_t)(b[2 * j] | (b[2 * j + 1] << 8)) : 0;
                if (fp16 ? cnc_half_is_nonfinite(hv) : !isfinite(buf[j])) {
                    rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint holds a non-finite value "
                                       "(parameter %zu)", path, i + j);
                    goto done;
                }
                s[i + j] = fp16 ? cnc_half_to_float(hv) : buf[j];
            }
        }
    }
    uint32_t stored;
    if (fread(&stored, 4, 1, fp) != 1 || stored != crc) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint is corrupted (CRC mismatch)", path);
        goto done;
    }
    model_set_iterations(m, cJSON_IsNumber(itn) ? (long)itn->valuedouble : 0,
                         with_adam && cJSON_IsNumber(ast) ? (long)ast->valuedouble : 0);
    if (info) {
        info->version = (int)ver;
        info->fp16 = fp16;
        info->has_adam = with_adam;
        info->iterations = model_iterations(m);
        info->bytes = size;
    }
    *out = m;
    m = NULL;
done:
    fclose(fp);
    free(js);
    free(buf);
    cJSON_Delete(h);
    model_free(m);
    return rc;
}

int model_load(const char *path, model_t **out)
{
    return model_load_info(path, out, NULL);
}

int model_check_compatible(const model_t *m, const model_config_t *want)
{
    const model_config_t *c = model_config(m);
    CNC_CHECK(c->enc.res == want->enc.res, CNC_EINVAL,
              "the model was trained on a %d^3 grid, not %d^3", c->enc.res, want->enc.res);
    CNC_CHECK(c->n_mill_tools == want->n_mill_tools && c->n_drill_tools == want->n_drill_tools,
              CNC_EINVAL, "the model's tool set has %d milling and %d drilling tools, not %d and %d",
              c->n_mill_tools, c->n_drill_tools, want->n_mill_tools, want->n_drill_tools);
    for (int i = 0; i < c->n_mill_tools; i++)
        CNC_CHECK(fabs(c->mill_radii[i] - want->mill_radii[i]) <= 1e-9, CNC_EINVAL,
                  "the model's milling radius %d is %g, not %g", i, c->mill_radii[i], want->mill_radii[i]);
    for (int i = 0; i < c->n_drill_tools; i++)
        CNC_CHECK(fabs(c->drill_radii[i] - want->drill_radii[i]) <= 1e-9, CNC_EINVAL,
                  "the model's drilling radius %d is %g, not %g", i, c->drill_radii[i], want->drill_radii[i]);
    return 0;
}
