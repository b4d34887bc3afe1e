/* cmd_train.c — `cncnet train CORPUS_DIR -o model.ckpt`: pretrain one model over a corpus of
 * meshes (CNC-Net §4.3), with periodic atomic checkpoints and --resume. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "dist/dist.h"
#include "train/model.h"
#include "train/pretrain.h"
#include "voxel/norm.h"

#include <dirent.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *help =
    "usage: cncnet train CORPUS_DIR -o MODEL.ckpt [--resume] [--iters N] [--time S]\n"
    "                    [--every N] [--seed N] [--units U] [--grid N] [--hidden N]\n"
    "                    [--width N] [--batch N] [--clip C] [--lr LR] [--warm-start rough|none]\n"
    "                    [--rough-cells N] [--rough-ops N] [--curve FILE] [--export-fp16 OUT]\n"
    "                    [--quiet]\n"
    "       cncnet train -o MODEL.ckpt --export-fp16 OUT   (convert only, no training)\n"
    "       mpirun -np N cncnet train CORPUS_DIR -o MODEL.ckpt ...   (data-parallel)\n\n"
    "Pretrains one model over every mesh (.stl .obj .off .ply) in CORPUS_DIR with the same\n"
    "self-supervised losses as 'plan'. Each step takes --batch parts, averages their\n"
    "gradients, clips the norm to --clip and makes one Adam step. By default every part's\n"
    "milling starts on its roughing plan (made on its first visit), as 'plan' does.\n"
    "Under mpirun each process takes a shard of the corpus (part i goes to rank i mod N) and\n"
    "the gradients are summed over the ranks every step (MPI_Allreduce), so the weights stay\n"
    "identical (their CRC-32 is compared at every checkpoint); rank 0 writes the checkpoint\n"
    "and the curve. The checkpoint (docs/checkpoint.md) holds the weights and Adam's state;\n"
    "it is written atomically every --every steps, at the end, and on SIGINT.\n\n"
    "options:\n"
    "  -o FILE      the checkpoint to write\n"
    "  --resume     continue from FILE (weights, Adam state, iteration count), under any N\n"
    "  --iters N    steps to run in this call (default 1000)\n"
    "  --time S     stop after S seconds instead (whichever comes first)\n"
    "  --every N    checkpoint every N steps (default 100)\n"
    "  --seed N     initial weights and part order (default 1)\n"
    "  --units U    the corpus' units: mm (default), cm, m, in\n"
    "  --grid N     training grid / encoder input N^3, a multiple of 16 (default 64)\n"
    "  --hidden N   LSTM hidden size (default 256)\n"
    "  --width N    decoder width (default 256)\n"
    "               (architecture options apply to a new model; --resume keeps the file's)\n"
    "  --batch N    parts per process per step (default 1)\n"
    "  --clip C     clip the global gradient norm to C (default 1; 0: off)\n"
    "  --lr LR      Adam's learning rate of a new model (default 1e-4)\n"
    "  --warm-start rough|none  start each part's milling on its roughing plan (default\n"
    "               rough), or from the network alone (the paper)\n"
    "  --rough-cells N, --rough-ops N  the roughing plans' grid and passes (default 128, 30)\n"
    "  --curve FILE one CSV line per step: every loss term, the gradient norm, per block too\n"
    "  --export-fp16 OUT  also write OUT, the weights alone in half precision (a quarter of\n"
    "               the size: what samples/pretrained.ckpt is; plan --model reads it, --resume\n"
    "               refuses it); without CORPUS_DIR, just convert -o's checkpoint\n"
    "  --quiet      no progress lines\n"
    "exit status: 0 done, 2 bad corpus or option, 3 I/O or MPI failure, 130 interrupted (saved).\n";

static volatile sig_atomic_t stop_flag;
static void on_sigint(int s)
{
    (void)s;
    stop_flag = 1;
}

static int is_mesh(const char *name)
{
    char ext[16];
    cnc_path_ext(name, ext, sizeof ext);
    return !strcmp(ext, "stl") || !strcmp(ext, "obj") || !strcmp(ext, "off") || !strcmp(ext, "ply");
}

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static void on_progress(void *ctx, const pretrain_progress_t *p)
{
    double *last = ctx;
    if (p->seconds - *last < 10 && p->done > 1)
        return;
    *last = p->seconds;
    const model_stats_t *s = &p->mean;
    fprintf(stderr, "iter %ld  loss %.4f (M %.4f D %.4f S %.4f C %.4f)  train iou %.3f  "
                    "|g| %.3g%s  %.0fs\n",
            p->iter, s->loss, s->lm, s->ld, s->ls, s->lc, s->iou, p->grad_norm,
            p->clipped ? " clipped" : "", p->seconds);
}

static void on_note(void *ctx, const char *line)
{
    (void)ctx;
    fprintf(stderr, "cncnet train: %s\n", line);
}

/* Write the weights of m (or of the checkpoint `from`) to `to` in half precision; prints one line
 * (unless quiet) and returns the exit status. */
