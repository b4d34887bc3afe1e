/* image.c — RGBA images: fill, 2D lines, FreeType text, PNG in and out (render.h). */
#include "render/render.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <ft2build.h>
#include FT_FREETYPE_H
#include <math.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int render_image_init(render_image_t *im, int w, int h, const uint8_t rgb[3])
{
    memset(im, 0, sizeof *im);
    CNC_CHECK(w >= 1 && h >= 1 && w <= RENDER_MAX_SIZE && h <= RENDER_MAX_SIZE, CNC_EINVAL,
              "picture size %dx%d: each side must be 1..%d pixels", w, h, RENDER_MAX_SIZE);
    im->px = malloc((size_t)w * (size_t)h * 4);
    if (!im->px)
        return cnc_error_set(CNC_ENOMEM, "picture %dx%d: out of memory", w, h);
    im->w = w;
    im->h = h;
    render_fill_rect(im, 0, 0, w, h, rgb);
    return 0;
}

void render_image_free(render_image_t *im)
{
    if (!im)
        return;
    free(im->px);
    memset(im, 0, sizeof *im);
}

void render_fill_rect(render_image_t *im, int x, int y, int w, int h, const uint8_t rgb[3])
{
    int x1 = x + w, y1 = y + h;
    if (x < 0)
        x = 0;
    if (y < 0)
        y = 0;
    if (x1 > im->w)
        x1 = im->w;
    if (y1 > im->h)
        y1 = im->h;
    for (int j = y; j < y1; j++)
        for (int i = x; i < x1; i++) {
            uint8_t *p = im->px + ((size_t)j * (size_t)im->w + (size_t)i) * 4;
            p[0] = rgb[0], p[1] = rgb[1], p[2] = rgb[2], p[3] = 255;
        }
}

/* Blend rgb over pixel (i, j) with coverage a in [0, 1]. */
static void blend(render_image_t *im, int i, int j, const uint8_t rgb[3], double a)
{
    if (i < 0 || j < 0 || i >= im->w || j >= im->h || a <= 0)
        return;
    if (a > 1)
        a = 1;
    uint8_t *p = im->px + ((size_t)j * (size_t)im->w + (size_t)i) * 4;
    for (int c = 0; c < 3; c++)
        p[c] = (uint8_t)lrint(p[c] + a * (rgb[c] - p[c]));
    p[3] = 255;
}

/* A capsule of radius width/2 around the segment, with a one-pixel soft edge: the coverage of
 * each pixel centre from its distance to the segment. */
void render_line2d(render_image_t *im, double x0, double y0, double x1, double y1,
                   const uint8_t rgb[3], double width)
{
    if (!isfinite(x0) || !isfinite(y0) || !isfinite(x1) || !isfinite(y1))
        return;
    double r = 0.5 * fmax(width, 0.5);
    int ilo = (int)floor(fmin(x0, x1) - r - 1), ihi = (int)ceil(fmax(x0, x1) + r + 1);
    int jlo = (int)floor(fmin(y0, y1) - r - 1), jhi = (int)ceil(fmax(y0, y1) + r + 1);
    if (ilo < 0)
        ilo = 0;
    if (jlo < 0)
        jlo = 0;
    if (ihi > im->w - 1)
        ihi = im->w - 1;
    if (jhi > im->h - 1)
        jhi = im->h - 1;
    double dx = x1 - x0, dy = y1 - y0, L2 = dx * dx + dy * dy;
    for (int j = jlo; j <= jhi; j++)
        for (int i = ilo; i <= ihi; i++) {
            double px = i + 0.5 - x0, py = j + 0.5 - y0;
            double u = L2 > 0 ? (px * dx + py * dy) / L2 : 0;
            u = u < 0 ? 0 : u > 1 ? 1 : u;
            double ex = px - u * dx, ey = py - u * dy, d = sqrt(ex * ex + ey * ey);
            blend(im, i, j, rgb, r + 0.5 - d);
        }
}

