/* placeholder until the module lands */
#include "cli.h"
#include <stdio.h>
int cmd_gen(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "cncnet gen: not built yet\n"); return 3; }
