/* placeholder until the module lands */
#include "cli.h"
#include <stdio.h>
int cmd_voxel(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "cncnet voxel: not built yet\n"); return 3; }
