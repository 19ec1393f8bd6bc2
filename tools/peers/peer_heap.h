/* Heap accounting of the peer images (heap.c). */
#ifndef PEER_HEAP_H
#define PEER_HEAP_H
#include <stddef.h>
#ifdef __cplusplus
extern "C" {
#endif
/* Allocations so far, bytes live now, most bytes live at once. */
void peer_heap_stats(unsigned long *calls, size_t *live, size_t *peak);

/* The drivers' snapshots: c[i] = allocations so far, *peak = most bytes live at once. */
static inline void peer_heap_mark(unsigned long c[3], size_t *peak, int i) {
    size_t live;
    peer_heap_stats(&c[i], &live, peak);
}
#ifdef __cplusplus
}
#endif
#endif
