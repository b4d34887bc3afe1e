/* post_internal.h — helpers shared by the post-processor's line-oriented file readers
 * (tool library, machine file, post file). Not public. */
#ifndef POST_INTERNAL_H
#define POST_INTERNAL_H

#include <stddef.h>

/* Read a whole text file (NUL-terminated, owned by the caller); CNC_ENOENT/CNC_EIO naming it. */
int postio_read_text(const char *path, char **out);

/* Iterate over lines: copies the next line (without '\n', '#' comment and trailing blanks
 * removed) into buf and advances *pos; returns 0 at the end of text, else 1. A line longer than
 * n-1 characters is cut (the caller reports it by its length). */
int postio_next_line(const char **pos, char *buf, size_t n);

/* Split buf in place into at most max whitespace-separated tokens; returns the count. */
int postio_split(char *buf, char **tok, int max);

/* Parse a finite double / an int token, 0 on success. */
int postio_num(const char *s, double *out);
int postio_int(const char *s, long *out);

#endif
