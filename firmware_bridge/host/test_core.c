/* Host tests of the portable firmware core against the shared vectors
 * (vectors/frames.json, also used by the Python tests), plus exhaustive
 * single-error corruption of every valid vector frame and a fuzz run.
 *
 *   make -C firmware_bridge test     (builds with ASan/UBSan and runs this)
 *   build/host/test_core vectors/frames.json */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/core.h"
#include "../core/crc16.h"
#include "../core/proto.h"
#include "../core/scaling.h"
#include "json.h"

static long checks, failures;

#define CHECK(cond, ...)                                                        \
    do {                                                                        \
        checks++;                                                               \
        if (!(cond)) {                                                          \
            failures++;                                                         \
            if (failures <= 50) {                                               \
                fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);            \
                fprintf(stderr, __VA_ARGS__);                                   \
                fputc('\n', stderr);                                            \
            }                                                                   \
        }                                                                       \
    } while (0)

static jnode_t *need(const jnode_t *obj, const char *key)
{
    jnode_t *n = json_get(obj, key);
    if (!n) {
        fprintf(stderr, "vectors: missing key '%s'\n", key);
        exit(2);
    }
    return n;
}

static size_t unhex(const char *hex, uint8_t *out, size_t cap)
{
    size_t n = strlen(hex) / 2;
    if (n > cap) {
        fprintf(stderr, "vectors: hex string longer than %zu bytes\n", cap);
        exit(2);
    }
    for (size_t i = 0; i < n; i++) {
        unsigned v;
        sscanf(hex + 2 * i, "%2x", &v);
        out[i] = (uint8_t)v;
    }
    return n;
}

static const char *accept_for(const char *dir)
{
    return strcmp(dir, "to_board") == 0 ? VB_HOST_TYPES : VB_BOARD_TYPES;
}

typedef struct {
    vb_frame_t fr;
    vb_value_t v[VB_MAX_FIELDS];
    uint8_t line[VB_MAX_LINE];
} rx_t;

/* The whole receive path of one line: frame layer, then message layer. */
static vb_err_t receive_line(const uint8_t *line, size_t n, const char *accept, rx_t *r)
{
    vb_err_t err;
    memcpy(r->line, line, n);
    err = vb_frame_decode(r->line, n, &r->fr);
    if (err != VB_OK) return err;
    if (strchr(accept, r->fr.type) == NULL) return VB_ERR_TYPE;
    return vb_payload_decode(vb_layout(r->fr.type), r->fr.payload, r->fr.len, false, r->v);
}

/* Feed a byte stream; returns how many frames were accepted (their type and seq
 * in types/seqs when not NULL) and counts rejected lines in *rejected. */
static int receive_stream(const uint8_t *data, size_t n, const char *accept, char *types,
                          int *seqs, int max, int *rejected)
{
    vb_deframer_t d;
    rx_t r;
    int accepted = 0;
    vb_deframer_init(&d);
    *rejected = 0;
    for (size_t i = 0; i < n; i++) {
        vb_line_t ev = vb_deframer_push(&d, data[i]);
        if (ev == VB_LINE_OVERLONG) {
            (*rejected)++;
        } else if (ev == VB_LINE_READY) {
            if (receive_line(d.buf, d.n, accept, &r) == VB_OK) {
                if (types && accepted < max) {
                    types[accepted] = r.fr.type;
                    seqs[accepted] = r.fr.seq;
                }
                accepted++;
            } else {
                (*rejected)++;
            }
        }
    }
    return accepted;
}

static void test_crc(const jnode_t *crc)
{
    uint8_t buf[512];
    jnode_t *cases = need(crc, "cases");
    const char *check = "123456789";
    CHECK(vb_crc16((const uint8_t *)check, 9) == need(crc, "check")->i, "CRC check value");
    CHECK(vb_crc16((const uint8_t *)check, 9) == 0x29B1, "CRC-16/CCITT-FALSE check is 0x29B1");
    for (size_t i = 0; i < cases->len; i++) {
        size_t n = unhex(need(cases->items[i], "hex")->s, buf, sizeof(buf));
        CHECK(vb_crc16(buf, n) == need(cases->items[i], "crc")->i, "CRC case %zu", i);
    }
}

