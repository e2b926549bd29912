/* A minimal JSON reader for the host tests (objects, arrays, strings, integers,
 * booleans, null): just enough to read vectors/frames.json. Not for firmware. */
#ifndef VB_JSON_H
#define VB_JSON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum { J_NULL, J_BOOL, J_INT, J_STR, J_ARR, J_OBJ } jtype_t;

typedef struct jnode {
    jtype_t type;
    int64_t i;           /* J_INT, J_BOOL */
    char *s;             /* J_STR (NUL-terminated, may contain NULs; see len) */
    size_t len;          /* J_STR bytes, J_ARR/J_OBJ items */
    struct jnode **items;
    char **keys;         /* J_OBJ */
} jnode_t;

jnode_t *json_parse(const char *text, const char **error);
jnode_t *json_get(const jnode_t *obj, const char *key); /* NULL if absent */
void json_free(jnode_t *node);

#endif
