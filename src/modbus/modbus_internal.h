/* modbus_internal.h — pieces shared inside src/modbus: the run-time stepper that replays the
 * dry-run simulator's timeline (sim.h sim_result_t.move_end_s) in real time for the controller. */
#ifndef MODBUS_INTERNAL_H
#define MODBUS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include "sim/gcode.h"

enum { RUN_ACTIVE = 0, RUN_PAUSED = 1, RUN_DONE = 2, RUN_ERROR = 3 };

/* Steps through the interpreted program (gc_prog_t) on the simulator's clock: move i ends at
 * t_end[i] seconds; straight moves are interpolated linearly in X Y Z A B, arcs along the arc.
 * M0/M1 pause after their line, M2/M30 (GC_END) end the run. A run may be told to fail at the
 * start of the first move of stop_line (an error-level finding of the simulator: the machine
 * runs up to the line that crashes, and stops there in ERROR); stop_line 0 with stop_err set
 * fails at the end of the program (findings of the whole program, e.g. no M2). */
typedef struct {
    const gc_prog_t *prog;
    const double *t_end;
    int mi;                 /* the move being run (prog->n: past the end) */
    double clock;           /* seconds since START on the program's clock */
    uint32_t line;          /* current line, 1-based (0 before the first) */
    double pos[5], from[5]; /* position now and at the start of move mi */
    int stop_line, stop_err;/* fail at this line (see above) */
    int status;             /* RUN_* */
    char err[256];
} runner_t;

/* home: the position before the first move (the simulator's: X0 Y0, Z at the travel's top). */
void runner_init(runner_t *r, const gc_prog_t *prog, const double *t_end, const double home[5]);
/* Advance the machine clock by dt seconds; returns the status (RUN_*). */
int runner_advance(runner_t *r, double dt);

#endif
