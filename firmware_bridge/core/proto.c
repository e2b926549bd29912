#include "proto.h"

#include <string.h>

#include "crc16.h"

const char VB_HOST_TYPES[] = "ICSQH";
const char VB_BOARD_TYPES[] = "icshe";

static const char HEX[] = "0123456789ABCDEF";

const char *vb_err_name(vb_err_t err)
{
    switch (err) {
    case VB_OK: return "ok";
    case VB_ERR_SYNTAX: return "syntax";
    case VB_ERR_LENGTH: return "length";
    case VB_ERR_CRC: return "crc";
    case VB_ERR_OVERLONG: return "overlong";
    case VB_ERR_TYPE: return "type";
    case VB_ERR_FIELD: return "field";
    }
    return "?";
}

/* ---- deframer ------------------------------------------------------------------ */

void vb_deframer_init(vb_deframer_t *d)
{
    d->n = 0;
    d->overlong = false;
    d->ready = false;
}

vb_line_t vb_deframer_push(vb_deframer_t *d, uint8_t byte)
{
    if (d->ready) { /* the previous line has been consumed */
        d->n = 0;
        d->ready = false;
    }
    if (byte == '\n') {
        if (d->overlong) {
            d->overlong = false;
            d->n = 0;
            return VB_LINE_OVERLONG;
        }
        if (d->n == 0) {
            return VB_LINE_NONE;
        }
        d->ready = true;
        return VB_LINE_READY;
    }
    if (d->overlong) {
        return VB_LINE_NONE;
    }
    if (d->n >= VB_MAX_LINE) {
        d->overlong = true;
        d->n = 0;
        return VB_LINE_NONE;
    }
    d->buf[d->n++] = byte;
    return VB_LINE_NONE;
}

/* ---- frames ---------------------------------------------------------------------- */

