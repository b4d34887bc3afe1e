/* report.c — the self-contained HTML report (render.h): the report's figures, the pictures as
 * base64 data URIs (RFC 2397, RFC 4648 §4), the set-up sheet and the tool table; no script, no
 * network. */
#include "render/render.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define REPORT_MAX_FILE (64LL << 20)

static void esc(FILE *f, const char *s, size_t n)
{
    for (size_t i = 0; i < n && s[i]; i++) {
        char c = s[i];
        if (c == '<')
            fputs("&lt;", f);
        else if (c == '>')
            fputs("&gt;", f);
        else if (c == '&')
            fputs("&amp;", f);
        else if (c == '"')
            fputs("&quot;", f);
        else
            fputc(c, f);
    }
}

static void esc_s(FILE *f, const char *s)
{
    esc(f, s, strlen(s));
}

static void base64(FILE *f, const unsigned char *d, size_t n)
{
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    for (size_t i = 0; i < n; i += 3) {
        unsigned v = (unsigned)d[i] << 16;
        if (i + 1 < n)
            v |= (unsigned)d[i + 1] << 8;
        if (i + 2 < n)
            v |= d[i + 2];
        fputc(tab[(v >> 18) & 63], f);
        fputc(tab[(v >> 12) & 63], f);
        fputc(i + 1 < n ? tab[(v >> 6) & 63] : '=', f);
        fputc(i + 2 < n ? tab[v & 63] : '=', f);
    }
}

/* Inline markdown: **bold** and `code`, the rest escaped. */
static void md_inline(FILE *f, const char *s, size_t n)
{
    size_t i = 0;
    while (i < n) {
        if (s[i] == '*' && i + 1 < n && s[i + 1] == '*') {
            const char *e = strstr(s + i + 2, "**");
            if (e && (size_t)(e - s) < n) {
                fputs("<b>", f);
                esc(f, s + i + 2, (size_t)(e - s) - i - 2);
                fputs("</b>", f);
                i = (size_t)(e - s) + 2;
                continue;
            }
        }
        if (s[i] == '`') {
            const char *e = memchr(s + i + 1, '`', n - i - 1);
            if (e) {
                fputs("<code>", f);
                esc(f, s + i + 1, (size_t)(e - s) - i - 1);
                fputs("</code>", f);
                i = (size_t)(e - s) + 1;
                continue;
            }
        }
        esc(f, s + i, 1);
        i++;
    }
}

/* The subset of markdown our set-up sheet uses: headings, tables, bullets, paragraphs. */
static void md_block(FILE *f, const char *text)
{
    int in_table = 0, in_list = 0, row = 0;
    for (const char *p = text; *p;) {
        const char *e = strchr(p, '\n');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        int is_row = n > 0 && p[0] == '|', is_item = n > 1 && p[0] == '-' && p[1] == ' ';
        if (in_table && !is_row)
            fputs("</table>\n", f), in_table = 0;
        if (in_list && !is_item)
            fputs("</ul>\n", f), in_list = 0;
        if (is_row) {
            if (!in_table)
                fputs("<table>\n", f), in_table = 1, row = 0;
            if (strspn(p, "|-: ") >= n) { /* the header's rule */
                p = e ? e + 1 : p + n;
                continue;
            }
            fputs("<tr>", f);
            const char *c = p + 1;
            while (c < p + n) {
                const char *d = memchr(c, '|', (size_t)(p + n - c));
                if (!d)
                    break;
                fputs(row == 0 ? "<th>" : "<td>", f);
                md_inline(f, c, (size_t)(d - c));
                fputs(row == 0 ? "</th>" : "</td>", f);
                c = d + 1;
            }
            fputs("</tr>\n", f);
            row++;
        } else if (is_item) {
            if (!in_list)
                fputs("<ul>\n", f), in_list = 1;
            fputs("<li>", f);
            md_inline(f, p + 2, n - 2);
            fputs("</li>\n", f);
        } else if (n > 0 && p[0] == '#') {
            int lv = (int)strspn(p, "#");
            lv = lv > 4 ? 4 : lv;
            fprintf(f, "<h%d>", lv + 1);
            md_inline(f, p + lv + (p[lv] == ' '), n - (size_t)lv - (p[lv] == ' '));
            fprintf(f, "</h%d>\n", lv + 1);
        } else if (n > 0) {
            fputs("<p>", f);
            md_inline(f, p, n);
            fputs("</p>\n", f);
        }
        p = e ? e + 1 : p + n;
    }
    if (in_table)
        fputs("</table>\n", f);
    if (in_list)
        fputs("</ul>\n", f);
}

static void figure(FILE *f, const char *label, const char *fmt, double v)
{
    fprintf(f, "<tr><th>");
    esc_s(f, label);
    fprintf(f, "</th><td>");
    fprintf(f, fmt, v);
    fprintf(f, "</td></tr>\n");
}

/* The report's figures: the metrics first, then every other top-level number or string and
 * the stages' times. */
