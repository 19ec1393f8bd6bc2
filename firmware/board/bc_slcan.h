/* SLCAN (Lawicel serial-line CAN) framing of bc_can_frame_t, for the PIL link: the MIT
 * CAN protocol of firmware/msg travels over the emulated board's UART as ASCII lines,
 * which python-can's `slcan` interface speaks on the bench side.
 *
 *   tIIIL<data>\r   standard (11-bit) data frame: ID as 3 hex digits, DLC as 1 digit
 *                   0..8, then 2 hex digits per data byte (at most 22 characters)
 *   O\r C\r Sn\r ... one-letter commands (open, close, bit rate, ...), reported as such
 *
 * Lines end with CR (LF is taken too). Extended, remote and FD frames are not used on
 * this bus: they are reported as bad lines, like any malformed one. */
#ifndef BC_SLCAN_H
#define BC_SLCAN_H
#include <stdint.h>
#include "bc_msg.h"

#define BC_SLCAN_LINE_MAX 32      /* longest line kept; longer ones are bad */
#define BC_SLCAN_FRAME_CHARS 22   /* longest frame line written, CR included */

enum { BC_SLCAN_NONE = 0, BC_SLCAN_FRAME = 1, BC_SLCAN_CMD = 2, BC_SLCAN_BAD = 3 };

typedef struct {
    char line[BC_SLCAN_LINE_MAX];
    int n;            /* characters in line */
    int overflow;     /* the current line is longer than BC_SLCAN_LINE_MAX */
} bc_slcan_rx_t;

void bc_slcan_rx_init(bc_slcan_rx_t *rx);
/* Feeds one received byte. At the end of a line returns BC_SLCAN_FRAME (*f filled),
 * BC_SLCAN_CMD (*cmd = the command letter, the line's first character) or BC_SLCAN_BAD;
 * otherwise BC_SLCAN_NONE. An empty line is BC_SLCAN_NONE. */
int bc_slcan_feed(bc_slcan_rx_t *rx, uint8_t byte, bc_can_frame_t *f, char *cmd);
/* Writes the frame's line (CR included, no NUL) to buf, which has room for
 * BC_SLCAN_FRAME_CHARS; returns its length, or -1 for an ID > 0x7FF or a DLC > 8. */
int bc_slcan_format(const bc_can_frame_t *f, char *buf);
#endif
