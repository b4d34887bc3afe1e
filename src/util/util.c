/* util.c — allocation, atomic files, paths, time, RNG and number parsing (cnc_util.h). */
#define _POSIX_C_SOURCE 200809L
#include "util/cnc_util.h"
#include "util/cnc_error.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <pthread.h>
#include <unistd.h>

/* ---- allocation ------------------------------------------------------------------------ */
void *cnc_calloc(size_t n, size_t size)
{
    if (size && n > SIZE_MAX / size) {
        cnc_error_set(CNC_ENOMEM, "allocation of %zu x %zu bytes overflows", n, size);
        return NULL;
    }
    void *p = calloc(n ? n : 1, size ? size : 1);
    if (!p)
        cnc_error_set(CNC_ENOMEM, "out of memory allocating %zu bytes", n * size);
    return p;
}

void *cnc_realloc(void *p, size_t n, size_t size)
{
    if (size && n > SIZE_MAX / size) {
        cnc_error_set(CNC_ENOMEM, "allocation of %zu x %zu bytes overflows", n, size);
        return NULL;
    }
    size_t bytes = n * size;
    void *q = realloc(p, bytes ? bytes : 1);
    if (!q)
        cnc_error_set(CNC_ENOMEM, "out of memory allocating %zu bytes", n * size);
    return q;
}

/* ---- atomic files ---------------------------------------------------------------------- */
int cnc_tmp_path(char *out, size_t n, const char *path)
{
    int k = snprintf(out, n, "%s.tmp.%ld", path, (long)getpid());
    CNC_CHECK(k > 0 && (size_t)k < n, CNC_EINVAL, "%s: path too long", path);
    return 0;
}

int cnc_rename_commit(const char *tmp, const char *path)
{
    if (rename(tmp, path) != 0) {
        int e = errno;
        remove(tmp);
        return cnc_error_set(CNC_EIO, "%s: cannot write: %s", path, strerror(e));
    }
    return 0;
}

int cnc_afile_open(cnc_afile_t *f, const char *path, const char *mode)
{
    memset(f, 0, sizeof *f);
    CNC_CHECK(strlen(path) < sizeof f->path, CNC_EINVAL, "%s: path too long", path);
    strcpy(f->path, path);
    CNC_TRY(cnc_tmp_path(f->tmp, sizeof f->tmp, path));
    f->fp = fopen(f->tmp, mode);
    if (!f->fp)
        return cnc_error_set(CNC_EIO, "%s: cannot create: %s", path, strerror(errno));
    return 0;
}

int cnc_afile_commit(cnc_afile_t *f)
{
    if (!f->fp)
        return cnc_error_set(CNC_EINTERNAL, "%s: commit of a closed file", f->path);
    int bad = ferror(f->fp);
    if (fflush(f->fp) != 0)
        bad = 1;
    int e = errno;
    if (fclose(f->fp) != 0)
        bad = 1;
    f->fp = NULL;
    if (bad) {
        remove(f->tmp);
        return cnc_error_set(CNC_EIO, "%s: write failed: %s", f->path, strerror(e ? e : EIO));
    }
    return cnc_rename_commit(f->tmp, f->path);
}

void cnc_afile_abort(cnc_afile_t *f)
{
    if (f->fp) {
        fclose(f->fp);
        f->fp = NULL;
        remove(f->tmp);
    }
}

/* ---- files ----------------------------------------------------------------------------- */
int cnc_file_check(const char *path, long long *size)
{
    struct stat st;
    if (stat(path, &st) != 0)
        return cnc_error_set(CNC_ENOENT, "%s: %s", path, strerror(errno));
    if (S_ISDIR(st.st_mode))
        return cnc_error_set(CNC_ENOENT, "%s: is a directory, not a file", path);
    if (!S_ISREG(st.st_mode))
        return cnc_error_set(CNC_ENOENT, "%s: not a regular file", path);
    if (size)
        *size = (long long)st.st_size;
    return 0;
}

