/* Negative control of make check-noheap: this object allocates, so linking it into the
 * no-heap image must fail. It shows that the --wrap check catches a real allocation. */
#include <stdlib.h>

void *bc_noheap_canary(void);
void *bc_noheap_canary(void) {
    return malloc(16);
}
