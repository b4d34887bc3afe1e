/* main.c — the cncnet binary: dispatch to subcommands (cli.h). Only main() exits. */
#include "cli.h"
#include "render/render.h"
#include "util/cnc_error.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* The version, in this one place. A build may override it (make CFLAGS+=-DCNCNET_VERSION=...,
 * e.g. from `git describe`). */
#ifndef CNCNET_VERSION
#define CNCNET_VERSION "0.11.0"
#endif

typedef struct {
    const char *name;
    int (*fn)(int argc, char **argv);
    const char *summary;
} command_t;

static const command_t commands[] = {
    {"gen", cmd_gen, "generate a procedural CAD-like part"},
    {"info", cmd_info, "report a mesh's counts, bounding box, defects and components"},
    {"voxel", cmd_voxel, "voxelise a mesh (inside/outside at cell centres)"},
    {"plan", cmd_plan, "learn the operations that carve a part (CNC-Net training on that part)"},
    {"train", cmd_train, "pretrain one model over a corpus of parts"},
    {"carve", cmd_carve, "apply a plan to its stock and write the machined part"},
    {"post", cmd_post, "post-process a plan into G-code for a controller (3+2 five-axis)"},
    {"sim", cmd_sim, "dry-run a G-code program: what it cuts, hits and how long it takes"},
    {"controller", cmd_controller, "a Modbus TCP/RTU CNC controller simulator (docs/modbus.md)"},
    {"stream", cmd_stream, "upload a program to a Modbus controller exactly once, start, follow"},
    {"eval", cmd_eval, "compare a result mesh with a target (IoU, F1, CD, NC)"},
    {"render", cmd_render, "draw a mesh, a plan or a program's toolpaths as a PNG picture"},
};
#define N_COMMANDS (sizeof commands / sizeof commands[0])

int cli_fail(const char *cmd, int rc)
{
    fprintf(stderr, "cncnet %s: %s\n", cmd, cnc_last_error()[0] ? cnc_last_error() : cnc_strerror(rc));
    return cnc_exit_status(rc);
}

int cli_parse_vec3(const char *s, const char *what, double v[3])
{
    char extra;
    if (sscanf(s, "%lf,%lf,%lf%c", &v[0], &v[1], &v[2], &extra) != 3 || !isfinite(v[0]) ||
        !isfinite(v[1]) || !isfinite(v[2]))
        return cnc_error_set(CNC_EINVAL, "%s must be X,Y,Z in mm, got '%s'", what, s);
    return 0;
}

int cli_usage(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "cncnet %s: ", cmd);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, " (see 'cncnet %s --help')\n", cmd);
    return 2;
}

int cli_is_help(const char *arg)
{
    return strcmp(arg, "-h") == 0 || strcmp(arg, "--help") == 0;
}

const char *cli_value(const char *cmd, int argc, char **argv, int *i)
{
    if (*i + 1 >= argc) {
        cli_usage(cmd, "option %s needs a value", argv[*i]);
        return NULL;
    }
    return argv[++*i];
}

static void usage(FILE *f)
{
    fprintf(f, "usage: cncnet COMMAND [ARGS...]\n\n"
               "Learns the CNC operations (milling, drilling, workpiece rotations) that carve a part out\n"
               "of its bounding-box stock (CNC-Net).\n\ncommands:\n");
    for (size_t i = 0; i < N_COMMANDS; i++)
        fprintf(f, "  %-10s %s\n", commands[i].name, commands[i].summary);
    fprintf(f, "\n'cncnet COMMAND --help' describes each command; 'cncnet --version' prints the\n"
               "version.\n"
               "exit status: 0 success, 1 a finding, 2 bad input or usage, 3 runtime failure,\n"
               "130 interrupted.\n");
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    if (cli_is_help(argv[1]) || strcmp(argv[1], "help") == 0) {
        usage(stdout);
        return 0;
    }
    if (strcmp(argv[1], "--version") == 0 || strcmp(argv[1], "version") == 0) {
        printf("cncnet %s\n", CNCNET_VERSION);
        return 0;
    }
    for (size_t i = 0; i < N_COMMANDS; i++)
        if (strcmp(argv[1], commands[i].name) == 0) {
            int status = commands[i].fn(argc - 1, argv + 1);
            render_release(); /* the GL context and fonts, if a picture was drawn */
            return status;
        }
    fprintf(stderr, "cncnet: unknown command '%s' (see 'cncnet --help')\n", argv[1]);
    return 2;
}
