#include "core.h"

#include <string.h>

static void zero_current(vb_core_t *c)
{
    c->dac_code = (uint16_t)VB_DAC_MID;
    c->i_set_ua = 0;
    c->limited = false;
    c->io->set_dac(c->io->ctx, (uint16_t)VB_DAC_MID);
}

void vb_core_power_up(vb_core_t *c, const vb_io_t *io, const vb_ident_t *ident)
{
    memset(c, 0, sizeof(*c));
    c->io = io;
    c->ident = ident;
    vb_deframer_init(&c->rx);
    c->state = VB_ST_UNCONFIGURED;
    c->watchdog_us = VB_WATCHDOG_DEFAULT_MS * 1000u;
    for (int k = 0; k < VB_NCH; k++) c->ranges[k] = (uint8_t)(VB_ADC_CHANNELS[k]->nranges - 1);
    zero_current(c);
    io->set_ranges(io->ctx, c->ranges[0], c->ranges[1], c->ranges[2]);
}

void vb_core_poll(vb_core_t *c)
{
    if (c->state == VB_ST_ARMED && c->io->now_us(c->io->ctx) - c->last_feed_us > c->watchdog_us) {
        c->state = VB_ST_TRIPPED;
        zero_current(c);
    }
}

/* Saturating: a counter that wrapped would tell the host fewer frames went bad. */
static void bad(vb_core_t *c)
{
    if (c->rx_bad < UINT16_MAX) c->rx_bad++;
}

void vb_core_board_fault(vb_core_t *c, uint16_t flags)
{
    c->board_flags = (uint16_t)(c->board_flags | (flags & VB_FLAGS_BOARD));
}

static size_t reply_error(uint8_t *out, size_t cap, uint8_t seq, int code, char type)
{
    vb_value_t v[2];
    v[0].i = code;
    v[1].t[0] = type;
    v[1].t[1] = '\0';
    return vb_frame_encode(out, cap, 'e', seq, v);
}

uint16_t vb_core_flags(const vb_core_t *c)
{
    uint16_t f = c->board_flags;
    if (c->state == VB_ST_TRIPPED) f |= VB_FLAG_WATCHDOG_TRIPPED;
    if (c->limited) f |= VB_FLAG_CURRENT_LIMITED;
    return f;
}

static size_t reply_sample(vb_core_t *c, uint8_t *out, size_t cap, uint8_t seq)
{
    vb_codes_t k;
    vb_value_t v[8];
    uint16_t f = vb_core_flags(c);
    c->io->read_codes(c->io->ctx, &k);
    if (vb_at_rail(k.film, VB_FILM.bits) || vb_at_rail(k.psd, VB_PSD.bits) ||
        vb_at_rail(k.rtd, VB_RTD.bits) || vb_at_rail(k.cur, VB_CURRENT.bits)) {
        f |= VB_FLAG_ADC_OVERRANGE;
    }
    v[0].i = (int64_t)(k.t_us % VB_T_US_MOD);
    v[1].i = vb_scale(k.film, VB_FILM.bits, VB_FILM.ranges[c->ranges[VB_CH_FILM]]);
    v[2].i = vb_scale(k.psd, VB_PSD.bits, VB_PSD.ranges[c->ranges[VB_CH_PSD]]);
    v[3].i = vb_scale(k.rtd, VB_RTD.bits, VB_RTD.ranges[c->ranges[VB_CH_RTD]]);
    v[4].i = c->i_set_ua;
    v[5].i = vb_scale(k.cur, VB_CURRENT.bits, VB_CURRENT.ranges[0]);
    v[6].i = f;
    v[7].i = c->rx_bad;
    return vb_frame_encode(out, cap, 's', seq, v);
}

static size_t configure(vb_core_t *c, uint8_t *out, size_t cap, uint8_t seq, const vb_value_t *v)
{
    int idx[VB_NCH];
    vb_value_t r[7];
    bool ok;
    if (v[0].i != VB_PROTO_MAJOR) return reply_error(out, cap, seq, VB_E_VERSION, 'C');
    ok = v[2].i >= VB_WATCHDOG_MIN_MS && v[2].i <= VB_WATCHDOG_MAX_MS;
    for (int k = 0; k < VB_NCH; k++) {
        idx[k] = vb_select_range(VB_ADC_CHANNELS[k], v[3 + k].i);
        ok = ok && idx[k] >= 0;
    }
    ok = ok && v[6].i <= VB_ILIM_MAX_UA;
    if (!ok) return reply_error(out, cap, seq, VB_E_RANGE, 'C');
    for (int k = 0; k < VB_NCH; k++) c->ranges[k] = (uint8_t)idx[k];
    c->io->set_ranges(c->io->ctx, c->ranges[0], c->ranges[1], c->ranges[2]);
    c->watchdog_us = (uint32_t)v[2].i * 1000u;
    c->ilim_ua = (int32_t)v[6].i;
    c->host_minor = (uint8_t)v[1].i;
    c->state = VB_ST_IDLE;
    c->board_flags = 0; /* a fault that persists is reported again at once */
    zero_current(c);
    r[0].i = VB_PROTO_MAJOR;
    r[1].i = VB_PROTO_MINOR;
    r[2].i = v[2].i;
    for (int k = 0; k < VB_NCH; k++) r[3 + k].i = VB_ADC_CHANNELS[k]->ranges[c->ranges[k]];
    r[6].i = v[6].i;
    return vb_frame_encode(out, cap, 'c', seq, r);
}

