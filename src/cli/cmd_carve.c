/* placeholder until the module lands */
#include "cli.h"
#include <stdio.h>
int cmd_carve(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "cncnet carve: not built yet\n"); return 3; }