/* ---- text ------------------------------------------------------------------------------------ */
/* One FreeType library and face per thread and weight, loaded on first use and kept (the font
 * file is read once per process, not per label). */
static _Thread_local FT_Library ft_lib;
static _Thread_local FT_Face ft_face[2];

void render_release_fonts(void); /* for render_release (scene.c) */
void render_release_fonts(void)
{
    for (int k = 0; k < 2; k++)
        if (ft_face[k])
            FT_Done_Face(ft_face[k]);
    ft_face[0] = ft_face[1] = NULL;
    if (ft_lib)
        FT_Done_FreeType(ft_lib);
    ft_lib = NULL;
}

static int font_face(int bold, FT_Face *out)
{
    if (!ft_lib && FT_Init_FreeType(&ft_lib) != 0)
        return cnc_error_set(CNC_EIO, "FreeType cannot start");
    if (!ft_face[bold]) {
        const char *path = bold ? RENDER_FONT_BOLD : RENDER_FONT;
        if (FT_New_Face(ft_lib, path, 0, &ft_face[bold]) != 0) {
            ft_face[bold] = NULL;
            return cnc_error_set(CNC_EIO, "%s: cannot load the font (Debian fonts-dejavu-core)",
                                 path);
        }
    }
    *out = ft_face[bold];
    return 0;
}

/* The next code point of UTF-8 text (a bad byte reads as itself). */
static unsigned utf8_next(const unsigned char **s)
{
    const unsigned char *p = *s;
    unsigned c = *p++;
    int n = c >= 0xf0 ? 3 : c >= 0xe0 ? 2 : c >= 0xc0 ? 1 : 0;
    if (n) {
        c &= 0x3fu >> n;
        for (int k = 0; k < n && (*p & 0xc0) == 0x80; k++)
            c = (c << 6) | (*p++ & 0x3f);
    }
    *s = p;
    return c;
}

int render_text(render_image_t *im, int x, int y, double px, int bold, const uint8_t rgb[3],
                const char *text)
{
    FT_Face face = NULL;
    CNC_TRY(font_face(bold ? 1 : 0, &face));
    if (FT_Set_Pixel_Sizes(face, 0, (FT_UInt)fmax(4, lrint(px))) != 0)
        return cnc_error_set(CNC_EIO, "FreeType: cannot set the size %g px", px);
    long pen = 0; /* 26.6 fixed point */
    FT_UInt prev = 0;
    for (const unsigned char *s = (const unsigned char *)text; *s;) {
        unsigned cp = utf8_next(&s);
        FT_UInt gi = FT_Get_Char_Index(face, cp);
        if (prev && gi && FT_HAS_KERNING(face)) {
            FT_Vector k;
            if (FT_Get_Kerning(face, prev, gi, FT_KERNING_DEFAULT, &k) == 0)
                pen += k.x;
        }
        if (FT_Load_Glyph(face, gi, FT_LOAD_RENDER) != 0)
            continue;
        FT_GlyphSlot g = face->glyph;
        if (im) {
            int gx = x + (int)(pen >> 6) + g->bitmap_left, gy = y - g->bitmap_top;
            for (unsigned r = 0; r < g->bitmap.rows; r++)
                for (unsigned c = 0; c < g->bitmap.width; c++) {
                    uint8_t a = g->bitmap.buffer[r * (unsigned)g->bitmap.pitch + c];
                    if (a)
                        blend(im, gx + (int)c, gy + (int)r, rgb, a / 255.0);
                }
        }
        pen += g->advance.x;
        prev = gi;
    }
    return (int)(pen >> 6);
}

/* ---- PNG ------------------------------------------------------------------------------------- */
/* libpng's errors end in our setjmp, silently (the caller's message names the file); its
 * warnings are dropped. */
static void png_quiet_error(png_structp png, png_const_charp msg)
{
    (void)msg;
    png_longjmp(png, 1);
}