static bool allow_longer(const vb_core_t *c, const vb_frame_t *fr)
{
    if (fr->type == 'C') {
        /* A configure announces the host's version in its first two fields. */
        const uint8_t *p = fr->payload;
        return fr->len >= 6 && p[1] == '0' + VB_PROTO_MAJOR / 10 &&
               p[2] == '0' + VB_PROTO_MAJOR % 10 && p[4] >= '0' && p[4] <= '9' && p[5] >= '0' &&
               p[5] <= '9' && (p[4] - '0') * 10 + (p[5] - '0') > VB_PROTO_MINOR;
    }
    return c->host_minor > VB_PROTO_MINOR;
}

static size_t handle_line(vb_core_t *c, const uint8_t *line, size_t n, uint8_t *out, size_t cap)
{
    vb_frame_t fr;
    vb_value_t v[VB_MAX_FIELDS];
    const vb_layout_t *layout;
    vb_err_t err;

    vb_core_poll(c); /* a late frame must not feed a watchdog that has already expired */
    if (vb_frame_decode(line, n, &fr) != VB_OK) {
        bad(c); /* the header cannot be trusted: no reply, the host times out */
        return 0;
    }
    if (strchr(VB_HOST_TYPES, fr.type) == NULL) {
        bad(c);
        return reply_error(out, cap, fr.seq, VB_E_UNKNOWN_TYPE, fr.type);
    }
    layout = vb_layout(fr.type);
    err = vb_payload_decode(layout, fr.payload, fr.len, allow_longer(c, &fr), v);
    if (err != VB_OK) {
        bad(c);
        return reply_error(out, cap, fr.seq,
                           err == VB_ERR_LENGTH ? VB_E_BAD_LENGTH : VB_E_BAD_FIELD, fr.type);
    }
    c->rx_ok++;
    switch (fr.type) {
    case 'I': {
        vb_value_t r[5];
        r[0].i = VB_PROTO_MAJOR;
        r[1].i = VB_PROTO_MINOR;
        memcpy(r[2].t, c->ident->firmware, sizeof(c->ident->firmware));
        memcpy(r[3].t, c->ident->board, sizeof(c->ident->board));
        r[4].i = (int64_t)c->ident->uid;
        return vb_frame_encode(out, cap, 'i', fr.seq, r);
    }
    case 'C':
        return configure(c, out, cap, fr.seq, v);
    case 'S':
        if (c->state == VB_ST_UNCONFIGURED) {
            return reply_error(out, cap, fr.seq, VB_E_NOT_CONFIGURED, 'S');
        }
        if (c->state != VB_ST_TRIPPED) {
            vb_cmd_t cmd = vb_command_current((int32_t)v[0].i, c->ilim_ua);
            c->state = VB_ST_ARMED;
            c->last_feed_us = c->io->now_us(c->io->ctx);
            c->dac_code = cmd.dac;
            c->i_set_ua = cmd.i_set_ua;
            c->limited = cmd.limited;
            c->io->set_dac(c->io->ctx, cmd.dac);
        }
        return reply_sample(c, out, cap, fr.seq);
    case 'Q':
        return reply_sample(c, out, cap, fr.seq);
    case 'H': {
        vb_value_t r[4];
        uint64_t now = c->io->now_us(c->io->ctx);
        if (c->state == VB_ST_ARMED) c->last_feed_us = now;
        r[0].i = (int64_t)(now % VB_T_US_MOD);
        r[1].t[0] = (char)c->state;
        r[1].t[1] = '\0';
        r[2].i = vb_core_flags(c);
        r[3].i = c->rx_bad;
        return vb_frame_encode(out, cap, 'h', fr.seq, r);
    }
    default: /* a type in VB_HOST_TYPES without a handler must not act as a heartbeat */
        return reply_error(out, cap, fr.seq, VB_E_UNKNOWN_TYPE, fr.type);
    }
}

size_t vb_core_rx_byte(vb_core_t *c, uint8_t byte, uint8_t *reply, size_t cap)
{
    switch (vb_deframer_push(&c->rx, byte)) {
    case VB_LINE_READY:
        return handle_line(c, c->rx.buf, c->rx.n, reply, cap);
    case VB_LINE_OVERLONG:
        vb_core_poll(c);
        bad(c);
        return 0;
    default:
        return 0;
    }
}