static int hexval(uint8_t c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static bool hex_parse(const uint8_t *s, size_t n, uint32_t *out)
{
    uint32_t v = 0;
    for (size_t i = 0; i < n; i++) {
        int d = hexval(s[i]);
        if (d < 0) return false;
        v = (v << 4) | (uint32_t)d;
    }
    *out = v;
    return true;
}

static bool is_letter(uint8_t c)
{
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z');
}

vb_err_t vb_frame_decode(const uint8_t *line, size_t n, vb_frame_t *out)
{
    uint32_t seq, len, crc;
    if (n > VB_MAX_LINE) return VB_ERR_OVERLONG;
    if (n == 0 || line[0] != '$') return VB_ERR_SYNTAX; /* an empty line is no frame */
    if (n < VB_MIN_LINE) return VB_ERR_LENGTH;
    if (!is_letter(line[1])) return VB_ERR_SYNTAX;
    if (!hex_parse(line + 2, 2, &seq) || !hex_parse(line + 4, 2, &len)) return VB_ERR_SYNTAX;
    if (n != VB_MIN_LINE + len) return VB_ERR_LENGTH;
    if (line[VB_HEADER_LEN + len] != '*') return VB_ERR_SYNTAX;
    if (!hex_parse(line + n - 4, 4, &crc)) return VB_ERR_SYNTAX;
    if (vb_crc16(line + 1, VB_HEADER_LEN - 1 + len) != crc) return VB_ERR_CRC;
    out->type = (char)line[1];
    out->seq = (uint8_t)seq;
    out->len = (uint8_t)len;
    out->payload = line + VB_HEADER_LEN;
    return VB_OK;
}

/* ---- layouts ------------------------------------------------------------------- */

static const vb_field_t F_CONFIG[] = {
    {"proto_major", 'u', 2}, {"proto_minor", 'u', 2}, {"watchdog_ms", 'u', 5},
    {"film_fs_uV", 'u', 8},  {"psd_fs_uV", 'u', 8},   {"rtd_fs_uohm", 'u', 9},
    {"ilim_uA", 'u', 7},
};
static const vb_field_t F_SET[] = {{"current_uA", 's', 7}};
static const vb_field_t F_IDENT[] = {
    {"proto_major", 'u', 2}, {"proto_minor", 'u', 2}, {"firmware", 't', 8},
    {"board", 't', 12},      {"uid", 'x', 16},
};
static const vb_field_t F_SAMPLE[] = {
    {"t_us", 'u', 12},    {"film_uV", 's', 8},  {"psd_uV", 's', 8}, {"rtd_uohm", 's', 9},
    {"i_set_uA", 's', 7}, {"i_meas_uA", 's', 7}, {"flags", 'x', 4}, {"rx_bad", 'x', 4},
};
static const vb_field_t F_HB[] = {
    {"t_us", 'u', 12}, {"state", 't', 1}, {"flags", 'x', 4}, {"rx_bad", 'x', 4},
};
static const vb_field_t F_ERR[] = {{"code", 'u', 2}, {"request", 't', 1}};

#define NF(a) ((uint8_t)(sizeof(a) / sizeof((a)[0])))

/* The length is 1 + width per field (+1 for a sign), filled in by hand and
 * checked against the shared vectors' layouts. */
static const vb_layout_t LAYOUTS[] = {
    {'I', "identify", 0, NULL, 0},
    {'C', "configure", NF(F_CONFIG), F_CONFIG, 48},
    {'S', "set_current", NF(F_SET), F_SET, 9},
    {'Q', "query", 0, NULL, 0},
    {'H', "heartbeat", 0, NULL, 0},
    {'i', "identity", NF(F_IDENT), F_IDENT, 45},
    {'c', "config", NF(F_CONFIG), F_CONFIG, 48},
    {'s', "sample", NF(F_SAMPLE), F_SAMPLE, 72},
    {'h', "heartbeat_reply", NF(F_HB), F_HB, 25},
    {'e', "error", NF(F_ERR), F_ERR, 5},
};

const vb_layout_t *vb_layout(char type)
{
    for (size_t i = 0; i < sizeof(LAYOUTS) / sizeof(LAYOUTS[0]); i++) {
        if (LAYOUTS[i].type == type) return &LAYOUTS[i];
    }
    return NULL;
}

size_t vb_layout_count(void) { return sizeof(LAYOUTS) / sizeof(LAYOUTS[0]); }

const vb_layout_t *vb_layout_at(size_t i)
{
    return i < vb_layout_count() ? &LAYOUTS[i] : NULL;
}

static bool is_digit(uint8_t c) { return c >= '0' && c <= '9'; }

static bool is_text(uint8_t c)
{
    return is_digit(c) || is_letter(c) || c == '.' || c == '_' || c == '-';
}

static bool is_ext(uint8_t c)
{
    return is_digit(c) || is_letter(c) || c == '.' || c == '_' || c == '-' || c == '+';
}

static uint8_t field_size(const vb_field_t *f)
{
    return (uint8_t)(1 + f->width + (f->kind == 's' ? 1 : 0));
}

static bool decode_field(const vb_field_t *f, const uint8_t *s, vb_value_t *v)
{
    uint64_t acc = 0;
    uint8_t w = f->width;
    switch (f->kind) {
    case 'u':
        for (uint8_t i = 0; i < w; i++) {
            if (!is_digit(s[i])) return false;
            acc = acc * 10u + (uint64_t)(s[i] - '0');
        }
        v->i = (int64_t)acc;
        return true;
    case 's':
        if (s[0] != '+' && s[0] != '-') return false;
        for (uint8_t i = 1; i <= w; i++) {
            if (!is_digit(s[i])) return false;
            acc = acc * 10u + (uint64_t)(s[i] - '0');
        }
        if (s[0] == '-' && acc == 0) return false; /* one value, one encoding */
        v->i = s[0] == '-' ? -(int64_t)acc : (int64_t)acc;
        return true;
    case 'x':
        for (uint8_t i = 0; i < w; i++) {
            int d = hexval(s[i]);
            if (d < 0) return false;
            acc = (acc << 4) | (uint64_t)d;
        }
        v->i = (int64_t)acc;
        return true;
    case 't': {
        uint8_t end = w;
        for (uint8_t i = 0; i < w; i++) {
            if (!is_text(s[i])) return false;
        }
        while (end > 0 && s[end - 1] == '_') end--;
        if (w > VB_TEXT_MAX) return false;
        memcpy(v->t, s, end);
        v->t[end] = '\0';
        return true;
    }
    default:
        return false;
    }
}

vb_err_t vb_payload_decode(const vb_layout_t *layout, const uint8_t *payload, size_t n,
                           bool allow_longer, vb_value_t *values)
{
    size_t off = 0;
    if (n != layout->length && !(allow_longer && n > layout->length)) return VB_ERR_LENGTH;
    for (uint8_t k = 0; k < layout->nfields; k++) {
        const vb_field_t *f = &layout->fields[k];
        if (payload[off] != ' ' || !decode_field(f, payload + off + 1, &values[k])) {
            return VB_ERR_FIELD;
        }
        off += field_size(f);
    }
    /* What a newer minor may append: (' ' followed by one or more ext chars)* */
    while (off < n) {
        size_t start;
        if (payload[off] != ' ') return VB_ERR_FIELD;
        start = ++off;
        while (off < n && is_ext(payload[off])) off++;
        if (off == start || (off < n && payload[off] != ' ')) return VB_ERR_FIELD;
    }
    return VB_OK;
}

/* ---- encoding ---------------------------------------------------------------- */

static size_t text_len(const char *t)
{
    size_t n = 0;
    while (n <= VB_TEXT_MAX && t[n] != '\0') n++;
    return n;
}

static void put_hex(uint8_t *out, uint64_t v, uint8_t width)
{
    for (uint8_t i = 0; i < width; i++) {
        out[width - 1 - i] = (uint8_t)HEX[v & 0xFu];
        v >>= 4;
    }
}

static bool put_dec(uint8_t *out, uint64_t v, uint8_t width)
{
    /* 64-bit division is a library call of hundreds of cycles on a Cortex-M0+:
     * use it only for the digits above 32 bits (t_us beyond 71 minutes). */
    uint8_t i = 0;
    uint32_t w;
    for (; i < width && v > 0xFFFFFFFFu; i++) {
        out[width - 1 - i] = (uint8_t)('0' + (v % 10u));
        v /= 10u;
    }
    if (v > 0xFFFFFFFFu) return false; /* did not fit */
    w = (uint32_t)v;
    for (; i < width; i++) {
        out[width - 1 - i] = (uint8_t)('0' + (w % 10u));
        w /= 10u;
    }
    return w == 0; /* false: did not fit */
}

static bool encode_field(const vb_field_t *f, const vb_value_t *v, uint8_t *out)
{
    out[0] = ' ';
    switch (f->kind) {
    case 'u':
        return v->i >= 0 && put_dec(out + 1, (uint64_t)v->i, f->width);
    case 's': {
        uint64_t mag = v->i < 0 ? (uint64_t)0 - (uint64_t)v->i : (uint64_t)v->i;
        out[1] = v->i < 0 ? '-' : '+';
        return put_dec(out + 2, mag, f->width);
    }
    case 'x': {
        uint64_t u = (uint64_t)v->i;
        if (f->width < 16 && (u >> (4u * f->width)) != 0) return false;
        put_hex(out + 1, u, f->width);
        return true;
    }
    case 't': {
        size_t len = text_len(v->t);
        if (len > f->width || (len > 0 && v->t[len - 1] == '_')) return false;
        for (size_t i = 0; i < f->width; i++) {
            uint8_t c = i < len ? (uint8_t)v->t[i] : (uint8_t)'_';
            if (!is_text(c)) return false;
            out[1 + i] = c;
        }
        return true;
    }
    default:
        return false;
    }
}

size_t vb_frame_encode_raw(uint8_t *out, size_t cap, char type, uint8_t seq,
                           const uint8_t *payload, size_t len)
{
    size_t total = VB_MIN_LINE + len + 1;
    if (!is_letter((uint8_t)type) || total - 1 > VB_MAX_LINE || total > cap) return 0;
    out[0] = '$';
    out[1] = (uint8_t)type;
    put_hex(out + 2, seq, 2);
    put_hex(out + 4, len, 2);
    if (len > 0 && out + VB_HEADER_LEN != payload) memmove(out + VB_HEADER_LEN, payload, len);
    out[VB_HEADER_LEN + len] = '*';
    put_hex(out + VB_HEADER_LEN + len + 1, vb_crc16(out + 1, VB_HEADER_LEN - 1 + len), 4);
    out[total - 1] = '\n';
    return total;
}

size_t vb_frame_encode(uint8_t *out, size_t cap, char type, uint8_t seq, const vb_value_t *values)
{
    const vb_layout_t *layout = vb_layout(type);
    size_t off = VB_HEADER_LEN;
    if (layout == NULL || cap < (size_t)VB_MIN_LINE + layout->length + 1) return 0;
    for (uint8_t k = 0; k < layout->nfields; k++) {
        if (!encode_field(&layout->fields[k], &values[k], out + off)) return 0;
        off += field_size(&layout->fields[k]);
    }
    return vb_frame_encode_raw(out, cap, type, seq, out + VB_HEADER_LEN, layout->length);
}
