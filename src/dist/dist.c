/* dist.c — data-parallel collectives (dist.h): Open MPI, or one process without it. */
#include "dist/dist.h"
#include "util/cnc_error.h"
#include "util/cnc_util.h"

#include <limits.h>
#include <stdlib.h>
#include <string.h>

#ifdef CNC_HAVE_MPI
#include <mpi.h>
#endif

struct dist {
    int rank, size;
    int mpi; /* MPI_Init was called here (MPI_Finalize in dist_free) */
};

int dist_launched_size(void)
{
    /* Open MPI's, then the PMI/Slurm launchers' (a job started by another launcher is still
     * more than one process) */
    static const char *vars[] = {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"};
    for (size_t i = 0; i < sizeof vars / sizeof vars[0]; i++) {
        const char *v = getenv(vars[i]);
        if (v && *v) {
            long n = strtol(v, NULL, 10);
            if (n >= 1 && n <= INT_MAX)
                return (int)n;
        }
    }
    return 1;
}

#ifdef CNC_HAVE_MPI

int dist_built(void) { return 1; }

const char *dist_library(void)
{
    static char name[MPI_MAX_LIBRARY_VERSION_STRING];
    int len = 0;
    if (!name[0] && MPI_Get_library_version(name, &len) == MPI_SUCCESS) {
        char *nl = strpbrk(name, ",\n"); /* "Open MPI v4.1.4, package: ..." → "Open MPI v4.1.4" */
        if (nl)
            *nl = 0;
    }
    return name;
}

static int mpi_fail(int rc, const char *what)
{
    char msg[MPI_MAX_ERROR_STRING];
    int len = 0;
    if (MPI_Error_string(rc, msg, &len) != MPI_SUCCESS)
        snprintf(msg, sizeof msg, "MPI error %d", rc);
    return cnc_error_set(CNC_EIO, "MPI: %s: %s", what, msg);
}

int dist_init(int *argc, char ***argv, dist_t **out)
{
    *out = NULL;
    dist_t *d = cnc_calloc(1, sizeof *d);
    if (!d)
        return CNC_ENOMEM;
    d->size = 1;
    if (dist_launched_size() > 1) {
        int rc = MPI_Init(argc, argv);
        if (rc != MPI_SUCCESS) {
            free(d);
            return mpi_fail(rc, "MPI_Init");
        }
        d->mpi = 1;
        /* errors come back as codes, to be reported by rank and turned into exit status 3 */
        MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
        MPI_Comm_rank(MPI_COMM_WORLD, &d->rank);
        MPI_Comm_size(MPI_COMM_WORLD, &d->size);
    }
    *out = d;
    return 0;
}

void dist_free(dist_t *d)
{
    if (!d)
        return;
    if (d->mpi)
        MPI_Finalize();
    free(d);
}

int dist_allreduce_sum(dist_t *d, void *buf, size_t n, dist_type_t t)
{
    if (!d->mpi || d->size == 1)
        return 0;
    MPI_Datatype dt = t == DIST_FLOAT ? MPI_FLOAT : MPI_DOUBLE;
    size_t es = t == DIST_FLOAT ? sizeof(float) : sizeof(double);
    /* MPI counts are ints: a slab over 2^31 values goes in pieces */
    for (size_t off = 0; off < n;) {
        size_t k = n - off < (size_t)INT_MAX ? n - off : (size_t)INT_MAX;
        int rc = MPI_Allreduce(MPI_IN_PLACE, (char *)buf + off * es, (int)k, dt, MPI_SUM,
                               MPI_COMM_WORLD);
        if (rc != MPI_SUCCESS)
            return mpi_fail(rc, "MPI_Allreduce");
        off += k;
    }
    return 0;
}

int dist_bcast(dist_t *d, void *buf, size_t n, int root)
{
    if (!d->mpi || d->size == 1)
        return 0;
    for (size_t off = 0; off < n;) {
        size_t k = n - off < (size_t)INT_MAX ? n - off : (size_t)INT_MAX;
        int rc = MPI_Bcast((char *)buf + off, (int)k, MPI_BYTE, root, MPI_COMM_WORLD);
        if (rc != MPI_SUCCESS)
            return mpi_fail(rc, "MPI_Bcast");
        off += k;
    }
    return 0;
}

int dist_allgather_u32(dist_t *d, uint32_t v, uint32_t *all)
{
    if (!d->mpi || d->size == 1) {
        all[0] = v;
        return 0;
    }
    int rc = MPI_Allgather(&v, 1, MPI_UINT32_T, all, 1, MPI_UINT32_T, MPI_COMM_WORLD);
    return rc == MPI_SUCCESS ? 0 : mpi_fail(rc, "MPI_Allgather");
}

#else /* one process */

int dist_built(void) { return 0; }
const char *dist_library(void) { return "not built with MPI"; }

int dist_init(int *argc, char ***argv, dist_t **out)
{
    (void)argc;
    (void)argv;
    *out = NULL;
    int n = dist_launched_size();
    CNC_CHECK(n == 1, CNC_EINVAL,
              "launched as %d processes, but this cncnet is built without MPI: install "
              "libopenmpi-dev (scripts/install-deps.sh) and rebuild, or run it without mpirun",
              n);
    dist_t *d = cnc_calloc(1, sizeof *d);
    if (!d)
        return CNC_ENOMEM;
    d->size = 1;
    *out = d;
    return 0;
}

void dist_free(dist_t *d) { free(d); }

int dist_allreduce_sum(dist_t *d, void *buf, size_t n, dist_type_t t)
{
    (void)d;
    (void)buf;
    (void)n;
    (void)t;
    return 0;
}

int dist_bcast(dist_t *d, void *buf, size_t n, int root)
{
    (void)d;
    (void)buf;
    (void)n;
    (void)root;
    return 0;
}

int dist_allgather_u32(dist_t *d, uint32_t v, uint32_t *all)
{
    (void)d;
    all[0] = v;
    return 0;
}

#endif

int dist_rank(const dist_t *d) { return d ? d->rank : 0; }
int dist_size(const dist_t *d) { return d ? d->size : 1; }
