/*
 * hostload_wire.h - the messages between a gsfmu FMU's proxy client (hostload_proxy.c, in
 * the host process) and its server (hostload_server.c, one child process per instance).
 *
 * The two ends share a SOCK_STREAM socketpair.  A frame is a little-endian u32 length (of
 * what follows), a u32 opcode and the payload: fixed-size fields in host byte order (both
 * ends are the same machine), strings as u32 length + 1 followed by the bytes and their NUL
 * (0: a NULL string), byte arrays as u64 length + bytes.  The client sends one request
 * frame per FMI call; the server answers with any number of GSFMU_LOG frames (messages the
 * FMU logged during the call, in order) and one GSFMU_RESULT frame.  Writes use
 * send(MSG_NOSIGNAL) so that a closed peer is an error return, never SIGPIPE; reads and
 * writes are restarted after EINTR.
 */
#ifndef GSFMU_HOSTLOAD_WIRE_H
#define GSFMU_HOSTLOAD_WIRE_H

#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

enum gsfmu_op {
    GSFMU_INSTANTIATE = 1, GSFMU_FREE, GSFMU_SET_DEBUG_LOGGING, GSFMU_SETUP_EXPERIMENT,
    GSFMU_ENTER_INIT, GSFMU_EXIT_INIT, GSFMU_TERMINATE, GSFMU_RESET,
    GSFMU_GET_REAL, GSFMU_GET_INTEGER, GSFMU_GET_BOOLEAN, GSFMU_GET_STRING,
    GSFMU_SET_REAL, GSFMU_SET_INTEGER, GSFMU_SET_BOOLEAN, GSFMU_SET_STRING,
    GSFMU_GET_STATE, GSFMU_SET_STATE, GSFMU_FREE_STATE, GSFMU_STATE_SIZE, GSFMU_SERIALIZE,
    GSFMU_DESERIALIZE, GSFMU_DIRECTIONAL_DERIVATIVE, GSFMU_SET_INPUT_DERIVATIVES,
    GSFMU_GET_OUTPUT_DERIVATIVES, GSFMU_DO_STEP, GSFMU_CANCEL_STEP,
    GSFMU_GET_STATUS, GSFMU_GET_REAL_STATUS, GSFMU_GET_INTEGER_STATUS, GSFMU_GET_BOOLEAN_STATUS,
    GSFMU_GET_STRING_STATUS,
    GSFMU_LOG = 100,        /* server -> client: i32 status, str name, str category, str message */
    GSFMU_RESULT = 101,     /* server -> client: the call's outputs */
};

#define GSFMU_MAX_FRAME (1u << 30)

/* A growable byte buffer; `pos` is the read position, `bad` is set by a short read. */
struct gbuf {
    unsigned char *data;
    size_t len, cap, pos;
    int bad;
};

static inline int gb_reserve(struct gbuf *b, size_t n)
{
    if (b->len + n <= b->cap)
        return 1;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < b->len + n)
        cap *= 2;
    unsigned char *d = realloc(b->data, cap);
    if (!d)
        return 0;
    b->data = d;
    b->cap = cap;
    return 1;
}

static inline void gb_put(struct gbuf *b, const void *p, size_t n)
{
    if (!gb_reserve(b, n)) {
        b->bad = 1;
        return;
    }
    if (n)
        memcpy(b->data + b->len, p, n);
    b->len += n;
}

/* Start a frame with opcode op (the length is filled in by gb_send). */
static inline void gb_begin(struct gbuf *b, uint32_t op)
{
    uint32_t zero = 0;
    b->len = b->pos = 0;
    b->bad = 0;
    gb_put(b, &zero, 4);
    gb_put(b, &op, 4);
}

#define GB_PUT_SCALAR(fn, type) \
    static inline void fn(struct gbuf *b, type v) { gb_put(b, &v, sizeof v); }
GB_PUT_SCALAR(gb_u32, uint32_t)
GB_PUT_SCALAR(gb_i32, int32_t)
GB_PUT_SCALAR(gb_u64, uint64_t)
GB_PUT_SCALAR(gb_f64, double)
#undef GB_PUT_SCALAR

static inline void gb_str(struct gbuf *b, const char *s)
{
    uint32_t n = s ? (uint32_t)strlen(s) + 1 : 0;
    gb_u32(b, n);
    gb_put(b, s, n);
}

static inline void gb_bytes(struct gbuf *b, const void *p, uint64_t n)
{
    gb_u64(b, n);
    gb_put(b, p, n);
}

static inline const void *gb_take(struct gbuf *b, size_t n)
{
    if (b->bad || b->len - b->pos < n) {
        b->bad = 1;
        return NULL;
    }
    const void *p = b->data + b->pos;
    b->pos += n;
    return p;
}

#define GB_GET_SCALAR(fn, type) \
    static inline type fn(struct gbuf *b) \
    { \
        type v = 0; \
        const void *p = gb_take(b, sizeof v); \
        if (p) \
            memcpy(&v, p, sizeof v); \
        return v; \
    }
GB_GET_SCALAR(gb_get_u32, uint32_t)
GB_GET_SCALAR(gb_get_i32, int32_t)
GB_GET_SCALAR(gb_get_u64, uint64_t)
GB_GET_SCALAR(gb_get_f64, double)
#undef GB_GET_SCALAR

/* A string inside the buffer (NUL-terminated there), or NULL. */
static inline const char *gb_get_str(struct gbuf *b)
{
    uint32_t n = gb_get_u32(b);
    if (n == 0)
        return NULL;
    const char *s = gb_take(b, n);
    if (s && s[n - 1] != 0) {
        b->bad = 1;
        return NULL;
    }
    return s;
}

static inline const void *gb_get_bytes(struct gbuf *b, uint64_t *n)
{
    *n = gb_get_u64(b);
    if (*n > b->len - b->pos) {
        b->bad = 1;
        *n = 0;
        return NULL;
    }
    return gb_take(b, (size_t)*n);
}

/* Send the frame in b (begun with gb_begin); 1 on success. */
static inline int gb_send(int fd, struct gbuf *b)
{
    if (b->bad || b->len < 8 || b->len - 4 > GSFMU_MAX_FRAME)
        return 0;
    uint32_t n = (uint32_t)(b->len - 4);
    memcpy(b->data, &n, 4);
    size_t off = 0;
    while (off < b->len) {
        ssize_t k = send(fd, b->data + off, b->len - off, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return 0;
        off += (size_t)k;
    }
    return 1;
}

static inline int gb_read_all(int fd, void *p, size_t n)
{
    size_t off = 0;
    while (off < n) {
        ssize_t k = recv(fd, (char *)p + off, n - off, 0);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return 0;               /* EOF: the peer is gone */
        off += (size_t)k;
    }
    return 1;
}

/* Receive one frame into b (read position after the opcode); 1 on success. */
static inline int gb_recv(int fd, struct gbuf *b, uint32_t *op)
{
    uint32_t n;
    b->len = b->pos = 0;
    b->bad = 0;
    if (!gb_read_all(fd, &n, 4) || n < 4 || n > GSFMU_MAX_FRAME || !gb_reserve(b, n))
        return 0;
    if (!gb_read_all(fd, b->data, n))
        return 0;
    b->len = n;
    *op = gb_get_u32(b);
    return 1;
}

#endif