static void test_layouts(const jnode_t *layouts)
{
    CHECK(layouts->len == vb_layout_count(), "layout count %zu vs %zu", layouts->len,
          vb_layout_count());
    for (size_t i = 0; i < layouts->len; i++) {
        const char *type = layouts->keys[i];
        const jnode_t *fields = layouts->items[i];
        const vb_layout_t *l = vb_layout(type[0]);
        size_t length = 0;
        CHECK(l != NULL, "layout '%s' missing in C", type);
        if (!l) continue;
        CHECK(l->nfields == fields->len, "layout %s: %u fields vs %zu", type, l->nfields,
              fields->len);
        for (size_t k = 0; k < fields->len && k < l->nfields; k++) {
            const jnode_t *f = fields->items[k];
            CHECK(strcmp(l->fields[k].name, f->items[0]->s) == 0, "layout %s field %zu name", type,
                  k);
            CHECK(l->fields[k].kind == f->items[1]->s[0], "layout %s field %zu kind", type, k);
            CHECK(l->fields[k].width == f->items[2]->i, "layout %s field %zu width", type, k);
            length += 1 + (size_t)f->items[2]->i + (f->items[1]->s[0] == 's');
        }
        CHECK(l->length == length, "layout %s length %u vs %zu", type, l->length, length);
    }
}

static void check_values(const char *name, const vb_layout_t *l, const vb_value_t *v,
                         const jnode_t *fields)
{
    CHECK(fields->len == l->nfields, "%s: field count", name);
    for (size_t k = 0; k < fields->len && k < l->nfields; k++) {
        const jnode_t *want = fields->items[k];
        if (l->fields[k].kind == 't') {
            CHECK(want->type == J_STR && strcmp(v[k].t, want->s) == 0, "%s: field %s '%s'", name,
                  l->fields[k].name, v[k].t);
        } else {
            CHECK(want->type == J_INT && v[k].i == want->i, "%s: field %s %lld vs %lld", name,
                  l->fields[k].name, (long long)v[k].i, (long long)want->i);
        }
    }
}

static void test_frames(const jnode_t *frames)
{
    uint8_t wire[1024], out[VB_FRAME_CAP];
    for (size_t i = 0; i < frames->len; i++) {
        const jnode_t *vec = frames->items[i];
        const char *name = need(vec, "name")->s;
        const char *accept = accept_for(need(vec, "dir")->s);
        const jnode_t *expect_seq = json_get(vec, "expect_seq");
        size_t n = unhex(need(vec, "wire_hex")->s, wire, sizeof(wire));
        vb_deframer_t d;
        rx_t r;
        int events = 0;
        const char *kind = "none";
        vb_deframer_init(&d);
        for (size_t b = 0; b < n; b++) {
            vb_line_t ev = vb_deframer_push(&d, wire[b]);
            if (ev == VB_LINE_OVERLONG) {
                events++;
                kind = "overlong";
            } else if (ev == VB_LINE_READY) {
                vb_err_t err = receive_line(d.buf, d.n, accept, &r);
                events++;
                kind = vb_err_name(err);
                if (err == VB_OK && expect_seq && r.fr.seq != expect_seq->i) kind = "seq";
            }
        }
        CHECK(events == 1, "%s: %d lines instead of 1", name, events);
        if (need(vec, "valid")->i) {
            const vb_layout_t *l;
            size_t m;
            CHECK(strcmp(kind, "ok") == 0, "%s: rejected as %s", name, kind);
            if (strcmp(kind, "ok") != 0) continue;
            l = vb_layout(r.fr.type);
            CHECK(r.fr.type == need(vec, "type")->s[0], "%s: type", name);
            CHECK(r.fr.seq == need(vec, "seq")->i, "%s: seq", name);
            check_values(name, l, r.v, need(vec, "fields"));
            m = vb_frame_encode(out, sizeof(out), r.fr.type, r.fr.seq, r.v);
            CHECK(m == n && memcmp(out, wire, n) == 0, "%s: re-encoding differs", name);
        } else {
            CHECK(strcmp(kind, need(vec, "error")->s) == 0, "%s: got %s, expected %s", name, kind,
                  need(vec, "error")->s);
        }
    }
}