int cnc_file_read(const char *path, long long max_bytes, char **out, size_t *len)
{
    long long size = 0;
    *out = NULL;
    CNC_TRY(cnc_file_check(path, &size));
    CNC_CHECK(max_bytes <= 0 || size <= max_bytes, CNC_EFORMAT,
              "%s: %lld bytes is larger than the limit of %lld", path, size, max_bytes);
    FILE *f = fopen(path, "rb");
    if (!f)
        return cnc_error_set(CNC_ENOENT, "%s: cannot open: %s", path, strerror(errno));
    char *buf = cnc_calloc((size_t)size + 1, 1);
    if (!buf) {
        fclose(f);
        return CNC_ENOMEM;
    }
    size_t got = fread(buf, 1, (size_t)size, f);
    int err = ferror(f);
    fclose(f);
    if (err || got != (size_t)size) {
        free(buf);
        return cnc_error_set(CNC_EIO, "%s: read error", path);
    }
    buf[got] = 0;
    *out = buf;
    if (len)
        *len = got;
    return 0;
}

void cnc_path_ext(const char *path, char *ext, size_t n)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(path, '.');
    ext[0] = 0;
    if (!dot || (slash && dot < slash) || n == 0)
        return;
    size_t i = 0;
    for (dot++; *dot && i + 1 < n; dot++)
        ext[i++] = (char)tolower((unsigned char)*dot);
    ext[i] = 0;
}

void cnc_path_stem(const char *path, char *stem, size_t n)
{
    const char *slash = strrchr(path, '/');
    const char *base = slash ? slash + 1 : path;
    snprintf(stem, n, "%s", base);
    char *dot = strrchr(stem, '.');
    if (dot && dot != stem)
        *dot = 0;
}

/* ---- time ------------------------------------------------------------------------------ */
double cnc_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- RNG: xoshiro256** seeded by splitmix64 ------------------------------------------------ */
static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

void cnc_rng_seed(cnc_rng_t *r, uint64_t seed)
{
    for (int i = 0; i < 4; i++)
        r->s[i] = splitmix64(&seed);
}

static uint64_t rotl(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

uint64_t cnc_rng_u64(cnc_rng_t *r)
{
    uint64_t *s = r->s;
    uint64_t result = rotl(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

double cnc_rng_uniform(cnc_rng_t *r)
{
    return (double)(cnc_rng_u64(r) >> 11) * 0x1.0p-53;
}

double cnc_rng_range(cnc_rng_t *r, double lo, double hi)
{
    return lo + (hi - lo) * cnc_rng_uniform(r);
}

int cnc_rng_int(cnc_rng_t *r, int lo, int hi)
{
    if (hi <= lo)
        return lo;
    uint64_t span = (uint64_t)((int64_t)hi - lo + 1);
    return lo + (int)(cnc_rng_u64(r) % span);
}

/* ---- CRC-32 --------------------------------------------------------------------------------- */
static uint32_t crc_table[256];
static pthread_once_t crc_once = PTHREAD_ONCE_INIT;

static void crc_init(void)
{
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t c = i;
        for (int k = 0; k < 8; k++)
            c = c & 1 ? 0xEDB88320u ^ (c >> 1) : c >> 1; /* reflected polynomial 0x04C11DB7 */
        crc_table[i] = c;
    }
}

uint32_t cnc_crc32(uint32_t crc, const void *data, size_t n)
{
    const unsigned char *p = data;
    pthread_once(&crc_once, crc_init);
    crc = ~crc;
    while (n--)
        crc = crc_table[(crc ^ *p++) & 0xff] ^ (crc >> 8);
    return ~crc;
}

/* ---- numbers --------------------------------------------------------------------------- */
int cnc_parse_double(const char *s, const char *what, double *out)
{
    char *end;
    errno = 0;
    double v = s ? strtod(s, &end) : 0;
    CNC_CHECK(s && *s && end != s && *end == 0 && errno == 0 && isfinite(v), CNC_EINVAL,
              "%s: '%s' is not a finite number", what, s ? s : "");
    *out = v;
    return 0;
}

int cnc_parse_int(const char *s, const char *what, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = s ? strtol(s, &end, 10) : 0;
    CNC_CHECK(s && *s && end != s && *end == 0 && errno == 0, CNC_EINVAL,
              "%s: '%s' is not an integer", what, s ? s : "");
    CNC_CHECK(v >= lo && v <= hi, CNC_EINVAL, "%s: %ld is out of range [%ld, %ld]", what, v, lo,
              hi);
    *out = v;
    return 0;
}

int cnc_parse_res(const char *s, long *out)
{
    return cnc_parse_int(s, "--res", CNC_RES_MIN, CNC_RES_MAX, out);
}
