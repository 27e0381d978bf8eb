/* dcl_fields.h -- each hand-written struct's fields as the C compiler lays them out, for
 * the check of its ctypes twin (dcl_sym.runtime.compiled.check_layout): every struct the
 * Python side fills has a table of its fields in declaration order (name, byte offset,
 * size) ending with a NULL name, and `long <struct>_layout(const dcl_field** fields)`
 * returning its size [bytes] and the table. */
#ifndef DCL_FIELDS_H
#define DCL_FIELDS_H

#include <stddef.h>

typedef struct {
  const char* name;
  long offset; /* [bytes] from the struct's start */
  long size;   /* [bytes] */
} dcl_field;

/* The entry of field f of the struct type s. */
#define DCL_FIELD(s, f) {#f, (long)offsetof(s, f), (long)sizeof(((s*)0)->f)}
/* The end of a table. */
#define DCL_FIELDS_END {NULL, 0, 0}
/* The definition of `long <s>_layout(const dcl_field** fields)`: the size of the struct
 * type s [bytes], its field table `table` in *fields. */
#define DCL_LAYOUT(s, table)                  \
  long s##_layout(const dcl_field** fields) { \
    *fields = table;                          \
    return (long)sizeof(s);                   \
  }

#endif