static int export_fp16(const char *from, const char *to, model_t *m, int quiet)
{
    model_t *own = NULL;
    int rc = 0;
    if (!m) {
        if ((rc = model_load(from, &own)) < 0)
            return cli_fail("train", rc);
        m = own;
    }
    double err = 0;
    rc = model_save_fp16(m, to, &err);
    long long bytes = 0;
    if (rc == 0)
        rc = cnc_file_check(to, &bytes);
    if (rc == 0 && !quiet)
        printf("%s: %zu parameters as float16, %lld bytes (largest rounding error %.3g)\n", to,
               model_num_params(m), bytes, err);
    model_free(own);
    return rc < 0 ? cli_fail("train", rc) : 0;
}

/* The corpus' meshes, sorted (readdir's order is not reproducible). */
static int list_corpus(const char *dir, char ***out, int *n_out)
{
    *out = NULL;
    *n_out = 0;
    DIR *d = opendir(dir);
    CNC_CHECK(d, CNC_ENOENT, "%s: cannot open the corpus directory", dir);
    char **files = NULL;
    int nf = 0, rc = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.' || !is_mesh(e->d_name))
            continue;
        char **nfiles = realloc(files, (size_t)(nf + 1) * sizeof *files);
        size_t len = strlen(dir) + strlen(e->d_name) + 2;
        if (!nfiles || !(nfiles[nf] = malloc(len))) {
            free(nfiles ? nfiles : files);
            files = NULL;
            rc = CNC_ENOMEM;
            break;
        }
        files = nfiles;
        snprintf(files[nf++], len, "%s/%s", dir, e->d_name);
    }
    closedir(d);
    if (rc == 0 && nf == 0)
        rc = cnc_error_set(CNC_EINVAL, "%s: no meshes (.stl .obj .off .ply) in the corpus", dir);
    if (rc == 0)
        qsort(files, (size_t)nf, sizeof *files, cmp_str);
    *out = files;
    *n_out = files ? nf : 0;
    return rc;
}