static void test_streams(const jnode_t *streams)
{
    uint8_t wire[2048];
    for (size_t i = 0; i < streams->len; i++) {
        const jnode_t *vec = streams->items[i];
        const char *name = need(vec, "name")->s;
        const jnode_t *acc = need(vec, "accepted");
        size_t n = unhex(need(vec, "wire_hex")->s, wire, sizeof(wire));
        char types[16];
        int seqs[16], rejected;
        int got = receive_stream(wire, n, accept_for(need(vec, "dir")->s), types, seqs, 16,
                                 &rejected);
        CHECK(got == (int)acc->len, "%s: %d accepted, expected %zu", name, got, acc->len);
        CHECK(rejected == need(vec, "rejected")->i, "%s: %d rejected, expected %lld", name,
              rejected, (long long)need(vec, "rejected")->i);
        for (int k = 0; k < got && k < (int)acc->len && k < 16; k++) {
            CHECK(types[k] == acc->items[k]->items[0]->s[0] && seqs[k] == acc->items[k]->items[1]->i,
                  "%s: frame %d", name, k);
        }
    }
}

static const vb_channel_t *channel_named(const char *name)
{
    if (strcmp(name, "film") == 0) return &VB_FILM;
    if (strcmp(name, "psd") == 0) return &VB_PSD;
    if (strcmp(name, "rtd") == 0) return &VB_RTD;
    return &VB_CURRENT;
}

static void test_scaling(const jnode_t *sc)
{
    const jnode_t *adc = need(sc, "adc"), *cur = need(sc, "current"), *rng = need(sc, "ranges");
    for (size_t i = 0; i < adc->len; i++) {
        const jnode_t *c = adc->items[i];
        int32_t code = (int32_t)need(c, "code")->i;
        uint8_t bits = (uint8_t)need(c, "bits")->i;
        int32_t fs = (int32_t)need(c, "fs")->i;
        CHECK(channel_named(need(c, "channel")->s)->bits == bits, "channel bits");
        CHECK(vb_scale(code, bits, fs) == need(c, "value")->i, "scale(%d, %u, %d) = %d", code,
              bits, fs, vb_scale(code, bits, fs));
        CHECK(vb_at_rail(code, bits) == (bool)need(c, "rail")->i, "rail(%d, %u)", code, bits);
    }
    for (size_t i = 0; i < cur->len; i++) {
        const jnode_t *c = cur->items[i];
        vb_cmd_t cmd = vb_command_current((int32_t)need(c, "i_uA")->i,
                                          (int32_t)need(c, "ilim_uA")->i);
        CHECK(cmd.dac == need(c, "dac")->i && cmd.i_set_ua == need(c, "i_set_uA")->i &&
                  cmd.limited == (bool)need(c, "limited")->i,
              "command_current(%lld, %lld)", (long long)need(c, "i_uA")->i,
              (long long)need(c, "ilim_uA")->i);
    }
    for (size_t i = 0; i < rng->len; i++) {
        const jnode_t *c = rng->items[i];
        const vb_channel_t *ch = channel_named(need(c, "channel")->s);
        CHECK(vb_select_range(ch, need(c, "requested")->i) == need(c, "index")->i,
              "select_range(%s, %lld)", ch->name, (long long)need(c, "requested")->i);
    }
}

/* ---- scenarios: the core driven by a script, replies compared byte for byte ---- */

