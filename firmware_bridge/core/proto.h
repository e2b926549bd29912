/* Wire protocol v1.0: line framing, frame validation and the fixed-width
 * message layouts. Portable C99, no allocation, no stdio; see PROTOCOL.md.
 *
 * A frame is one line:  '$' TYPE SEQ(2 hex) LEN(2 hex) PAYLOAD '*' CRC(4 hex) '\n'
 * Checks run in the same order as vo2rig/bridge/protocol.py, so both report the
 * same error kind for the same bytes (the shared vectors check this). */
#ifndef VB_PROTO_H
#define VB_PROTO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define VB_PROTO_MAJOR 1
#define VB_PROTO_MINOR 1

#define VB_HEADER_LEN 6
#define VB_TRAILER_LEN 5
#define VB_MIN_LINE (VB_HEADER_LEN + VB_TRAILER_LEN)
#define VB_MAX_LINE 127     /* bytes of a line without its '\n' */
#define VB_FRAME_CAP 128    /* buffer that holds any frame we send, '\n' included */
#define VB_MAX_FIELDS 8
#define VB_TEXT_MAX 16

/* Error codes of the 'e' reply. */
#define VB_E_UNKNOWN_TYPE 1
#define VB_E_BAD_LENGTH 2
#define VB_E_BAD_FIELD 3
#define VB_E_RANGE 4
#define VB_E_NOT_CONFIGURED 5
#define VB_E_VERSION 6

typedef enum {
    VB_OK = 0,
    VB_ERR_SYNTAX,
    VB_ERR_LENGTH,
    VB_ERR_CRC,
    VB_ERR_OVERLONG,
    VB_ERR_TYPE,
    VB_ERR_FIELD,
} vb_err_t;

const char *vb_err_name(vb_err_t err); /* "syntax", "length", ... as in the vectors */

/* ---- line deframer: resynchronises at every '\n' ---------------------------- */

typedef enum { VB_LINE_NONE = 0, VB_LINE_READY, VB_LINE_OVERLONG } vb_line_t;

typedef struct {
    uint8_t buf[VB_MAX_LINE];
    uint16_t n;
    bool overlong;
    bool ready;
} vb_deframer_t;

void vb_deframer_init(vb_deframer_t *d);
/* Push one received byte. VB_LINE_READY: d->buf[0..d->n) holds a complete line
 * (without '\n') until the next push. VB_LINE_OVERLONG: a line longer than
 * VB_MAX_LINE ended and was dropped. Empty lines are skipped. */
vb_line_t vb_deframer_push(vb_deframer_t *d, uint8_t byte);

/* ---- frames ------------------------------------------------------------------ */

typedef struct {
    char type;
    uint8_t seq;
    uint8_t len;
    const uint8_t *payload; /* points into the line */
} vb_frame_t;

vb_err_t vb_frame_decode(const uint8_t *line, size_t n, vb_frame_t *out);

/* ---- message layouts ----------------------------------------------------------- */

typedef struct {
    const char *name;
    char kind; /* 'u' unsigned decimal, 's' sign + decimal, 'x' upper hex, 't' text */
    uint8_t width;
} vb_field_t;

typedef struct {
    char type;
    const char *name;
    uint8_t nfields;
    const vb_field_t *fields;
    uint8_t length; /* payload bytes */
} vb_layout_t;

typedef struct {
    int64_t i;                 /* u, s; x as the bits of a uint64_t */
    char t[VB_TEXT_MAX + 1];   /* t: the text without its '_' padding */
} vb_value_t;

extern const char VB_HOST_TYPES[];  /* "ICSQH" */
extern const char VB_BOARD_TYPES[]; /* "icshe" */

const vb_layout_t *vb_layout(char type); /* NULL for an unknown type */
size_t vb_layout_count(void);
const vb_layout_t *vb_layout_at(size_t i);

/* Message-layer check of a payload. allow_longer: the peer announced a newer
 * minor version, whose extra trailing fields are ignored. */
vb_err_t vb_payload_decode(const vb_layout_t *layout, const uint8_t *payload, size_t n,
                           bool allow_longer, vb_value_t *values);

/* Encode a complete frame, '\n' included. Returns its length, or 0 if a value
 * does not fit its field or the buffer is too small. */
size_t vb_frame_encode(uint8_t *out, size_t cap, char type, uint8_t seq, const vb_value_t *values);
size_t vb_frame_encode_raw(uint8_t *out, size_t cap, char type, uint8_t seq,
                           const uint8_t *payload, size_t len);

#endif
