/* dist.h — data-parallel training over processes: the one place that talks to MPI.
 *
 * Built with Open MPI when the Makefile finds it (mpicc --showme, CNC_HAVE_MPI); otherwise a
 * single-process fallback with the same API: rank 0 of 1, every collective a no-op, and
 * dist_init refuses a launch by mpirun with more than one process ("built without MPI"), so a
 * job never runs N independent copies that each believe they are alone.
 *
 * Usage (cmd_train): dist_init once, before anything else reads argv; the collectives in the
 * same order on every rank (MPI's rule); dist_free at the end (MPI_Finalize). Every call
 * returns 0 or a negative CNC_E* code with a stored message (a failed MPI call: CNC_EIO).
 */
#ifndef DIST_H
#define DIST_H

#include <stddef.h>
#include <stdint.h>

typedef struct dist dist_t;

typedef enum { DIST_FLOAT, DIST_DOUBLE } dist_type_t;

/* 1 when this build has MPI. */
int dist_built(void);
/* The process count mpirun (or another PMI launcher) announced in the environment, 1 when the
 * process was started on its own. */
int dist_launched_size(void);
/* Join the job: MPI_Init when built with MPI and launched by mpirun, else a single process.
 * Under mpirun -np N > 1 without MPI: CNC_EINVAL, "built without MPI". *out: free with
 * dist_free (NULL is a no-op). */
int dist_init(int *argc, char ***argv, dist_t **out);
void dist_free(dist_t *d);
int dist_rank(const dist_t *d);
int dist_size(const dist_t *d);
/* "Open MPI 4.1.4" or "not built with MPI": for the log. */
const char *dist_library(void);
/* buf (n values of type t) becomes the element-wise sum over the ranks, on every rank. */
int dist_allreduce_sum(dist_t *d, void *buf, size_t n, dist_type_t t);
/* root's n bytes at buf, copied to every rank. */
int dist_bcast(dist_t *d, void *buf, size_t n, int root);
/* all[r] = rank r's v, on every rank (all has dist_size entries). */
int dist_allgather_u32(dist_t *d, uint32_t v, uint32_t *all);

#endif
