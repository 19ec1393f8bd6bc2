/* Heap accounting of the peer images (heap.c). */
#ifndef PEER_HEAP_H
#define PEER_HEAP_H
#include <stddef.h>
#ifdef __cplusplus
extern "C" {
#endif
/* Allocations so far, bytes live now, most bytes live at once. */
void peer_heap_stats(unsigned long *calls, size_t *live, size_t *peak);
#ifdef __cplusplus
}
#endif
#endif
