/* runner.c — the controller's stand-in for the dry-run simulator: steps through a program
 * line by line with a timing model (modbus_internal.h), publishing the line and position. It
 * reads only what timing needs (motion mode, axis words, F, G4 P, units, G90/G91, M0/M1/M2/M30);
 * full interpretation and checks are the simulator's job (issue 5). */
#include "modbus_internal.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void runner_init(runner_t *r, const uint8_t *prog, size_t n, double rapid, double rotary)
{
    memset(r, 0, sizeof *r);
    r->prog = prog;
    r->n = n;
    r->rapid = rapid > 0 ? rapid : 5000;
    r->rotary = rotary > 0 ? rotary : 3600;
    r->T = -1; /* no line loaded */
}

/* Parse one line (NUL-terminated copy) and set up its move. Returns 0, or RUN_* for lines that
 * end or pause the program, or -1 on a malformed word (r->err says which). */
static int runner_line(runner_t *r, char *s)
{
    double target[5];
    int has[5] = {0}, motion = r->motion, mcode = -1, g4 = 0;
    double dwell = -1, pword = 0;
    memcpy(target, r->pos, sizeof target);
    for (char *p = s; *p;) {
        if (*p == '(') { /* comment to the closing parenthesis */
            char *q = strchr(p, ')');
            if (!q)
                break;
            p = q + 1;
            continue;
        }
        if (*p == ';')
            break;
        if (isspace((unsigned char)*p) || *p == '%') {
            p++;
            continue;
        }
        int L = toupper((unsigned char)*p++);
        if (L < 'A' || L > 'Z') {
            snprintf(r->err, sizeof r->err, "line %u: unexpected character '%c'", r->line, L);
            return -1;
        }
        while (*p == ' ')
            p++;
        char *e;
        double v = strtod(p, &e);
        if (e == p || !isfinite(v) || fabs(v) > 1e9) {
            snprintf(r->err, sizeof r->err, "line %u: word %c has no valid number", r->line, L);
            return -1;
        }
        p = e;
        const char *axes = "XYZAB";
        const char *ax = strchr(axes, L);
        if (ax) {
            int k = (int)(ax - axes);
            double scale = (k < 3 && r->inch) ? 25.4 : 1.0;
            target[k] = (r->incr ? r->pos[k] : 0) + v * scale;
            has[k] = 1;
        } else if (L == 'G') {
            int g = (int)lround(v * 10);
            if (g == 0 || g == 10 || g == 20 || g == 30)
                motion = g / 10;
            else if (g == 40)
                g4 = 1;
            else if (g == 200)
                r->inch = 1;
            else if (g == 210)
                r->inch = 0;
            else if (g == 900)
                r->incr = 0;
            else if (g == 910)
                r->incr = 1;
        } else if (L == 'F') {
            r->feed = v * (r->inch ? 25.4 : 1.0);
        } else if (L == 'P') {
            pword = v;
        } else if (L == 'M') {
            mcode = (int)v;
        }
    }
    if (g4)
        dwell = fmax(pword, 0);
    r->motion = motion;
    memcpy(r->from, r->pos, sizeof r->from);
    memcpy(r->to, target, sizeof r->to);
    double lin = sqrt((target[0] - r->pos[0]) * (target[0] - r->pos[0]) +
                      (target[1] - r->pos[1]) * (target[1] - r->pos[1]) +
                      (target[2] - r->pos[2]) * (target[2] - r->pos[2]));
    double rot = fmax(fabs(target[3] - r->pos[3]), fabs(target[4] - r->pos[4]));
    double T = 0;
    if (dwell >= 0) {
        T = dwell;
        memcpy(r->to, r->pos, sizeof r->to);
    } else if (has[0] || has[1] || has[2] || has[3] || has[4]) {
        if (motion == 0) {
            T = fmax(lin / r->rapid, rot / r->rotary) * 60.0;
        } else {
            if (r->feed <= 0 && lin + rot > 0) {
                snprintf(r->err, sizeof r->err, "line %u: feed move with F0", r->line);
                return -1;
            }
            /* arcs by their chord: a lower bound on the time, fine for progress reporting */
            T = fmax(lin / r->feed, rot / r->rotary) * 60.0;
        }
    }
    r->T = T;
    r->t = 0;
    if (mcode == 0 || mcode == 1)
        return RUN_PAUSED;
    if (mcode == 2 || mcode == 30)
        return RUN_DONE;
    return 0;
}

/* Load the next line; RUN_DONE at the end of the program. */
static int runner_next(runner_t *r)
{
    if (r->off >= r->n)
        return RUN_DONE;
    char buf[1024];
    size_t k = 0;
    while (r->off < r->n && r->prog[r->off] != '\n') {
        if (k + 1 < sizeof buf && r->prog[r->off] != '\r')
            buf[k++] = (char)r->prog[r->off];
        r->off++;
    }
    if (r->off < r->n)
        r->off++; /* the LF */
    buf[k] = 0;
    r->line++;
    return runner_line(r, buf);
}

int runner_advance(runner_t *r, double dt)
{
    if (r->status != RUN_ACTIVE)
        return r->status;
    double budget = dt;
    for (int guard = 0; guard < 100000; guard++) {
        if (r->T < 0) {
            int rc = runner_next(r);
            if (rc < 0)
                return r->status = RUN_ERROR;
            if (rc == RUN_DONE && r->T < 0)
                return r->status = RUN_DONE;
            if (rc == RUN_DONE || rc == RUN_PAUSED) {
                /* the M word ends the line: finish its move at once, then stop or pause */
                memcpy(r->pos, r->to, sizeof r->pos);
                r->T = -1;
                return r->status = rc;
            }
        }
        double left = r->T - r->t;
        if (left > budget) {
            r->t += budget;
            double f = r->T > 0 ? r->t / r->T : 1;
            for (int k = 0; k < 5; k++)
                r->pos[k] = r->from[k] + (r->to[k] - r->from[k]) * f;
            return RUN_ACTIVE;
        }
        budget -= left;
        memcpy(r->pos, r->to, sizeof r->pos);
        r->T = -1;
        if (r->off >= r->n)
            return r->status = RUN_DONE;
    }
    return RUN_ACTIVE; /* many zero-time lines: continue on the next tick */
}
