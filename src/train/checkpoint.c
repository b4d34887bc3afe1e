/* checkpoint.c — model checkpoints (model.h, docs/checkpoint.md). */
#include "train/model.h"
#include "model_internal.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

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

int model_save(const model_t *m, const char *path, int with_adam)
{
    const model_config_t *c = model_config(m);
    cJSON *h = cJSON_CreateObject();
    cJSON_AddStringToObject(h, "format", "cncnet-checkpoint");
    cJSON_AddItemToObject(h, "config", config_json(c));
    cJSON_AddNumberToObject(h, "n_params", (double)model_num_params(m));
    cJSON_AddNumberToObject(h, "iterations", (double)model_iterations(m));
    cJSON_AddNumberToObject(h, "adam_step", (double)model_adam_step(m));
    cJSON_AddBoolToObject(h, "adam", with_adam);
    cJSON_AddStringToObject(h, "dtype", "float32-le");
    char *js = cJSON_PrintUnformatted(h);
    cJSON_Delete(h);
    if (!js)
        return CNC_ENOMEM;
    cnc_afile_t f;
    int rc = cnc_afile_open(&f, path, "wb");
    if (rc < 0) {
        free(js);
        return rc;
    }
    uint32_t ver = MODEL_CKPT_VERSION, hl = (uint32_t)strlen(js), crc = 0;
    crc = cnc_crc32(crc, MAGIC, 8);
    crc = cnc_crc32(crc, &ver, 4);
    crc = cnc_crc32(crc, &hl, 4);
    crc = cnc_crc32(crc, js, hl);
    fwrite(MAGIC, 1, 8, f.fp);
    fwrite(&ver, 4, 1, f.fp);
    fwrite(&hl, 4, 1, f.fp);
    fwrite(js, 1, hl, f.fp);
    free(js);
    size_t n = model_slab_n(m);
    float *buf = malloc(65536 * sizeof *buf);
    if (!buf) {
        cnc_afile_abort(&f);
        return CNC_ENOMEM;
    }
    for (int which = 0; which < (with_adam ? 3 : 1); which++) {
        const nn_real *s = model_slab((model_t *)m, which);
        for (size_t i = 0; i < n; i += 65536) {
            size_t k = n - i < 65536 ? n - i : 65536;
            for (size_t j = 0; j < k; j++)
                buf[j] = (float)s[i + j];
            crc = cnc_crc32(crc, buf, k * sizeof *buf);
            fwrite(buf, sizeof *buf, k, f.fp);
        }
    }
    free(buf);
    fwrite(&crc, 4, 1, f.fp);
    return cnc_afile_commit(&f);
}

static int read_config(const char *path, const cJSON *c, model_config_t *mc)
{
    model_config_default(mc);
#define NUM(key, dst)                                                                              \
    do {                                                                                           \
        const cJSON *it_ = cJSON_GetObjectItemCaseSensitive(c, key);                               \
        if (!cJSON_IsNumber(it_))                                                                  \
            return cnc_error_set(CNC_EFORMAT, "%s: checkpoint header lacks config.%s", path, key); \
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
    return model_config_check(mc);
}

int model_load(const char *path, model_t **out)
{
    *out = NULL;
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
    if (ver != MODEL_CKPT_VERSION) {
        rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint version %u (this cncnet reads version %d)",
                           path, ver, MODEL_CKPT_VERSION);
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
    model_config_t mc;
    if ((rc = read_config(path, cJSON_GetObjectItemCaseSensitive(h, "config"), &mc)) < 0)
        goto done;
    const cJSON *np = cJSON_GetObjectItemCaseSensitive(h, "n_params");
    const cJSON *ad = cJSON_GetObjectItemCaseSensitive(h, "adam");
    const cJSON *itn = cJSON_GetObjectItemCaseSensitive(h, "iterations");
    const cJSON *ast = cJSON_GetObjectItemCaseSensitive(h, "adam_step");
    int with_adam = cJSON_IsTrue(ad);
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
    long long want = 16 + (long long)hl + (long long)n * 4 * (with_adam ? 3 : 1) + 4;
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
            if (fread(buf, sizeof *buf, k, fp) != k) {
                rc = cnc_error_set(CNC_EFORMAT, "%s: truncated checkpoint", path);
                goto done;
            }
            crc = cnc_crc32(crc, buf, k * sizeof *buf);
            for (size_t j = 0; j < k; j++) {
                if (!isfinite(buf[j])) {
                    rc = cnc_error_set(CNC_EFORMAT, "%s: checkpoint holds a non-finite value", path);
                    goto done;
                }
                s[i + j] = buf[j];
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