int cmd_train(int argc, char **argv)
{
    const char *dir = NULL, *out = NULL, *curve_path = NULL, *fp16_path = NULL;
    long iters = 1000, every = 100, seed = 1, grid = 64, hidden = 256, width = 256, batch = 1;
    long rough_cells = 128, rough_ops = 30;
    double seconds = 0, clip = 1, lr = -1;
    int resume = 0, quiet = 0, warm = 1;
    mesh_read_opts_t ro;
    mesh_read_opts_default(&ro);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        int rc = 0;
        if (cli_is_help(a)) {
            fputs(help, stdout);
            return 0;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--output")) {
            if (!(out = cli_value("train", argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--export-fp16")) {
            if (!(fp16_path = cli_value("train", argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--curve")) {
            if (!(curve_path = cli_value("train", argc, argv, &i)))
                return 2;
        } else if (!strcmp(a, "--iters")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--iters", 1, 100000000, &iters);
        } else if (!strcmp(a, "--every")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--every", 1, 100000000, &every);
        } else if (!strcmp(a, "--batch")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--batch", 1, 4096, &batch);
        } else if (!strcmp(a, "--rough-cells")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--rough-cells", 16, 1024, &rough_cells);
        } else if (!strcmp(a, "--rough-ops")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--rough-ops", 1, MODEL_MAX_STEPS, &rough_ops);
        } else if (!strcmp(a, "--seed")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--seed", 0, 2147483647, &seed);
        } else if (!strcmp(a, "--time")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_double(v, "--time", &seconds);
            if (rc == 0 && !(seconds > 0))
                return cli_usage("train", "--time must be > 0");
        } else if (!strcmp(a, "--clip")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_double(v, "--clip", &clip);
            if (rc == 0 && !(clip >= 0 && clip < 1e30))
                return cli_usage("train", "--clip must be >= 0");
        } else if (!strcmp(a, "--lr")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_double(v, "--lr", &lr);
            if (rc == 0 && !(lr > 0 && lr < 1))
                return cli_usage("train", "--lr must be in (0, 1)");
        } else if (!strcmp(a, "--warm-start")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            if (strcmp(v, "rough") && strcmp(v, "none"))
                return cli_usage("train", "--warm-start must be rough or none, not '%s'", v);
            warm = !strcmp(v, "rough");
        } else if (!strcmp(a, "--units")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = mesh_units_parse(v, &ro.mm_per_unit);
        } else if (!strcmp(a, "--grid") || !strcmp(a, "--hidden") || !strcmp(a, "--width")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            long *dst = !strcmp(a, "--grid") ? &grid : !strcmp(a, "--hidden") ? &hidden : &width;
            rc = cnc_parse_int(v, a, !strcmp(a, "--grid") ? 16 : 1, !strcmp(a, "--grid") ? 128 : 1024, dst);
            if (rc == 0 && !strcmp(a, "--grid") && grid % 16)
                return cli_usage("train", "--grid %ld is not a multiple of 16", grid);
        } else if (!strcmp(a, "--resume")) {
            resume = 1;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage("train", "unknown option '%s'", a);
        } else if (!dir) {
            dir = a;
        } else {
            return cli_usage("train", "unexpected argument '%s'", a);
        }
        if (rc < 0)
            return cli_fail("train", rc);
    }
    if (!dir && fp16_path && out) /* convert only */
        return export_fp16(out, fp16_path, NULL, quiet);
    if (!dir)
        return cli_usage("train", "missing CORPUS_DIR");
    if (resume && lr > 0) /* the checkpoint's configuration holds its learning rate */
        return cli_usage("train", "--lr applies to a new model; --resume keeps the checkpoint's");
    if (!out)
        return cli_usage("train", "missing -o MODEL.ckpt");
    dist_t *d = NULL;
    int rc = dist_init(&argc, &argv, &d);
    if (rc < 0)
        return cli_fail("train", rc);
    int rank = dist_rank(d);
    if (rank != 0)
        quiet = 1; /* one voice: rank 0's (the others still report their own errors) */
    char **files = NULL;
    int nf = 0;
    model_t *m = NULL;
    FILE *curve = NULL;
    char curve_tmp[4200];
    int export_status = 0; /* --export-fp16's exit status (its error already printed) */
    if ((rc = list_corpus(dir, &files, &nf)) < 0)
        goto done;
    if (resume) {
        model_ckpt_info_t info;
        if ((rc = model_load_info(out, &m, &info)) < 0)
            goto done;
        if (!info.has_adam) { /* Adam restarted from zero would not be the same run resumed */
            rc = cnc_error_set(CNC_EINVAL, "%s: a weights-only checkpoint (%s, no Adam moments) "
                               "cannot be resumed; resume from the float32 checkpoint train wrote",
                               out, info.fp16 ? "float16" : "float32");
            goto done;
        }
    } else {
        model_config_t mc;
        model_config_default(&mc);
        mc.enc.res = (int)grid;
        mc.hidden = (int)hidden;
        mc.head_width = (int)width;
        if (lr > 0)
            mc.lr = lr;
        if (!(m = model_new(&mc, (uint64_t)seed))) {
            rc = CNC_ENOMEM;
            goto done;
        }
    }
    if (rank == 0 && curve_path) {
        cnc_tmp_path(curve_tmp, sizeof curve_tmp, curve_path);
        if (!(curve = fopen(curve_tmp, "w"))) {
            rc = cnc_error_set(CNC_EIO, "%s: cannot create", curve_path);
            goto done;
        }
    }
    struct sigaction sa, old;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigaction(SIGINT, &sa, &old);
    if (!quiet)
        fprintf(stderr, "cncnet train: %d parts, %zu parameters, starting at iteration %ld; %d "
                        "process%s (%s), batch %ld per process; warm start %s; clip %g\n",
                nf, model_num_params(m), model_iterations(m), dist_size(d),
                dist_size(d) == 1 ? "" : "es", dist_library(), batch, warm ? "rough" : "none",
                clip);
    double last = -1e9;
    pretrain_opts_t po = {.files = files, .n_files = nf, .mm_per_unit = ro.mm_per_unit,
                          .out = out, .iters = iters, .seconds = seconds, .every = every,
                          .seed = (uint64_t)seed, .batch = (int)batch, .clip = clip,
                          .warm = warm, .rough_cells = (int)rough_cells,
                          .rough_ops = (int)rough_ops, .curve = curve, .stop = &stop_flag,
                          .progress = quiet ? NULL : on_progress, .note = quiet ? NULL : on_note,
                          .ctx = &last};
    pretrain_progress_t pr;
    rc = pretrain_run(m, d, &po, &pr);
    sigaction(SIGINT, &old, NULL);
    if (curve) {
        int crc = fclose(curve);
        curve = NULL;
        if ((rc == 0 || rc == CNC_EINTR) && crc == 0) {
            int r2 = cnc_rename_commit(curve_tmp, curve_path);
            if (r2 < 0)
                rc = r2;
        } else {
            remove(curve_tmp);
        }
    }
    if ((rc == 0 || rc == CNC_EINTR) && !quiet)
        printf("%s: %ld iterations (%ld in this run), checkpoint %s\n", dir, model_iterations(m),
               pr.done, out);
    if ((rc == 0 || rc == CNC_EINTR) && fp16_path && rank == 0)
        export_status = export_fp16(NULL, fp16_path, m, quiet);
done:
    if (curve) {
        fclose(curve);
        remove(curve_tmp);
    }
    for (int i = 0; i < nf; i++)
        free(files[i]);
    free(files);
    model_free(m);
    dist_free(d);
    if (rc == CNC_EINTR)
        return 130;
    return rc < 0 ? cli_fail("train", rc) : export_status;
}
