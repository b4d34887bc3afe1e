/* cnc_text.h — line-oriented text files (post dialects, machine and tool files): read, split, parse
 * (cnc_text_*). Internal to the library: not part of the command line's contract. */
#ifndef CNC_TEXT_H
#define CNC_TEXT_H

#include <stddef.h>

/* Read a whole text file (NUL-terminated, owned by the caller); CNC_ENOENT/CNC_EIO naming it. */
int cnc_text_read(const char *path, char **out);

/* Iterate over lines: copies the next line (without '\n', '#' comment and trailing blanks
 * removed) into buf and advances *pos; returns 0 at the end of text, else 1. A line longer than
 * n-1 characters is cut (the caller reports it by its length). */
int cnc_text_next_line(const char **pos, char *buf, size_t n);

/* Split buf in place into at most max whitespace-separated tokens; returns the count. */
int cnc_text_split(char *buf, char **tok, int max);

/* Parse a finite double / an int token, 0 on success. */
int cnc_text_num(const char *s, double *out);
int cnc_text_int(const char *s, long *out);

#endif
