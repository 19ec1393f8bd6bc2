/* Heap accounting of the peer images (heap.c). */
#ifndef PEER_HEAP_H
#define PEER_HEAP_H
#include <stddef.h>
#ifdef __cplusplus
extern "C" {
#endif
/* Allocations so far, bytes live now, most bytes live at once. */
void peer_heap_stats(unsigned long *calls, size_t *live, size_t *peak);

/* The drivers' snapshots i = 0..2 (before the solver's init, after it, after the
 * solves): peer_heap_mark(i) records the allocations so far; peer_heap_marks returns
 * them and the most bytes live at once. */
void peer_heap_mark(int i);
void peer_heap_marks(unsigned long c[3], size_t *peak);

#ifdef EOF  /* with stdio (the host drivers): "# heap c0 c1 c2 peak" */
static inline void peer_heap_line(FILE *o) {
    unsigned long c[3];
    size_t peak;
    peer_heap_marks(c, &peak);
    fprintf(o, "# heap %lu %lu %lu %lu\n", c[0], c[1], c[2], (unsigned long)peak);
}
#endif
#ifdef __cplusplus
}
#endif
#endif
