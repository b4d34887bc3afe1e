/* cnc_error.h — error codes and the stored error message.
 *
 * Library functions return 0 (or a count) on success and a negative CNC_E* code on failure, after
 * recording a one-line message with cnc_error_set(). Only main() turns a code into an exit status
 * (cnc_exit_status) and prints cnc_last_error(). The message is thread-local, so OpenMP workers
 * cannot clobber the caller's message.
 */
#ifndef CNC_ERROR_H
#define CNC_ERROR_H

enum {
    CNC_OK = 0,
    CNC_EINVAL = -1,    /* bad argument, option or value (user error, exit 2) */
    CNC_EFORMAT = -2,   /* bad file content: truncated, NaN, wrong version (user error, exit 2) */
    CNC_ENOENT = -3,    /* missing file or a directory where a file was expected (exit 2) */
    CNC_EIO = -4,       /* read/write failure at run time (exit 3) */
    CNC_ENOMEM = -5,    /* allocation failed or a size would overflow (exit 3) */
    CNC_EINTERNAL = -6, /* a broken invariant: a bug (exit 3) */
    CNC_EINTR = -7,     /* interrupted by a signal (exit 130) */
};

/* Record a printf-style message for `code` and return `code`, so callers can write
 * `return cnc_error_set(CNC_EINVAL, "bad radius %g", r);`. */
int cnc_error_set(int code, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* The message recorded last on this thread ("" if none). Valid until the next cnc_error_set. */
const char *cnc_last_error(void);

/* A short generic text for a code ("bad input", "I/O error", ...). */
const char *cnc_strerror(int code);

/* The process exit status for a failure code: 2 for user errors, 3 for runtime failures,
 * 130 for an interrupt (README "Exit status"). */
int cnc_exit_status(int code);

/* Propagate helpers in LinuxCNC's CHKS/CHP spirit. */
#define CNC_CHECK(cond, code, ...)                                                               \
    do {                                                                                         \
        if (!(cond))                                                                             \
            return cnc_error_set((code), __VA_ARGS__);                                           \
    } while (0)
#define CNC_TRY(call)                                                                            \
    do {                                                                                         \
        int cnc_try_rc_ = (call);                                                                \
        if (cnc_try_rc_ < 0)                                                                     \
            return cnc_try_rc_;                                                                  \
    } while (0)

#endif
