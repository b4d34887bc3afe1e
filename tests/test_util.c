/* test_util.c — shared helpers: the CRC-32 check value, number parsing, the RNG's determinism,
 * atomic files (no temporary left behind, the old file intact after an abort). */
#include "util/cnc_error.h"
#include "util/cnc_util.h"
#include "testlib.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int main(void)
{
    /* the standard check value of CRC-32/ISO-HDLC */
    CHECK(cnc_crc32(0, "123456789", 9) == 0xCBF43926u, "crc32 check value %08x",
          cnc_crc32(0, "123456789", 9));
    uint32_t c = cnc_crc32(0, "12345", 5);
    CHECK(cnc_crc32(c, "6789", 4) == 0xCBF43926u, "crc32 in two calls");
    CHECK(cnc_crc32(0, "", 0) == 0, "crc32 of nothing");

    double d;
    long l;
    CHECK(cnc_parse_double("1.5e3", "x", &d) == 0 && d == 1500, "parse double");
    CHECK(cnc_parse_double("nan", "x", &d) == CNC_EINVAL, "NaN refused");
    CHECK(cnc_parse_double("1e999", "x", &d) == CNC_EINVAL, "overflow refused");
    CHECK(cnc_parse_double("3mm", "--len", &d) == CNC_EINVAL && strstr(cnc_last_error(), "--len"),
          "trailing garbage refused, message names the option");
    CHECK(cnc_parse_int("42", "n", 0, 100, &l) == 0 && l == 42, "parse int");
    CHECK(cnc_parse_int("101", "n", 0, 100, &l) == CNC_EINVAL, "range");

    cnc_rng_t a, b;
    cnc_rng_seed(&a, 9);
    cnc_rng_seed(&b, 9);
    int same = 1;
    for (int i = 0; i < 1000; i++)
        same &= cnc_rng_u64(&a) == cnc_rng_u64(&b);
    CHECK(same, "same seed, same stream");
    cnc_rng_seed(&b, 10);
    CHECK(cnc_rng_u64(&a) != cnc_rng_u64(&b), "other seed, other stream");

    char dir[] = "/tmp/cncnet-util-XXXXXX";
    CHECK(mkdtemp(dir) != NULL, "mkdtemp");
    char path[256];
    snprintf(path, sizeof path, "%s/out.txt", dir);
    cnc_afile_t f;
    CHECK(cnc_afile_open(&f, path, "w") == 0, "open");
    fputs("first", f.fp);
    CHECK(cnc_afile_commit(&f) == 0, "commit");
    CHECK(cnc_afile_open(&f, path, "w") == 0, "open again");
    fputs("second, abandoned", f.fp);
    cnc_afile_abort(&f);
    FILE *fp = fopen(path, "r");
    char buf[64] = "";
    if (fp) {
        fgets(buf, sizeof buf, fp);
        fclose(fp);
    }
    CHECK(strcmp(buf, "first") == 0, "abort keeps the old file: '%s'", buf);
    CHECK(access(f.tmp, F_OK) != 0, "no temporary left");
    unlink(path);
    rmdir(dir);
    return test_report("test_util");
}
