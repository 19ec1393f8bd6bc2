/* Heap accounting for the peer images (host and M4F): linked with
 * -Wl,--wrap=malloc,--wrap=free,--wrap=calloc,--wrap=realloc, every allocation made by
 * the code of our objects (solver, Eigen's inline allocator) is counted and its bytes
 * tracked. A 16-byte header keeps malloc's alignment (Eigen relies on it on x86-64). */
#include <stddef.h>
#include <string.h>
#include "peer_heap.h"

void *__real_malloc(size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n);
void __wrap_free(void *p);
void *__wrap_calloc(size_t n, size_t s);
void *__wrap_realloc(void *p, size_t n);

#define HDR 16u
static unsigned long g_calls;
static size_t g_live, g_peak;

void *__wrap_malloc(size_t n) {
    unsigned char *p = (unsigned char *)__real_malloc(n + HDR);
    if (!p) return NULL;
    memcpy(p, &n, sizeof n);
    g_calls++;
    g_live += n;
    if (g_live > g_peak) g_peak = g_live;
    return p + HDR;
}

void __wrap_free(void *q) {
    size_t n;
    unsigned char *p;
    if (!q) return;
    p = (unsigned char *)q - HDR;
    memcpy(&n, p, sizeof n);
    g_live -= n;
    __real_free(p);
}

void *__wrap_calloc(size_t n, size_t s) {
    void *p = __wrap_malloc(n * s);
    if (p) memset(p, 0, n * s);
    return p;
}

void *__wrap_realloc(void *q, size_t n) {
    size_t old = 0;
    void *p;
    if (q) memcpy(&old, (unsigned char *)q - HDR, sizeof old);
    p = __wrap_malloc(n);
    if (p && q) memcpy(p, q, old < n ? old : n);
    __wrap_free(q);
    return p;
}

void peer_heap_stats(unsigned long *calls, size_t *live, size_t *peak) {
    *calls = g_calls; *live = g_live; *peak = g_peak;
}

static unsigned long g_marks[3];

void peer_heap_mark(int i) {
    if (i >= 0 && i < 3) g_marks[i] = g_calls;
}

void peer_heap_marks(unsigned long c[3], size_t *peak) {
    c[0] = g_marks[0]; c[1] = g_marks[1]; c[2] = g_marks[2];
    *peak = g_peak;
}