static void report_figures(FILE *f, const cJSON *o)
{
    static const struct {
        const char *key, *label, *fmt;
    } known[] = {{"iou", "IoU", "%.4f"},           {"f1", "F1", "%.4f"},
                 {"cd", "Chamfer distance", "%.4f"}, {"nc", "normal consistency", "%.4f"},
                 {"ops", "operations", "%.0f"},     {"iters", "training iterations", "%.0f"},
                 {"seconds", "run time, s", "%.1f"}, {"train_iou", "training IoU", "%.4f"}};
    fputs("<table class=\"fig\">\n", f);
    const cJSON *part = cJSON_GetObjectItemCaseSensitive(o, "part");
    if (cJSON_IsString(part)) {
        fputs("<tr><th>part</th><td>", f);
        esc_s(f, part->valuestring);
        fputs("</td></tr>\n", f);
    }
    for (size_t k = 0; k < sizeof known / sizeof known[0]; k++) {
        const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, known[k].key);
        if (cJSON_IsNumber(v))
            figure(f, known[k].label, known[k].fmt, v->valuedouble);
    }
    for (const cJSON *it = o->child; it; it = it->next) {
        int skip = strcmp(it->string, "part") == 0 || strcmp(it->string, "time") == 0;
        for (size_t k = 0; k < sizeof known / sizeof known[0]; k++)
            skip |= strcmp(it->string, known[k].key) == 0;
        if (skip)
            continue;
        fputs("<tr><th>", f);
        esc_s(f, it->string);
        fputs("</th><td>", f);
        char *s = cJSON_PrintUnformatted(it);
        if (s)
            esc_s(f, s);
        free(s);
        fputs("</td></tr>\n", f);
    }
    fputs("</table>\n", f);
    const cJSON *tm = cJSON_GetObjectItemCaseSensitive(o, "time");
    const cJSON *st = tm ? cJSON_GetObjectItemCaseSensitive(tm, "stages") : NULL;
    if (cJSON_IsArray(st)) {
        fputs("<h3>time by stage</h3>\n<table><tr><th>stage</th><th>wall s</th><th>CPU s</th>"
              "</tr>\n", f);
        for (const cJSON *e = st->child; e; e = e->next) {
            const cJSON *n = cJSON_GetObjectItemCaseSensitive(e, "stage");
            const cJSON *w = cJSON_GetObjectItemCaseSensitive(e, "wall_s");
            const cJSON *c = cJSON_GetObjectItemCaseSensitive(e, "cpu_s");
            if (!cJSON_IsString(n) || !cJSON_IsNumber(w) || !cJSON_IsNumber(c))
                continue;
            fputs("<tr><td>", f);
            esc_s(f, n->valuestring);
            fprintf(f, "</td><td>%.2f</td><td>%.2f</td></tr>\n", w->valuedouble, c->valuedouble);
        }
        fputs("</table>\n", f);
    }
}

int render_report_html(const char *path, const render_report_t *rep)
{
    cnc_afile_t f;
    char *text = NULL;
    size_t len = 0;
    int rc = 0;
    CNC_TRY(cnc_afile_open(&f, path, "w"));
    FILE *o = f.fp;
    const char *title = rep->title ? rep->title : "cncnet report";
    fputs("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>", o);
    esc_s(o, title);
    fputs("</title>\n<style>\n"
          "body{font-family:'DejaVu Sans',sans-serif;margin:2em auto;max-width:1400px;"
          "color:#1e1e22;background:#f6f6f3}\n"
          "img{max-width:100%;border:1px solid #d6d6d2;background:#fff}\n"
          "table{border-collapse:collapse;margin:.5em 0}\n"
          "th,td{border:1px solid #d6d6d2;padding:.25em .6em;text-align:left;font-size:90%}\n"
          "th{background:#ecece8}\n table.fig td{font-family:'DejaVu Sans Mono',monospace}\n"
          "pre{background:#fff;border:1px solid #d6d6d2;padding:.6em;overflow-x:auto}\n"
          "figure{margin:1em 0}\nfigcaption{color:#555;margin:.3em 0}\n"
          "</style></head><body>\n<h1>", o);
    esc_s(o, title);
    fputs("</h1>\n", o);
    if (rep->report_json && cnc_file_read(rep->report_json, REPORT_MAX_FILE, &text, &len) == 0) {
        cJSON *j = cJSON_ParseWithLength(text, len);
        if (!j || !cJSON_IsObject(j)) {
            cJSON_Delete(j);
            rc = cnc_error_set(CNC_EFORMAT, "%s: not a JSON object", rep->report_json);
            goto done;
        }
        fputs("<h2>figures</h2>\n", o);
        report_figures(o, j);
        cJSON_Delete(j);
        free(text);
        text = NULL;
    }
    for (int i = 0; i < rep->n_png && i < 8; i++) {
        if (!rep->png[i])
            continue;
        if ((rc = cnc_file_read(rep->png[i], REPORT_MAX_FILE, &text, &len)) < 0)
            goto done;
        if (len < 8 || memcmp(text, "\x89PNG\r\n\x1a\n", 8) != 0) {
            rc = cnc_error_set(CNC_EFORMAT, "%s: not a PNG file", rep->png[i]);
            goto done;
        }
        fputs("<figure><img alt=\"", o);
        esc_s(o, rep->caption[i] ? rep->caption[i] : rep->png[i]);
        fputs("\" src=\"data:image/png;base64,", o);
        base64(o, (const unsigned char *)text, len);
        fputs("\">\n<figcaption>", o);
        esc_s(o, rep->caption[i] ? rep->caption[i] : rep->png[i]);
        fputs("</figcaption></figure>\n", o);
        free(text);
        text = NULL;
    }
    if (rep->setup_md && cnc_file_read(rep->setup_md, REPORT_MAX_FILE, &text, &len) == 0) {
        fputs("<h2>set-up sheet</h2>\n", o);
        md_block(o, text);
        free(text);
        text = NULL;
    }
    if (rep->tool_table && cnc_file_read(rep->tool_table, REPORT_MAX_FILE, &text, &len) == 0) {
        fputs("<h2>tool table</h2>\n<pre>", o);
        esc(o, text, len);
        fputs("</pre>\n", o);
        free(text);
        text = NULL;
    }
    fputs("</body></html>\n", o);
done:
    free(text);
    if (rc < 0) {
        cnc_afile_abort(&f);
        return rc;
    }
    return cnc_afile_commit(&f);
}
