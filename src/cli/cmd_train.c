/* cmd_train.c — `cncnet train CORPUS_DIR -o model.ckpt`: pretrain one model over a corpus of
 * meshes (CNC-Net §4.3), with periodic atomic checkpoints and --resume. */
#include "cli.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "mesh/mesh.h"
#include "train/model.h"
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
    "                    [--width N] [--quiet]\n\n"
    "Pretrains one model over every mesh (.stl .obj .off .ply) in CORPUS_DIR, one part per\n"
    "iteration in a seeded shuffled order, with the same self-supervised losses as 'plan'.\n"
    "The checkpoint (docs/checkpoint.md) holds the weights and Adam's state; it is written\n"
    "atomically every --every iterations, at the end, and on SIGINT.\n\n"
    "options:\n"
    "  -o FILE      the checkpoint to write\n"
    "  --resume     continue from FILE (weights, Adam state, iteration count)\n"
    "  --iters N    iterations to run in this call (default 1000)\n"
    "  --time S     stop after S seconds instead (whichever comes first)\n"
    "  --every N    checkpoint every N iterations (default 100)\n"
    "  --seed N     initial weights and part order (default 1)\n"
    "  --units U    the corpus' units: mm (default), cm, m, in\n"
    "  --grid N     training grid / encoder input N^3, a multiple of 16 (default 64)\n"
    "  --hidden N   LSTM hidden size (default 256)\n"
    "  --width N    decoder width (default 256)\n"
    "               (architecture options apply to a new model; --resume keeps the file's)\n"
    "  --quiet      no progress lines\n"
    "exit status: 0 done, 2 bad corpus or option, 3 I/O failure, 130 interrupted (saved).\n";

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

int cmd_train(int argc, char **argv)
{
    const char *dir = NULL, *out = NULL;
    long iters = 1000, every = 100, seed = 1, grid = 64, hidden = 256, width = 256;
    double seconds = 0;
    int resume = 0, quiet = 0;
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
        } else if (!strcmp(a, "--iters")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--iters", 1, 100000000, &iters);
        } else if (!strcmp(a, "--every")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--every", 1, 100000000, &every);
        } else if (!strcmp(a, "--seed")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_int(v, "--seed", 0, 2147483647, &seed);
        } else if (!strcmp(a, "--time")) {
            if (!(v = cli_value("train", argc, argv, &i)))
                return 2;
            rc = cnc_parse_double(v, "--time", &seconds);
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
    if (!dir)
        return cli_usage("train", "missing CORPUS_DIR");
    if (!out)
        return cli_usage("train", "missing -o MODEL.ckpt");
    DIR *d = opendir(dir);
    if (!d) {
        cnc_error_set(CNC_ENOENT, "%s: cannot open the corpus directory", dir);
        return cli_fail("train", CNC_ENOENT);
    }
    char **files = NULL;
    int nf = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.' || !is_mesh(e->d_name))
            continue;
        char **nfiles = realloc(files, (size_t)(nf + 1) * sizeof *files);
        size_t len = strlen(dir) + strlen(e->d_name) + 2;
        if (!nfiles || !(nfiles[nf] = malloc(len))) {
            closedir(d);
            return cli_fail("train", CNC_ENOMEM);
        }
        files = nfiles;
        snprintf(files[nf++], len, "%s/%s", dir, e->d_name);
    }
    closedir(d);
    int rc = 0;
    model_t *m = NULL;
    if (nf == 0) {
        rc = cnc_error_set(CNC_EINVAL, "%s: no meshes (.stl .obj .off .ply) in the corpus", dir);
        goto done;
    }
    qsort(files, (size_t)nf, sizeof *files, cmp_str); /* readdir order is not reproducible */
    if (resume) {
        if ((rc = model_load(out, &m)) < 0)
            goto done;
    } else {
        model_config_t mc;
        model_config_default(&mc);
        mc.enc.res = (int)grid;
        mc.hidden = (int)hidden;
        mc.head_width = (int)width;
        if (!(m = model_new(&mc, (uint64_t)seed))) {
            rc = CNC_ENOMEM;
            goto done;
        }
    }
    cnc_rng_t rng;
    cnc_rng_seed(&rng, (uint64_t)seed ^ (uint64_t)model_iterations(m) * 0x9e3779b97f4a7c15ULL);
    struct sigaction sa, old;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigaction(SIGINT, &sa, &old);
    double t0 = cnc_now(), last = -1e9, loss_avg = 0, iou_avg = 0;
    long done_here = 0;
    if (!quiet)
        fprintf(stderr, "cncnet train: %d parts, %zu parameters, starting at iteration %ld\n", nf,
                model_num_params(m), model_iterations(m));
    while (done_here < iters && !(seconds > 0 && cnc_now() - t0 >= seconds) && !stop_flag) {
        const char *f = files[cnc_rng_int(&rng, 0, nf - 1)];
        mesh_t part = {0};
        norm_t nm;
        if ((rc = mesh_read(f, &ro, &part, NULL)) < 0 || (rc = norm_from_mesh(&part, &nm)) < 0) {
            mesh_free(&part);
            break;
        }
        norm_mesh_to_unit(&nm, &part);
        model_target_t *t = model_target_new(m, &part, nm.half);
        mesh_free(&part);
        if (!t) {
            rc = CNC_ENOMEM;
            break;
        }
        model_stats_t st;
        rc = model_forward_backward(m, t, &rng, 0, &st);
        model_target_free(t);
        if (rc < 0)
            break;
        model_update(m);
        done_here++;
        loss_avg += st.loss;
        iou_avg += st.iou;
        if (done_here % every == 0 && (rc = model_save(m, out, 1)) < 0)
            break;
        double now = cnc_now() - t0;
        if (!quiet && now - last >= 10) {
            fprintf(stderr, "iter %ld  mean loss %.4f  mean train iou %.3f  %.0fs\n",
                    model_iterations(m), loss_avg / done_here, iou_avg / done_here, now);
            last = now;
        }
    }
    sigaction(SIGINT, &old, NULL);
    if (rc == 0)
        rc = model_save(m, out, 1);
    if (rc == 0 && !quiet)
        printf("%s: %ld iterations (%ld in this run), checkpoint %s\n", dir, model_iterations(m),
               done_here, out);
    if (rc == 0 && stop_flag)
        rc = CNC_EINTR;
done:
    for (int i = 0; i < nf; i++)
        free(files[i]);
    free(files);
    model_free(m);
    if (rc == CNC_EINTR)
        return 130;
    return rc < 0 ? cli_fail("train", rc) : 0;
}
