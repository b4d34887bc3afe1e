/* cli.h — the subcommands of the cncnet binary and their shared helpers.
 * Each cmd_* takes the arguments after the subcommand name (argv[0] is the subcommand) and
 * returns the process exit status (README "Exit status"). */
#ifndef CLI_H
#define CLI_H

#include <stddef.h>
#include <stdint.h>
#include "modbus/stream.h"

int cmd_info(int argc, char **argv);
int cmd_gen(int argc, char **argv);
int cmd_eval(int argc, char **argv);
int cmd_carve(int argc, char **argv);
int cmd_plan(int argc, char **argv);
int cmd_train(int argc, char **argv);
int cmd_voxel(int argc, char **argv);
int cmd_post(int argc, char **argv);
int cmd_sim(int argc, char **argv);
int cmd_controller(int argc, char **argv);
int cmd_stream(int argc, char **argv);
int cmd_render(int argc, char **argv);

/* The post folders (--post-dir, $CNCNET_POSTS, ./posts, posts/ beside the binary), ':'-separated
 * (post_find_in_dirs, post.h, finds a file among them). Shared by post and plan. */
void cli_post_dirs(char *out, size_t n, const char *given);

/* The upload's output, shared by `stream` and `plan --stream`: the CRC-32 line on stdout before
 * the upload, the progress on stderr (a live line on a terminal, a line per state change
 * otherwise), and the outcome; cli_stream_finish returns stream's exit status. */
typedef struct {
    int tty, quiet, last_state; /* last_state: -1 before the first report */
    uint32_t last_line;
    double t_last;
} cli_stream_ctx_t;
void cli_stream_begin(const char *path, uint32_t crc32, size_t n);
void cli_stream_progress(void *ctx, const stream_progress_t *p); /* ctx: cli_stream_ctx_t* */
int cli_stream_finish(const stream_opts_t *o, const cli_stream_ctx_t *px, int rc,
                      const stream_result_t *r);

/* Print "cncnet CMD: <last error>" to stderr and return the exit status for rc. */
int cli_fail(const char *cmd, int rc);
/* Print "cncnet CMD: <message>" and a pointer to --help; return 2 (usage error). */
int cli_usage(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* True if argv[i] is "-h" or "--help". */
int cli_is_help(const char *arg);
/* "X,Y,Z" in mm, every value finite (sim --stock/--origin, render --stock/--origin); CNC_EINVAL
 * naming `what`. */
int cli_parse_vec3(const char *s, const char *what, double v[3]);
/* Fetch the value of option argv[*i] (advancing *i); NULL (after printing a usage error)
 * if it is missing. */
const char *cli_value(const char *cmd, int argc, char **argv, int *i);

#endif