typedef struct {
    uint64_t t_us;
    vb_codes_t codes;
    int dac;
    int ranges[3];
} script_io_t;

static uint64_t s_now(void *ctx) { return ((script_io_t *)ctx)->t_us; }
static void s_dac(void *ctx, uint16_t code) { ((script_io_t *)ctx)->dac = code; }
static void s_ranges(void *ctx, uint8_t f, uint8_t p, uint8_t r)
{
    script_io_t *io = ctx;
    io->ranges[0] = f;
    io->ranges[1] = p;
    io->ranges[2] = r;
}
static void s_read(void *ctx, vb_codes_t *out) { *out = ((script_io_t *)ctx)->codes; }

static void test_scenarios(const jnode_t *scenarios)
{
    static uint8_t rx[4096], tx_want[4096], tx[4096];
    for (size_t i = 0; i < scenarios->len; i++) {
        const jnode_t *sc = scenarios->items[i];
        const char *name = need(sc, "name")->s;
        const jnode_t *id = need(sc, "identity"), *steps = need(sc, "steps");
        vb_ident_t ident;
        script_io_t state = {0};
        vb_io_t io = {s_now, s_dac, s_ranges, s_read, &state};
        vb_core_t core;
        memset(&ident, 0, sizeof(ident));
        strncpy(ident.firmware, need(id, "firmware")->s, sizeof(ident.firmware) - 1);
        strncpy(ident.board, need(id, "board")->s, sizeof(ident.board) - 1);
        ident.uid = (uint64_t)need(id, "uid")->i;
        vb_core_power_up(&core, &io, &ident);
        for (size_t k = 0; k < steps->len; k++) {
            const jnode_t *st = steps->items[k], *codes = need(st, "codes");
            const jnode_t *rx_hex = json_get(st, "rx_hex"), *ranges = need(st, "ranges");
            size_t ntx = 0, nwant;
            state.t_us = (uint64_t)need(st, "t_us")->i;
            state.codes.t_us = (uint64_t)codes->items[0]->i;
            state.codes.film = (int32_t)codes->items[1]->i;
            state.codes.psd = (int32_t)codes->items[2]->i;
            state.codes.rtd = (int32_t)codes->items[3]->i;
            state.codes.cur = (int32_t)codes->items[4]->i;
            if (json_get(st, "power_up")) vb_core_power_up(&core, &io, &ident);
            if (json_get(st, "poll")) vb_core_poll(&core);
            if (json_get(st, "set_rx_bad")) core.rx_bad = (uint16_t)need(st, "set_rx_bad")->i;
            if (json_get(st, "board_fault")) {
                vb_core_board_fault(&core, (uint16_t)need(st, "board_fault")->i);
            }
            if (rx_hex) {
                size_t n = unhex(rx_hex->s, rx, sizeof(rx));
                for (size_t b = 0; b < n; b++) {
                    ntx += vb_core_rx_byte(&core, rx[b], tx + ntx, sizeof(tx) - ntx);
                }
            }
            nwant = unhex(need(st, "tx_hex")->s, tx_want, sizeof(tx_want));
            CHECK(ntx == nwant && memcmp(tx, tx_want, ntx) == 0,
                  "%s step %zu: reply '%.*s' expected '%.*s'", name, k, (int)ntx, (char *)tx,
                  (int)nwant, (char *)tx_want);
            CHECK(state.dac == need(st, "dac")->i, "%s step %zu: dac %d", name, k, state.dac);
            CHECK(state.ranges[0] == ranges->items[0]->i && state.ranges[1] == ranges->items[1]->i &&
                      state.ranges[2] == ranges->items[2]->i,
                  "%s step %zu: ranges", name, k);
            CHECK((char)core.state == need(st, "state")->s[0], "%s step %zu: state %c", name, k,
                  (char)core.state);
            CHECK(core.rx_ok == need(st, "rx_ok")->i, "%s step %zu: rx_ok %u", name, k,
                  (unsigned)core.rx_ok);
            CHECK(core.rx_bad == need(st, "rx_bad")->i, "%s step %zu: rx_bad %u", name, k,
                  core.rx_bad);
        }
    }
}

