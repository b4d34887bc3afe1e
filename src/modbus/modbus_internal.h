/* modbus_internal.h — pieces shared inside src/modbus: the run-time stepper the controller
 * uses to "execute" a loaded program when the dry-run simulator is not linked in. */
#ifndef MODBUS_INTERNAL_H
#define MODBUS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

enum { RUN_ACTIVE = 0, RUN_PAUSED = 1, RUN_DONE = 2, RUN_ERROR = 3 };

/* A line-by-line stepper with a simple timing model: each line takes its path length at its
 * feed (G1/G2/G3: F in mm/min; arcs by their chord), G0 at the rapid rate, A/B at the rotary rate
 * (a move takes the longer of the two), G4 P seconds. M0/M1 pause, M2/M30 end the program. */
typedef struct {
    const uint8_t *prog;
    size_t n, off;          /* program and the offset of the next line */
    uint32_t line;          /* current line, 1-based (0 before the first) */
    double pos[5], from[5], to[5];
    double t, T;            /* time spent in the current line and its duration, seconds */
    int motion, inch, incr;
    double feed, rapid, rotary;
    int status;             /* RUN_* */
    char err[160];
} runner_t;

void runner_init(runner_t *r, const uint8_t *prog, size_t n, double rapid_mm_min,
                 double rotary_deg_min);
/* Advance the machine clock by dt seconds; returns the status (RUN_*). */
int runner_advance(runner_t *r, double dt);

#endif
