/* error.c — the stored error message (cnc_error.h). */
#include "util/cnc_error.h"

#include <stdarg.h>
#include <stdio.h>

static _Thread_local char last_msg[1024];

int cnc_error_set(int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_msg, sizeof last_msg, fmt, ap);
    va_end(ap);
    return code;
}

const char *cnc_last_error(void)
{
    return last_msg;
}

const char *cnc_strerror(int code)
{
    switch (code) {
    case CNC_OK: return "success";
    case CNC_EINVAL: return "bad input";
    case CNC_EFORMAT: return "bad file content";
    case CNC_ENOENT: return "no such file";
    case CNC_EIO: return "I/O error";
    case CNC_ENOMEM: return "out of memory";
    case CNC_EINTERNAL: return "internal error";
    case CNC_EINTR: return "interrupted";
    default: return "unknown error";
    }
}

int cnc_exit_status(int code)
{
    switch (code) {
    case CNC_OK: return 0;
    case CNC_EINVAL:
    case CNC_EFORMAT:
    case CNC_ENOENT: return 2;
    case CNC_EINTR: return 130;
    default: return 3;
    }
}
