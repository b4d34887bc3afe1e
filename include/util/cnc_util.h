/* cnc_util.h — small shared helpers: checked allocation, atomic file output, timing, RNG.
 *
 * Atomic output: every output file is written to "<path>.tmp.<pid>" and renamed over <path>
 * only when complete, so an interrupted or failed run never leaves a half-written file.
 */
#ifndef CNC_UTIL_H
#define CNC_UTIL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846 /* not in strict C11 */
#endif

/* ---- allocation ------------------------------------------------------------------------ */
/* calloc(n, size) with an overflow check; records CNC_ENOMEM and returns NULL on failure. */
void *cnc_calloc(size_t n, size_t size);
/* realloc with an overflow check on n*size; on failure records CNC_ENOMEM, returns NULL and
 * leaves *p untouched. */
void *cnc_realloc(void *p, size_t n, size_t size);

/* ---- atomic files ---------------------------------------------------------------------- */
typedef struct {
    FILE *fp;            /* open stream on the temporary file */
    char path[4096];     /* final path */
    char tmp[4200];      /* temporary path in the same directory */
} cnc_afile_t;

/* Open a temporary file next to `path` for writing ("w" or "wb"). */
int cnc_afile_open(cnc_afile_t *f, const char *path, const char *mode);
/* Flush, close and rename onto the final path. On failure the temporary is removed. */
int cnc_afile_commit(cnc_afile_t *f);
/* Close and remove the temporary (for error paths). Safe to call twice. */
void cnc_afile_abort(cnc_afile_t *f);
/* Make a temporary path for `path` (for writers that open files themselves, such as
 * OpenMesh), and rename it onto `path` afterwards. */
int cnc_tmp_path(char *out, size_t n, const char *path);
int cnc_rename_commit(const char *tmp, const char *path);

/* ---- files ----------------------------------------------------------------------------- */
/* Check that `path` is an existing regular file; CNC_ENOENT with a clear message if not.
 * On success stores its size in *size (may be NULL). */
int cnc_file_check(const char *path, long long *size);
/* Read a whole regular file into a NUL-terminated buffer (caller frees). Refuses a missing file
 * or a directory (CNC_ENOENT) and a file over max_bytes (CNC_EFORMAT, naming both sizes; 0 = no
 * limit). *len (may be NULL) gets the byte count. */
int cnc_file_read(const char *path, long long max_bytes, char **out, size_t *len);
/* The extension of `path` in lower case without the dot ("stl"), or "" if none. */
void cnc_path_ext(const char *path, char *ext, size_t n);
/* The file name without directory and extension ("part" for "/a/part.stl"). */
void cnc_path_stem(const char *path, char *stem, size_t n);

/* ---- time ------------------------------------------------------------------------------ */
double cnc_now(void); /* monotonic seconds */

/* ---- RNG (passed by pointer; never rand()) --------------------------------------------- */
typedef struct {
    uint64_t s[4]; /* xoshiro256** state */
} cnc_rng_t;
void cnc_rng_seed(cnc_rng_t *r, uint64_t seed); /* seeds via splitmix64 */
uint64_t cnc_rng_u64(cnc_rng_t *r);
double cnc_rng_uniform(cnc_rng_t *r);           /* [0, 1) with 53 random bits */
double cnc_rng_range(cnc_rng_t *r, double lo, double hi);
int cnc_rng_int(cnc_rng_t *r, int lo, int hi);  /* inclusive range */

/* ---- checksums ------------------------------------------------------------------------ */
/* CRC-32 (IEEE 802.3, as zlib.crc32 and `cksum -o3`): start with crc = 0, feed the bytes in any
 * number of calls. Used by checkpoints and the Modbus upload. */
uint32_t cnc_crc32(uint32_t crc, const void *data, size_t n);

/* ---- numbers --------------------------------------------------------------------------- */
/* Parse a whole string as a finite double / int; CNC_EINVAL naming `what` otherwise. */
int cnc_parse_double(const char *s, const char *what, double *out);
int cnc_parse_int(const char *s, const char *what, long lo, long hi, long *out);

/* ---- grid resolution (--res) ----------------------------------------------------------- */
/* The one accepted range of every command's --res N (cells along the longest side: voxel,
 * carve, sim, eval, plan). The upper bound is the largest every command can honour:
 * plan_carve_mesh pads its lattice by 8 cells (VOXEL_MAX_N - 8 = 1016), the simulator by 4; at
 * 1016 a grid is 1.05e9 cells (4.2 GB per float field; `voxel` writes one). The lower bound is
 * the coarsest grid the simulator and the carver take. */
#define CNC_RES_MIN 8
#define CNC_RES_MAX 1016
/* Parse a --res value: a whole number in CNC_RES_MIN..CNC_RES_MAX, else CNC_EINVAL with the one
 * message every command prints: "--res: 7 is out of range [8, 1016]" (or "--res: 'x' is not an
 * integer"). */
int cnc_parse_res(const char *s, long *out);

#endif