/* ---- every single error in a valid frame is rejected (PROTOCOL.md, Integrity) ---- */

static int accepted_in(const uint8_t *data, size_t n, const char *accept)
{
    int rejected;
    return receive_stream(data, n, accept, NULL, NULL, 0, &rejected);
}

static void test_single_errors(const jnode_t *frames)
{
    uint8_t wire[256], bad[260];
    long tried = 0;
    for (size_t i = 0; i < frames->len; i++) {
        const jnode_t *vec = frames->items[i];
        const char *name = need(vec, "name")->s;
        const char *accept = accept_for(need(vec, "dir")->s);
        size_t n;
        if (!need(vec, "valid")->i) continue;
        n = unhex(need(vec, "wire_hex")->s, wire, sizeof(wire));
        for (size_t pos = 0; pos + 1 < n; pos++) { /* every bit of every byte but the '\n' */
            for (int bit = 0; bit < 8; bit++) {
                memcpy(bad, wire, n);
                bad[pos] ^= (uint8_t)(1u << bit);
                CHECK(accepted_in(bad, n, accept) == 0, "%s: flip byte %zu bit %d accepted",
                      name, pos, bit);
                tried++;
            }
        }
        for (size_t pos = 0; pos < n; pos++) { /* every deletion */
            memcpy(bad, wire, pos);
            memcpy(bad + pos, wire + pos + 1, n - pos - 1);
            CHECK(accepted_in(bad, n - 1, accept) == 0, "%s: deletion at %zu accepted", name, pos);
            tried++;
        }
        for (size_t pos = 1; pos < n; pos++) { /* every insertion inside the frame */
            for (int byte = 0; byte < 256; byte++) {
                if (pos == n - 1 && byte == '\n') continue; /* frame + blank line: intact */
                memcpy(bad, wire, pos);
                bad[pos] = (uint8_t)byte;
                memcpy(bad + pos + 1, wire + pos, n - pos);
                CHECK(accepted_in(bad, n + 1, accept) == 0, "%s: insertion of %02X at %zu accepted",
                      name, byte, pos);
                tried++;
            }
        }
        for (size_t k = 1; k + 1 < n; k++) { /* every truncation, then a newline */
            memcpy(bad, wire, k);
            bad[k] = '\n';
            CHECK(accepted_in(bad, k + 1, accept) == 0, "%s: truncation at %zu accepted", name, k);
            tried++;
        }
    }
    printf("single-error corruptions tried: %ld\n", tried);
}

/* ---- fuzz: random bytes never crash the core and never move the current ---- */

static size_t feed(vb_core_t *core, const uint8_t *frame, size_t n, uint8_t *tx, size_t cap)
{
    size_t out = 0;
    for (size_t i = 0; i < n; i++) out = vb_core_rx_byte(core, frame[i], tx, cap);
    return out;
}