static void png_quiet_warning(png_structp png, png_const_charp msg)
{
    (void)png, (void)msg;
}
int render_png_write(const char *path, const render_image_t *im)
{
    cnc_afile_t f;
    CNC_TRY(cnc_afile_open(&f, path, "wb"));
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, png_quiet_error,
                                              png_quiet_warning);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    uint8_t *row = malloc((size_t)im->w * 3);
    if (!png || !info || !row) {
        png_destroy_write_struct(&png, &info);
        free(row);
        cnc_afile_abort(&f);
        return cnc_error_set(CNC_ENOMEM, "%s: out of memory", path);
    }
    if (setjmp(png_jmpbuf(png))) { /* libpng's error path */
        png_destroy_write_struct(&png, &info);
        free(row);
        cnc_afile_abort(&f);
        return cnc_error_set(CNC_EIO, "%s: cannot write the PNG", path);
    }
    png_init_io(png, f.fp);
    png_set_IHDR(png, info, (png_uint_32)im->w, (png_uint_32)im->h, 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    /* level 6 with the adaptive filters: about 2x faster than 9, a few % larger */
    png_set_compression_level(png, 6);
    png_write_info(png, info);
    for (int j = 0; j < im->h; j++) {
        const uint8_t *s = im->px + (size_t)j * (size_t)im->w * 4;
        for (int i = 0; i < im->w; i++)
            memcpy(row + 3 * i, s + 4 * i, 3);
        png_write_row(png, row);
    }
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(row);
    return cnc_afile_commit(&f);
}

int render_png_read(const char *path, render_image_t *im)
{
    memset(im, 0, sizeof *im);
    FILE *fp = fopen(path, "rb");
    CNC_CHECK(fp, CNC_ENOENT, "%s: cannot open", path);
    unsigned char sig[8];
    if (fread(sig, 1, 8, fp) != 8 || png_sig_cmp(sig, 0, 8) != 0) {
        fclose(fp);
        return cnc_error_set(CNC_EFORMAT, "%s: not a PNG file", path);
    }
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, NULL, png_quiet_error,
                                             png_quiet_warning);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    if (!png || !info) {
        png_destroy_read_struct(&png, &info, NULL);
        fclose(fp);
        return cnc_error_set(CNC_ENOMEM, "%s: out of memory", path);
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_read_struct(&png, &info, NULL);
        fclose(fp);
        render_image_free(im);
        return cnc_error_set(CNC_EFORMAT, "%s: a damaged PNG", path);
    }
    png_init_io(png, fp);
    png_set_sig_bytes(png, 8);
    png_read_info(png, info);
    png_uint_32 w = png_get_image_width(png, info), h = png_get_image_height(png, info);
    if (w < 1 || h < 1 || w > RENDER_MAX_SIZE || h > RENDER_MAX_SIZE) {
        png_destroy_read_struct(&png, &info, NULL);
        fclose(fp);
        return cnc_error_set(CNC_EFORMAT, "%s: %ux%u pixels: each side must be 1..%d", path,
                             (unsigned)w, (unsigned)h, RENDER_MAX_SIZE);
    }
    /* any PNG to 8-bit RGBA */
    png_set_expand(png);
    png_set_strip_16(png);
    png_set_gray_to_rgb(png);
    png_set_add_alpha(png, 0xff, PNG_FILLER_AFTER);
    png_read_update_info(png, info);
    uint8_t bg[3] = {0, 0, 0};
    if (render_image_init(im, (int)w, (int)h, bg) < 0) {
        png_destroy_read_struct(&png, &info, NULL);
        fclose(fp);
        return CNC_ENOMEM;
    }
    for (png_uint_32 j = 0; j < h; j++)
        png_read_row(png, im->px + (size_t)j * w * 4, NULL);
    png_read_end(png, NULL);
    png_destroy_read_struct(&png, &info, NULL);
    fclose(fp);
    return 0;
}
