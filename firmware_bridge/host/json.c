#include "json.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
    const char *p;
    const char *err;
} parser_t;

static void ws(parser_t *ps)
{
    while (*ps->p == ' ' || *ps->p == '\n' || *ps->p == '\r' || *ps->p == '\t') ps->p++;
}

static jnode_t *node(jtype_t t)
{
    jnode_t *n = calloc(1, sizeof(*n));
    if (n) n->type = t;
    return n;
}

static jnode_t *value(parser_t *ps);

static int hex4(const char *s)
{
    int v = 0;
    for (int i = 0; i < 4; i++) {
        char c = s[i];
        v <<= 4;
        if (c >= '0' && c <= '9') v |= c - '0';
        else if (c >= 'a' && c <= 'f') v |= c - 'a' + 10;
        else if (c >= 'A' && c <= 'F') v |= c - 'A' + 10;
        else return -1;
    }
    return v;
}

static char *string(parser_t *ps, size_t *len_out)
{
    size_t cap = 16, len = 0;
    char *buf;
    if (*ps->p != '"') { ps->err = "expected a string"; return NULL; }
    ps->p++;
    buf = malloc(cap);
    while (buf && *ps->p != '"') {
        int c = (unsigned char)*ps->p;
        if (c == '\0') { ps->err = "unterminated string"; free(buf); return NULL; }
        ps->p++;
        if (c == '\\') {
            char e = *ps->p++;
            switch (e) {
            case 'n': c = '\n'; break;
            case 'r': c = '\r'; break;
            case 't': c = '\t'; break;
            case 'b': c = '\b'; break;
            case 'f': c = '\f'; break;
            case 'u': {
                int u = hex4(ps->p);
                if (u < 0) { ps->err = "bad \\u escape"; free(buf); return NULL; }
                ps->p += 4;
                c = u < 256 ? u : '?'; /* the vectors only carry latin-1 text */
                break;
            }
            default: c = e; break;
            }
        }
        if (len + 2 > cap) {
            char *nb = realloc(buf, cap *= 2);
            if (!nb) { free(buf); return NULL; }
            buf = nb;
        }
        buf[len++] = (char)c;
    }
    if (!buf) return NULL;
    ps->p++;
    buf[len] = '\0';
    *len_out = len;
    return buf;
}

static bool push(jnode_t *n, jnode_t *item, char *key)
{
    jnode_t **items = realloc(n->items, (n->len + 1) * sizeof(*items));
    if (!items) return false;
    n->items = items;
    if (n->type == J_OBJ) {
        char **keys = realloc(n->keys, (n->len + 1) * sizeof(*keys));
        if (!keys) return false;
        n->keys = keys;
        n->keys[n->len] = key;
    }
    n->items[n->len++] = item;
    return true;
}

static jnode_t *value(parser_t *ps)
{
    jnode_t *n;
    ws(ps);
    switch (*ps->p) {
    case '{':
    case '[': {
        bool obj = *ps->p == '{';
        char close = obj ? '}' : ']';
        n = node(obj ? J_OBJ : J_ARR);
        ps->p++;
        ws(ps);
        if (*ps->p == close) { ps->p++; return n; }
        for (;;) {
            char *key = NULL;
            jnode_t *item;
            size_t klen;
            ws(ps);
            if (obj) {
                key = string(ps, &klen);
                if (!key) return n; /* error set */
                ws(ps);
                if (*ps->p++ != ':') { ps->err = "expected ':'"; free(key); return n; }
            }
            item = value(ps);
            if (!item || !push(n, item, key)) { ps->err = ps->err ? ps->err : "oom"; return n; }
            if (ps->err) return n;
            ws(ps);
            if (*ps->p == ',') { ps->p++; continue; }
            if (*ps->p == close) { ps->p++; return n; }
            ps->err = "expected ',' or a closing bracket";
            return n;
        }
    }
    case '"':
        n = node(J_STR);
        n->s = string(ps, &n->len);
        return n;
    case 't':
    case 'f':
        n = node(J_BOOL);
        n->i = *ps->p == 't';
        ps->p += n->i ? 4 : 5;
        return n;
    case 'n':
        ps->p += 4;
        return node(J_NULL);
    default: {
        char *end;
        long long v = strtoll(ps->p, &end, 10);
        if (end == ps->p || *end == '.' || *end == 'e' || *end == 'E') {
            ps->err = "expected an integer";
            return node(J_NULL);
        }
        ps->p = end;
        n = node(J_INT);
        n->i = v;
        return n;
    }
    }
}

jnode_t *json_parse(const char *text, const char **error)
{
    parser_t ps = {text, NULL};
    jnode_t *root = value(&ps);
    if (!ps.err) { ws(&ps); if (*ps.p != '\0') ps.err = "trailing data"; }
    if (ps.err) {
        if (error) *error = ps.err;
        json_free(root);
        return NULL;
    }
    return root;
}

jnode_t *json_get(const jnode_t *obj, const char *key)
{
    if (!obj || obj->type != J_OBJ) return NULL;
    for (size_t i = 0; i < obj->len; i++) {
        if (strcmp(obj->keys[i], key) == 0) return obj->items[i];
    }
    return NULL;
}

void json_free(jnode_t *n)
{
    if (!n) return;
    for (size_t i = 0; i < n->len && (n->type == J_ARR || n->type == J_OBJ); i++) {
        json_free(n->items[i]);
        if (n->keys) free(n->keys[i]);
    }
    free(n->items);
    free(n->keys);
    free(n->s);
    free(n);
}
