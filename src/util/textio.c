/* textio.c — line-oriented text file helpers (util/cnc_text.h) for the dialect, machine and tool files. */
#include "util/cnc_text.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int cnc_text_read(const char *path, char **out)
{
    return cnc_file_read(path, 0, out, NULL);
}

int cnc_text_next_line(const char **pos, char *buf, size_t n)
{
    const char *s = *pos;
    if (!*s)
        return 0;
    size_t k = 0;
    int in_comment = 0;
    for (; *s && *s != '\n'; s++) {
        if (*s == '#')
            in_comment = 1;
        if (!in_comment && *s != '\r' && k + 1 < n)
            buf[k++] = *s;
    }
    if (*s == '\n')
        s++;
    while (k > 0 && isspace((unsigned char)buf[k - 1]))
        k--;
    buf[k] = 0;
    *pos = s;
    return 1;
}

int cnc_text_split(char *buf, char **tok, int max)
{
    int n = 0;
    char *s = buf;
    while (*s && n < max) {
        while (*s && isspace((unsigned char)*s))
            s++;
        if (!*s)
            break;
        tok[n++] = s;
        while (*s && !isspace((unsigned char)*s))
            s++;
        if (*s)
            *s++ = 0;
    }
    return n;
}

int cnc_text_num(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end || errno == ERANGE || !isfinite(v))
        return -1;
    *out = v;
    return 0;
}

int cnc_text_int(const char *s, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end || errno == ERANGE)
        return -1;
    *out = v;
    return 0;
}