static void test_fuzz(void)
{
    script_io_t state = {0};
    vb_io_t io = {s_now, s_dac, s_ranges, s_read, &state};
    vb_ident_t ident = {"1.0.0", "fuzz", 1};
    vb_core_t core;
    uint8_t tx[VB_FRAME_CAP], frame[VB_FRAME_CAP];
    vb_value_t v[8];
    static const char alphabet[] = "$\n*0123456789ABCDEF +-ICSQHicshe";
    uint32_t x = 12345u;
    int armed_dac, foreign = 0;
    size_t n;
    vb_core_power_up(&core, &io, &ident);
    /* Configure and arm the board first, so that a frame the fuzz got accepted would show. */
    memset(v, 0, sizeof(v));
    v[0].i = VB_PROTO_MAJOR;
    v[1].i = VB_PROTO_MINOR;
    v[2].i = 500;
    v[3].i = 2500000;
    v[4].i = 10240000;
    v[5].i = 202500000;
    v[6].i = 1000000;
    n = vb_frame_encode(frame, sizeof(frame), 'C', 1, v);
    CHECK(feed(&core, frame, n, tx, sizeof(tx)) > 0 && tx[1] == 'c', "fuzz: configure refused");
    v[0].i = -400000;
    n = vb_frame_encode(frame, sizeof(frame), 'S', 2, v);
    CHECK(feed(&core, frame, n, tx, sizeof(tx)) > 0 && tx[1] == 's', "fuzz: set current refused");
    armed_dac = state.dac;
    CHECK(core.state == VB_ST_ARMED && armed_dac != (int)VB_DAC_MID, "fuzz: board not armed");
    for (long i = 0; i < 2000000; i++) {
        uint8_t b;
        x = x * 1103515245u + 12345u;
        b = (x >> 24) & 1u ? (uint8_t)(x >> 16) : (uint8_t)alphabet[(x >> 16) % (sizeof(alphabet) - 1)];
        state.t_us += 7;
        (void)vb_core_rx_byte(&core, b, tx, sizeof(tx));
        /* The DAC holds the armed setpoint until the watchdog zeroes it: nothing else. */
        if (state.dac != armed_dac && state.dac != (int)VB_DAC_MID) foreign++;
    }
    CHECK(foreign == 0, "fuzz moved the DAC to %d other codes", foreign);
    /* 14 s of board time without a valid S or H: the watchdog must have tripped. */
    CHECK(core.state == VB_ST_TRIPPED && state.dac == (int)VB_DAC_MID,
          "fuzz: watchdog did not trip (state %c, dac %d)", (char)core.state, state.dac);
    printf("fuzz: rx_ok %u rx_bad %u state %c\n", (unsigned)core.rx_ok, core.rx_bad,
           (char)core.state);
}

static void test_encode_rejects(void)
{
    uint8_t out[VB_FRAME_CAP];
    vb_value_t v[8];
    memset(v, 0, sizeof(v));
    v[0].i = 10000000;
    CHECK(vb_frame_encode(out, sizeof(out), 'S', 0, v) == 0, "S 10 A does not fit s7");
    v[0].i = -9999999;
    CHECK(vb_frame_encode(out, sizeof(out), 'S', 0, v) == 21, "S -9.999999 A fits");
    CHECK(vb_frame_encode(out, 10, 'S', 0, v) == 0, "short buffer refused");
    CHECK(vb_frame_encode(out, sizeof(out), 'Z', 0, v) == 0, "unknown type refused");
    v[0].i = 0;
    strcpy(v[1].t, "bad char");
    CHECK(vb_frame_encode(out, sizeof(out), 'e', 0, v) == 0, "text with a space refused");
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    long n;
    char *buf;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    if (buf) buf[n] = '\0';
    fclose(f);
    return buf;
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "vectors/frames.json";
    const char *err = NULL;
    char *text = read_file(path);
    jnode_t *root;
    if (!text) {
        fprintf(stderr, "cannot read %s\n", path);
        return 2;
    }
    root = json_parse(text, &err);
    if (!root) {
        fprintf(stderr, "%s: %s\n", path, err);
        return 2;
    }
    CHECK(need(root, "max_line")->i == VB_MAX_LINE, "max_line");
    test_crc(need(root, "crc"));
    test_layouts(need(root, "layouts"));
    test_frames(need(root, "frames"));
    test_streams(need(root, "streams"));
    test_scaling(need(root, "scaling"));
    test_scenarios(need(root, "scenarios"));
    test_single_errors(need(root, "frames"));
    test_encode_rejects();
    test_fuzz();
    json_free(root);
    free(text);
    printf("firmware core host tests: %ld checks, %ld failures\n", checks, failures);
    return failures ? 1 : 0;
}
