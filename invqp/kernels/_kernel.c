/* invqp.kernels._kernel: the compiled cycle kernels (forward kinematics and frame jets, distance
 * jets of robot spheres and capsules against balls, invariance functions with the switching
 * policy, the Cartesian impedance law, the implicit nominal step, the QP's analytic fast
 * path). Plain C over the buffer protocol: every array argument is a C-contiguous float64,
 * int64 or bool NumPy array that the Python callers allocate; outputs are written in place.
 * Each entry point states its arguments in one table (an `Arg` per positional argument,
 * in order) that one parser reads: sizes checked against PY_SSIZE_T_MAX before they are
 * multiplied, every integer in its range, every float finite, every array of its type,
 * size and layout, an output overlapping no other argument. Each kernel has a NumPy
 * reference next to its caller (docs/kernel.md lists them) that tests/test_kernels.py
 * compares it with; tests/test_kernel_refusals.py feeds every entry point bad arguments.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

/* ---- arguments: one table per entry point, one parser ------------------------------- */

/* the most array arguments an entry point may have (impedance_at has 25) */
#define MAX_BUFFERS 32

/* the buffers an entry point holds, released together; `arg` and `out` say which argument
 * each one is and whether it is written */
typedef struct {
    Py_buffer b[MAX_BUFFERS];
    Py_ssize_t arg[MAX_BUFFERS];
    int out[MAX_BUFFERS];
    int n;
} Buffers;

static void release(Buffers *bs) {
    for (int i = 0; i < bs->n; i++) PyBuffer_Release(&bs->b[i]);
    bs->n = 0;
}

enum {
    OUT = 1,       /* written: writable, overlapping no other array argument */
    OPTIONAL = 2,  /* None is accepted: the pointer is then NULL */
    NEGATIVE = 4,  /* float64: every entry finite and < 0 */
    POSITIVE = 8,  /* float64: every entry finite and > 0 */
    LENGTH = 16,   /* len() of the argument (its first axis) goes to the field `aux` first */
    SKIP = 32,     /* not read (the pointer is NULL) when the int field `aux` is true */
};

#define NO_DIM ((size_t)-1)

/* One positional argument. kind: 'n' an integer (Py_ssize_t, lo <= value <= hi), 't' a
 * truth value (int), 'f' a finite float (double); arrays: 'd' float64, 'q' int64, 'b'
 * bool or uint8, of scale x dim[0] x dim[1] x dim[2] items (the dims are Py_ssize_t fields
 * of the entry point's argument struct, NO_DIM: 1). `dest` is the offset of the field
 * that receives the value (arrays: the data pointer). */
typedef struct {
    const char *name;
    char kind;
    int flags;
    Py_ssize_t lo, hi;
    Py_ssize_t scale;
    size_t dim[3];
    size_t aux;
    size_t dest;
} Arg;

#define NONE_ {NO_DIM, NO_DIM, NO_DIM}
#define SIZE(T, f, lo_, hi_) {#f, 'n', 0, lo_, hi_, 0, NONE_, 0, offsetof(T, f)}
#define TRUTH(T, f) {#f, 't', 0, 0, 0, 0, NONE_, 0, offsetof(T, f)}
#define REAL(T, f) {#f, 'f', 0, 0, 0, 0, NONE_, 0, offsetof(T, f)}
#define ARRAY(T, f, t, fl, s, d0, d1, d2, aux_) {#f, t, fl, 0, 0, s, {d0, d1, d2}, aux_, offsetof(T, f)}
#define A0(T, f, t, fl, s) ARRAY(T, f, t, fl, s, NO_DIM, NO_DIM, NO_DIM, 0)
#define A1(T, f, t, fl, s, a) ARRAY(T, f, t, fl, s, offsetof(T, a), NO_DIM, NO_DIM, 0)
#define A2(T, f, t, fl, s, a, b) ARRAY(T, f, t, fl, s, offsetof(T, a), offsetof(T, b), NO_DIM, 0)
#define A3(T, f, t, fl, s, a, b, c)                                                          \
    ARRAY(T, f, t, fl, s, offsetof(T, a), offsetof(T, b), offsetof(T, c), 0)
#define COUNT(spec) ((Py_ssize_t)(sizeof(spec) / sizeof(spec[0])))
#define FIELD(base, off, type) ((type *)((char *)(base) + (off)))

static const char *type_name(char kind) {
    return kind == 'd' ? "float64" : kind == 'q' ? "int64" : "bool";
}

/* Pass 1: the arity, every integer, truth value and float of the table, and the lengths
 * (LENGTH) other sizes depend on. Raises TypeError (arity, a non-integer), OverflowError
 * (an integer beyond Py_ssize_t) or ValueError (out of range, not finite). */
static int parse_scalars(const char *fn, PyObject *args, const Arg *spec, Py_ssize_t count,
                         void *base) {
    if (!PyTuple_Check(args) || PyTuple_GET_SIZE(args) != count) {
        PyErr_Format(PyExc_TypeError, "invqp.kernels._kernel.%s takes %zd arguments, got %zd", fn,
                     count, PyTuple_Check(args) ? PyTuple_GET_SIZE(args) : (Py_ssize_t)-1);
        return -1;
    }
    for (Py_ssize_t i = 0; i < count; i++) {
        const Arg *a = spec + i;
        PyObject *o = PyTuple_GET_ITEM(args, i);
        if (a->kind == 'n') {
            Py_ssize_t v = PyNumber_AsSsize_t(o, PyExc_OverflowError);
            if (v == -1 && PyErr_Occurred()) goto named;
            if (v < a->lo || v > a->hi) {
                PyErr_Format(PyExc_ValueError,
                             "invqp.kernels._kernel.%s: argument '%s' (%zd) is %zd, expected an integer "
                             "in %zd..%zd",
                             fn, a->name, i, v, a->lo, a->hi);
                return -1;
            }
            *FIELD(base, a->dest, Py_ssize_t) = v;
        } else if (a->kind == 't') {
            int v = PyObject_IsTrue(o);
            if (v < 0) goto named;
            *FIELD(base, a->dest, int) = v;
        } else if (a->kind == 'f') {
            double v = PyFloat_AsDouble(o);
            if (v == -1.0 && PyErr_Occurred()) goto named;
            if (!isfinite(v)) {
                PyErr_Format(PyExc_ValueError,
                             "invqp.kernels._kernel.%s: argument '%s' (%zd) is %R, expected a finite "
                             "float",
                             fn, a->name, i, o);
                return -1;
            }
            *FIELD(base, a->dest, double) = v;
        } else if (a->flags & LENGTH) {
            Py_ssize_t v = PyObject_Length(o);
            if (v < 0) goto named;
            *FIELD(base, a->aux, Py_ssize_t) = v;
        }
        continue;
    named: { /* the error of Python's conversion, with the argument named */
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyErr_NormalizeException(&type, &value, &tb);
        PyErr_Format(type ? type : PyExc_TypeError, "invqp.kernels._kernel.%s: argument '%s' (%zd): %S",
                     fn, a->name, i, value ? value : Py_None);
        Py_XDECREF(type);
        Py_XDECREF(value);
        Py_XDECREF(tb);
        return -1;
    }
    }
    return 0;
}

/* the item count of an array argument, refused with OverflowError when it or its size in
 * bytes exceeds PY_SSIZE_T_MAX (the dims are >= 0: pass 1 checked their ranges) */
static int items_of(const char *fn, const Arg *a, Py_ssize_t i, const void *base,
                    Py_ssize_t *items) {
    Py_ssize_t x = a->scale, size = a->kind == 'b' ? 1 : 8;
    for (int j = 0; j < 3; j++) {
        if (a->dim[j] == NO_DIM) continue;
        Py_ssize_t f = *FIELD(base, a->dim[j], const Py_ssize_t);
        if (f < 0) {
            PyErr_Format(PyExc_ValueError, "invqp.kernels._kernel.%s: argument '%s' (%zd): negative size",
                         fn, a->name, i);
            return -1;
        }
        if (f != 0 && x > PY_SSIZE_T_MAX / f) goto overflow;
        x *= f;
    }
    if (x > PY_SSIZE_T_MAX / size) goto overflow;
    *items = x;
    return 0;
overflow:
    PyErr_Format(PyExc_OverflowError,
                 "invqp.kernels._kernel.%s: argument '%s' (%zd): the counts given make it larger "
                 "than %zd bytes; expected counts of arrays that fit in memory",
                 fn, a->name, i, (Py_ssize_t)PY_SSIZE_T_MAX);
    return -1;
}

/* Pass 2: every array of the table (after the entry point set the sizes derived from pass
 * 1): its buffer, C-contiguous, of the type and item count stated, writable if an output,
 * the values NEGATIVE or POSITIVE ask for; then no output may overlap another array. A
 * misread array must never become a torque. Raises ValueError (or the buffer protocol's
 * TypeError / BufferError, or OverflowError from items_of); the caller releases `bs`. */
static int parse_arrays(const char *fn, PyObject *args, const Arg *spec, Py_ssize_t count,
                        void *base, Buffers *bs) {
    int first = bs->n;
    for (Py_ssize_t i = 0; i < count; i++) {
        const Arg *a = spec + i;
        if (a->kind != 'd' && a->kind != 'q' && a->kind != 'b') continue;
        PyObject *o = PyTuple_GET_ITEM(args, i);
        void *data = NULL;
        if (((a->flags & SKIP) && *FIELD(base, a->aux, int)) ||
            ((a->flags & OPTIONAL) && o == Py_None)) {
            memcpy(FIELD(base, a->dest, char), &data, sizeof data);
            continue;
        }
        Py_ssize_t items, size = a->kind == 'b' ? 1 : 8;
        if (items_of(fn, a, i, base, &items) < 0) return -1;
        if (bs->n >= MAX_BUFFERS) {
            PyErr_Format(PyExc_SystemError, "invqp.kernels._kernel.%s: more than %d array arguments", fn,
                         MAX_BUFFERS);
            return -1;
        }
        Py_buffer *b = &bs->b[bs->n];
        int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | ((a->flags & OUT) ? PyBUF_WRITABLE : 0);
        if (PyObject_GetBuffer(o, b, flags) < 0) {
            PyObject *type, *value, *tb;
            PyErr_Fetch(&type, &value, &tb);
            PyErr_NormalizeException(&type, &value, &tb);
            PyErr_Format(type ? type : PyExc_TypeError,
                         "invqp.kernels._kernel.%s: argument '%s' (%zd): %S", fn, a->name, i,
                         value ? value : Py_None);
            Py_XDECREF(type);
            Py_XDECREF(value);
            Py_XDECREF(tb);
            return -1;
        }
        bs->arg[bs->n] = i;
        bs->out[bs->n] = (a->flags & OUT) != 0;
        bs->n++;
        const char *fmt = b->format ? b->format : "B";
        if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
        int ok = fmt[0] != '\0' && fmt[1] == '\0' && b->itemsize == size;
        if (a->kind == 'd') ok = ok && fmt[0] == 'd';
        else if (a->kind == 'q') ok = ok && (fmt[0] == 'q' || fmt[0] == 'l');
        else ok = ok && (fmt[0] == '?' || fmt[0] == 'B');
        if (!ok || b->len != items * size) {
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.%s: argument '%s' (%zd) is %zd bytes of format '%s', "
                         "expected %zd items of %s",
                         fn, a->name, i, b->len, b->format ? b->format : "B", items,
                         type_name(a->kind));
            return -1;
        }
        if (a->flags & (NEGATIVE | POSITIVE)) {
            const double *v = b->buf;
            for (Py_ssize_t j = 0; j < items; j++) {
                int good = (a->flags & NEGATIVE) ? v[j] < 0.0 : v[j] > 0.0;
                if (!good || !isfinite(v[j])) {
                    PyObject *x = PyFloat_FromDouble(v[j]);
                    PyErr_Format(PyExc_ValueError,
                                 "invqp.kernels._kernel.%s: argument '%s' (%zd): entry %zd is %R, "
                                 "expected finite and %s 0",
                                 fn, a->name, i, j, x ? x : Py_None,
                                 (a->flags & NEGATIVE) ? "<" : ">");
                    Py_XDECREF(x);
                    return -1;
                }
            }
        }
        memcpy(FIELD(base, a->dest, char), &b->buf, sizeof b->buf);
    }
    for (int j = first; j < bs->n; j++) {
        if (!bs->out[j] || bs->b[j].len == 0) continue;
        const char *lo = bs->b[j].buf, *hi = lo + bs->b[j].len;
        for (int l = first; l < bs->n; l++) {
            const char *lo2 = bs->b[l].buf, *hi2 = lo2 + bs->b[l].len;
            if (l == j || bs->b[l].len == 0 || hi2 <= lo || hi <= lo2) continue;
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.%s: output '%s' (%zd) overlaps argument '%s' (%zd): "
                         "expected arrays of their own",
                         fn, spec[bs->arg[j]].name, bs->arg[j], spec[bs->arg[l]].name,
                         bs->arg[l]);
            return -1;
        }
    }
    return 0;
}

static inline void cross(const double *a, const double *b, double *out) {
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x; out[1] = y; out[2] = z;
}

/* spatial motion cross product (v, w) x (v', w') = (w x v' + v x w', w x w') */
static inline void mcross(const double *x, const double *y, double *out) {
    double a[3], b[3], c[3];
    cross(x + 3, y, a);
    cross(x, y + 3, b);
    cross(x + 3, y + 3, c);
    for (int i = 0; i < 3; i++) { out[i] = a[i] + b[i]; out[3 + i] = c[i]; }
}

/* Forward kinematics of a chain or tree of 1-dof joints, in velocity-index order (parents
 * first): joint k has parent column parent[k] (-1: the universe), a placement (jR, jt) in
 * its parent's frame, and moves about (kind 0, revolute) or along (kind 1, prismatic) the
 * unit axis[k] of its own frame. Writes the world placements (R (n, 3, 3), t (n, 3)) and
 * the world joint columns S (n, 6) = (t x a, a) or (a, 0), a = R axis (Pinocchio's WORLD
 * Jacobian). */
static void fk(Py_ssize_t n, const double *q, const long long *parent, const long long *kind,
               const double *jR, const double *jt, const double *axis, double *R, double *t,
               double *S) {
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *a = axis + 3 * k, *Rp = jR + 9 * k, *tp = jt + 3 * k;
        double B[9], P[3]; /* parent placement times the joint placement */
        if (parent[k] < 0) {
            memcpy(B, Rp, sizeof B);
            memcpy(P, tp, sizeof P);
        } else {
            const double *R0 = R + 9 * parent[k], *t0 = t + 3 * parent[k];
            for (int i = 0; i < 3; i++) {
                P[i] = t0[i];
                for (int j = 0; j < 3; j++) {
                    P[i] += R0[3 * i + j] * tp[j];
                    B[3 * i + j] = R0[3 * i] * Rp[j] + R0[3 * i + 1] * Rp[3 + j] +
                                   R0[3 * i + 2] * Rp[6 + j];
                }
            }
        }
        double aw[3];
        for (int i = 0; i < 3; i++) aw[i] = B[3 * i] * a[0] + B[3 * i + 1] * a[1] + B[3 * i + 2] * a[2];
        double *Rk = R + 9 * k, *tk = t + 3 * k, *Sk = S + 6 * k;
        if (kind[k] == 0) { /* Rodrigues: Rot(a, q) = c I + s [a]x + (1 - c) a a^T */
            double c = cos(q[k]), sn = sin(q[k]), v = 1.0 - c;
            double X[9] = {c + v * a[0] * a[0], v * a[0] * a[1] - sn * a[2], v * a[0] * a[2] + sn * a[1],
                           v * a[1] * a[0] + sn * a[2], c + v * a[1] * a[1], v * a[1] * a[2] - sn * a[0],
                           v * a[2] * a[0] - sn * a[1], v * a[2] * a[1] + sn * a[0], c + v * a[2] * a[2]};
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    Rk[3 * i + j] = B[3 * i] * X[j] + B[3 * i + 1] * X[3 + j] + B[3 * i + 2] * X[6 + j];
            memcpy(tk, P, 3 * sizeof(double));
            cross(tk, aw, Sk);
            memcpy(Sk + 3, aw, 3 * sizeof(double));
        } else {
            memcpy(Rk, B, 9 * sizeof(double));
            for (int i = 0; i < 3; i++) { tk[i] = P[i] + aw[i] * q[k]; Sk[i] = aw[i]; Sk[3 + i] = 0.0; }
        }
    }
}

/* The chain tables of fk (parent, kind, jR, jt, axis): five consecutive arguments of an
 * entry point whose argument struct has them as fields, and a field n. */
typedef struct {
    const long long *parent, *kind;
    const double *jR, *jt, *axis;
} Chain;

#define CHAIN_FIELDS                                                                         \
    const long long *parent, *kind;                                                          \
    const double *jR, *jt, *axis
#define CHAIN_ARGS(T)                                                                        \
    A1(T, parent, 'q', 0, 1, n), A1(T, kind, 'q', 0, 1, n), A1(T, jR, 'd', 0, 9, n),         \
        A1(T, jt, 'd', 0, 3, n), A1(T, axis, 'd', 0, 3, n)

/* the chain of entry point fn is parent-first with joint kinds 0 or 1, else ValueError */
static int chain_check(const char *fn, Py_ssize_t n, const long long *parent,
                       const long long *kind) {
    for (Py_ssize_t k = 0; k < n; k++) {
        if (parent[k] >= k || parent[k] < -1 || kind[k] < 0 || kind[k] > 1) {
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.%s: joint %zd has parent %lld and kind %lld, expected "
                         "joints in parent-first order (-1 <= parent < index) of kind 0 or 1",
                         fn, k, parent[k], kind[k]);
            return -1;
        }
    }
    return 0;
}

/* frame_jets(n, F, degree, q, dq, ddq, dddq, parent, kind, jR, jt, axis, W, rows, PR, Pt,
 *            support, Minv, position, rotation, lin, ang, input_lin, input_ang)
 * Chain tables as fk; W: (n, n) joint supports; rows: (F,) 0 = universe, k + 1 = joint
 * column k; PR (F, 3, 3), Pt (F, 3): frame placement in its joint; support (F, n);
 * Minv (n, n); outputs: position (F, 3), rotation (F, 3, 3), lin and ang
 * (F, degree + 2, 3), input_lin and input_ang (F, 3, n). The equations are those of
 * invqp/robot/kinematics.py (frame_jets). */
typedef struct {
    Py_ssize_t n, F, degree, o;
    const double *q, *dq, *ddq, *dddq;
    CHAIN_FIELDS;
    const double *W;
    const long long *rows;
    const double *PR, *Pt, *support, *Minv;
    double *position, *rotation, *lin, *ang, *input_lin, *input_ang;
} FrameJetsArgs;

#define T FrameJetsArgs
static const Arg frame_jets_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, F, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1),
    A1(T, q, 'd', 0, 1, n), A1(T, dq, 'd', 0, 1, n), A1(T, ddq, 'd', 0, 1, n),
    A1(T, dddq, 'd', 0, 1, n), CHAIN_ARGS(T), A2(T, W, 'd', 0, 1, n, n),
    A1(T, rows, 'q', 0, 1, F), A1(T, PR, 'd', 0, 9, F), A1(T, Pt, 'd', 0, 3, F),
    A2(T, support, 'd', 0, 1, F, n), A2(T, Minv, 'd', 0, 1, n, n),
    A1(T, position, 'd', OUT, 3, F), A1(T, rotation, 'd', OUT, 9, F),
    A2(T, lin, 'd', OUT, 3, F, o), A2(T, ang, 'd', OUT, 3, F, o),
    A2(T, input_lin, 'd', OUT, 3, F, n), A2(T, input_ang, 'd', OUT, 3, F, n),
};
#undef T

static PyObject *frame_jets(PyObject *self, PyObject *args) {
    static const char *fn = "frame_jets";
    FrameJetsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, frame_jets_spec, COUNT(frame_jets_spec), &x) < 0) return NULL;
    x.o = x.degree + 2;
    if (parse_arrays(fn, args, frame_jets_spec, COUNT(frame_jets_spec), &x, &bs) < 0 ||
        chain_check(fn, x.n, x.parent, x.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Chain ch = {x.parent, x.kind, x.jR, x.jt, x.axis};
    Py_ssize_t n = x.n, F = x.F, degree = x.degree;
    int o = (int)x.o;
    const double *q = x.q, *dq = x.dq, *ddq = x.ddq, *dddq = x.dddq, *W = x.W;
    const long long *rows = x.rows;
    const double *PR = x.PR, *Pt = x.Pt, *sup = x.support, *Minv = x.Minv;
    double *pos = x.position, *rot = x.rotation, *lin = x.lin, *ang = x.ang;
    double *ilin = x.input_lin, *iang = x.input_ang;
    for (Py_ssize_t f = 0; f < F; f++) {
        if (rows[f] < 0 || rows[f] > n) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.frame_jets: rows[%zd] is %lld, expected 0..n = 0..%zd", f,
                         rows[f], n);
            return NULL;
        }
    }
    double Rj[64 * 9], tj[64 * 3], Jc[64 * 6];
    fk(n, q, ch.parent, ch.kind, ch.jR, ch.jt, ch.axis, Rj, tj, Jc);
    const double *J = Jc;
    double V[64][6], dS[64][6], A[64][6], ddS[64][6], dA[64][6];
    for (Py_ssize_t k = 0; k < n; k++) {
        for (int i = 0; i < 6; i++) V[k][i] = 0.0;
        for (Py_ssize_t m = 0; m < n; m++) {
            double w = W[k * n + m] * dq[m];
            if (w != 0.0) for (int i = 0; i < 6; i++) V[k][i] += w * J[m * 6 + i];
        }
        mcross(V[k], J + k * 6, dS[k]);
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        for (int i = 0; i < 6; i++) A[k][i] = 0.0;
        for (Py_ssize_t m = 0; m < n; m++) {
            if (W[k * n + m] == 0.0) continue;
            for (int i = 0; i < 6; i++) A[k][i] += ddq[m] * J[m * 6 + i] + dq[m] * dS[m][i];
        }
    }
    if (degree >= 1) {
        for (Py_ssize_t k = 0; k < n; k++) {
            double a[6], b[6];
            mcross(A[k], J + k * 6, a);
            mcross(V[k], dS[k], b);
            for (int i = 0; i < 6; i++) ddS[k][i] = a[i] + b[i];
        }
        for (Py_ssize_t k = 0; k < n; k++) {
            for (int i = 0; i < 6; i++) dA[k][i] = 0.0;
            for (Py_ssize_t m = 0; m < n; m++) {
                if (W[k * n + m] == 0.0) continue;
                for (int i = 0; i < 6; i++)
                    dA[k][i] += dddq[m] * J[m * 6 + i] + 2.0 * ddq[m] * dS[m][i] +
                                dq[m] * ddS[m][i];
            }
        }
    }
    static const double zero[6] = {0, 0, 0, 0, 0, 0};
    static const double eye[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double origin[3] = {0, 0, 0};
    for (Py_ssize_t f = 0; f < F; f++) {
        long long r = rows[f];
        const double *R = r ? Rj + (r - 1) * 9 : eye, *t = r ? tj + (r - 1) * 3 : origin;
        const double *pr = PR + f * 9, *pt = Pt + f * 3;
        double *p = pos + f * 3, *Rf = rot + f * 9;
        for (int i = 0; i < 3; i++) {
            p[i] = t[i];
            for (int j = 0; j < 3; j++) {
                p[i] += R[i * 3 + j] * pt[j];
                double s = 0.0;
                for (int l = 0; l < 3; l++) s += R[i * 3 + l] * pr[l * 3 + j];
                Rf[i * 3 + j] = s;
            }
        }
        const double *v = r ? V[r - 1] : zero, *a = r ? A[r - 1] : zero;
        const double *da = (r && degree >= 1) ? dA[r - 1] : zero;
        double *L = lin + f * o * 3, *G = ang + f * o * 3, c1[3], c2[3], c3[3];
        /* o' = v + w x o */
        cross(v + 3, p, c1);
        for (int i = 0; i < 3; i++) L[i] = v[i] + c1[i];
        /* o'' = a + alpha x o + w x o' */
        cross(a + 3, p, c1);
        cross(v + 3, L, c2);
        for (int i = 0; i < 3; i++) L[3 + i] = a[i] + c1[i] + c2[i];
        for (int i = 0; i < 3; i++) { G[i] = v[3 + i]; G[3 + i] = a[3 + i]; }
        if (degree >= 1) { /* o''' = da + dalpha x o + 2 alpha x o' + w x o'' */
            cross(da + 3, p, c1);
            cross(a + 3, L, c2);
            cross(v + 3, L + 3, c3);
            for (int i = 0; i < 3; i++) {
                L[6 + i] = da[i] + c1[i] + 2.0 * c2[i] + c3[i];
                G[6 + i] = da[3 + i];
            }
        }
        /* input maps: (J_lin + J_ang x o) and J_ang on the support, times M^-1 */
        double cl[3][64], ca[3][64];
        const double *sf = sup + f * n;
        for (Py_ssize_t j = 0; j < n; j++) {
            const double *S = J + j * 6;
            double c[3];
            cross(S + 3, p, c);
            for (int i = 0; i < 3; i++) {
                cl[i][j] = sf[j] * (S[i] + c[i]);
                ca[i][j] = sf[j] * S[3 + i];
            }
        }
        double *IL = ilin + f * 3 * n, *IA = iang + f * 3 * n;
        for (int i = 0; i < 3; i++) {
            for (Py_ssize_t c = 0; c < n; c++) { IL[i * n + c] = 0.0; IA[i * n + c] = 0.0; }
            for (Py_ssize_t j = 0; j < n; j++) {
                double x = cl[i][j], y = ca[i][j];
                if (x == 0.0 && y == 0.0) continue;
                const double *mrow = Minv + j * n;
                for (Py_ssize_t c = 0; c < n; c++) {
                    IL[i * n + c] += x * mrow[c];
                    IA[i * n + c] += y * mrow[c];
                }
            }
        }
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* The six frame arrays (position, rotation, lin, ang, input_lin, input_ang) as frame_jets
 * writes them: six consecutive arguments of an entry point whose argument struct has them
 * as fields and the fields F (read from len(position)), n and o (orders). */
#define FRAME_FIELDS const double *position, *rotation, *lin, *ang, *input_lin, *input_ang
#define FRAME_ARGS(T)                                                                        \
    ARRAY(T, position, 'd', LENGTH, 3, offsetof(T, F), NO_DIM, NO_DIM, offsetof(T, F)),      \
        A1(T, rotation, 'd', 0, 9, F), A2(T, lin, 'd', 0, 3, F, o), A2(T, ang, 'd', 0, 3, F, o), \
        A2(T, input_lin, 'd', 0, 3, F, n), A2(T, input_ang, 'd', 0, 3, F, n)

/* Origin o, Jacobian J_o (3, n) and its rate (3, n) of one frame (joint row `r`, origin
 * `pt` in the joint frame, support `sf`), from the joint placements, columns and link
 * twists of fk: see frame_motion. */
static void motion_core(Py_ssize_t n, long long r, const double *pt, const double *sf,
                        const double *Rj, const double *tj, const double *J, double V[][6],
                        double dS[][6], double *p, double *Jo, double *dJo) {
    double v[6] = {0, 0, 0, 0, 0, 0}, dp[3], c[3], c2[3];
    if (r) {
        const double *R = Rj + 9 * (r - 1), *t = tj + 3 * (r - 1);
        for (int i = 0; i < 3; i++)
            p[i] = t[i] + R[3 * i] * pt[0] + R[3 * i + 1] * pt[1] + R[3 * i + 2] * pt[2];
        memcpy(v, V[r - 1], sizeof v);
    } else {
        memcpy(p, pt, 3 * sizeof(double));
    }
    cross(v + 3, p, c);
    for (int i = 0; i < 3; i++) dp[i] = v[i] + c[i];
    for (Py_ssize_t j = 0; j < n; j++) {
        const double *S = J + 6 * j, *Dj = dS[j];
        cross(S + 3, p, c);
        for (int i = 0; i < 3; i++) Jo[i * n + j] = sf[j] * (S[i] + c[i]);
        cross(Dj + 3, p, c);
        cross(S + 3, dp, c2);
        for (int i = 0; i < 3; i++) dJo[i * n + j] = sf[j] * (Dj[i] + c[i] + c2[i]);
    }
}

/* link twists V (n, 6) and column rates dS = V x_m S of a parent-first chain */
static void twists(Py_ssize_t n, const double *dq, const long long *parent, const double *J,
                   double V[][6], double dS[][6]) {
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *Vp = parent[k] < 0 ? NULL : V[parent[k]];
        for (int i = 0; i < 6; i++) V[k][i] = (Vp ? Vp[i] : 0.0) + J[6 * k + i] * dq[k];
        mcross(V[k], J + 6 * k, dS[k]);
    }
}

/* frame_motion(n, F, q, dq, parent, kind, jR, jt, axis, rows, PR, Pt, support, position,
 *              jacobian, jacobian_rate)
 * For F frames: the origin o (F, 3) [m], its Jacobian J_o = J_lin + J_ang x o on the
 * link's support (F, 3, n) and the rate dJ_o/dt (F, 3, n), d/dt of each column:
 * dS_lin + dS_ang x o + S_ang x do/dt with dS_k = V_k x_m S_k. Tables as frame_jets. */
typedef struct {
    Py_ssize_t n, F;
    const double *q, *dq;
    CHAIN_FIELDS;
    const long long *rows;
    const double *PR, *Pt, *support;
    double *position, *jacobian, *jacobian_rate;
} FrameMotionArgs;

#define T FrameMotionArgs
static const Arg frame_motion_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, F, 0, PY_SSIZE_T_MAX), A1(T, q, 'd', 0, 1, n),
    A1(T, dq, 'd', 0, 1, n), CHAIN_ARGS(T), A1(T, rows, 'q', 0, 1, F), A1(T, PR, 'd', 0, 9, F),
    A1(T, Pt, 'd', 0, 3, F), A2(T, support, 'd', 0, 1, F, n), A1(T, position, 'd', OUT, 3, F),
    A2(T, jacobian, 'd', OUT, 3, F, n), A2(T, jacobian_rate, 'd', OUT, 3, F, n),
};
#undef T

static PyObject *frame_motion(PyObject *self, PyObject *args) {
    static const char *fn = "frame_motion";
    FrameMotionArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, frame_motion_spec, COUNT(frame_motion_spec), &x) < 0)
        return NULL;
    if (parse_arrays(fn, args, frame_motion_spec, COUNT(frame_motion_spec), &x, &bs) < 0 ||
        chain_check(fn, x.n, x.parent, x.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Chain ch = {x.parent, x.kind, x.jR, x.jt, x.axis};
    Py_ssize_t n = x.n, F = x.F;
    const double *q = x.q, *dq = x.dq;
    const long long *rows = x.rows;
    const double *Pt = x.Pt, *sup = x.support;
    double *pos = x.position, *jac = x.jacobian, *djac = x.jacobian_rate;
    for (Py_ssize_t f = 0; f < F; f++) {
        if (rows[f] < 0 || rows[f] > n) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.frame_motion: rows[%zd] is %lld, expected 0..n = 0..%zd",
                         f, rows[f], n);
            return NULL;
        }
    }
    double Rj[64 * 9], tj[64 * 3], J[64 * 6], V[64][6], dS[64][6];
    fk(n, q, ch.parent, ch.kind, ch.jR, ch.jt, ch.axis, Rj, tj, J);
    twists(n, dq, ch.parent, J, V, dS);
    for (Py_ssize_t f = 0; f < F; f++)
        motion_core(n, rows[f], Pt + 3 * f, sup + f * n, Rj, tj, J, V, dS, pos + 3 * f,
                    jac + f * 3 * n, djac + f * 3 * n);
    release(&bs);
    Py_RETURN_NONE;
}

/* jets of a vector s fixed on a link (world offset s, angular jets w, dw, ddw of G):
 * s, ds = w x s, dds = dw x s + w x (w x s), ddds = ddw x s + 2 dw x (w x s) + w x (dw x s)
 * + w x (w x (w x s)); written to out[0..degree + 2] (degree 0 or 1). */
static void rigid_jets(const double *s, const double *G, int degree, double out[4][3]) {
    const double *w = G, *dw = G + 3;
    double ws[3], dws[3], wws[3], t1[3], t2[3], t3[3], t4[3];
    cross(w, s, ws);
    cross(dw, s, dws);
    cross(w, ws, wws);
    for (int a = 0; a < 3; a++) {
        out[0][a] = s[a];
        out[1][a] = ws[a];
        out[2][a] = dws[a] + wws[a];
    }
    if (degree >= 1) {
        cross(G + 6, s, t1);
        cross(dw, ws, t2);
        cross(w, dws, t3);
        cross(w, wws, t4);
        for (int a = 0; a < 3; a++) out[3][a] = t1[a] + 2.0 * t2[a] + t3[a] + t4[a];
    }
}

/* distance jets of a vector jet e (m = 0..od-1) into out (od,): the sphere kernel's */
static double norm_jets(double e[4][3], int od, double *out, double nrm[3]) {
    double d = sqrt(e[0][0] * e[0][0] + e[0][1] * e[0][1] + e[0][2] * e[0][2]);
    double dn = d > 1e-12 ? d : 1e-12, inv_d = 1.0 / (d > 1e-12 ? d : 1.0);
    for (int a = 0; a < 3; a++) nrm[a] = e[0][a] / dn;
    double dots[4];
    for (int m = 0; m < od; m++) dots[m] = nrm[0] * e[m][0] + nrm[1] * e[m][1] + nrm[2] * e[m][2];
    double e11 = e[1][0] * e[1][0] + e[1][1] * e[1][1] + e[1][2] * e[1][2];
    out[0] = d;
    out[1] = dots[1];
    out[2] = dots[2] + (e11 - dots[1] * dots[1]) * inv_d;
    if (od > 3) {
        double e12 = e[1][0] * e[2][0] + e[1][1] * e[2][1] + e[1][2] * e[2][2];
        out[3] = dots[3] + 3.0 * (e12 - out[1] * out[2]) * inv_d;
    }
    return d;
}

/* A point p = o + s of a link (frame origin o with the frame's rows of pos, L, G, BL, BA;
 * world offset s) against an obstacle point c (ob: c and its rates): the distance jets of
 * |p - c| into out (od,) and the input row n.(B_lin + B_ang x s) into row (n,); returns d. */
static double point_ball(Py_ssize_t n, int degree, const double *o, const double *L,
                         const double *G, const double *BL, const double *BA, const double *s,
                         const double *ob, double *out, double *row) {
    int od = degree + 3;
    double sj[4][3], e[4][3], nrm[3], sn[3];
    rigid_jets(s, G, degree, sj);
    for (int a = 0; a < 3; a++) e[0][a] = o[a] + sj[0][a] - ob[a];
    for (int m = 1; m < od; m++)
        for (int a = 0; a < 3; a++) e[m][a] = L[3 * (m - 1) + a] + sj[m][a] - ob[3 * m + a];
    double d = norm_jets(e, od, out, nrm);
    /* row: n^T (B_lin + B_ang x s) = n^T B_lin + (s x n)^T B_ang */
    cross(s, nrm, sn);
    for (Py_ssize_t c = 0; c < n; c++)
        row[c] = nrm[0] * BL[c] + nrm[1] * BL[n + c] + nrm[2] * BL[2 * n + c] + sn[0] * BA[c] +
                 sn[1] * BA[n + c] + sn[2] * BA[2 * n + c];
    return d;
}

/* sphere_pairs(n, k, degree, pos, rot, lin, ang, ilin, iang, rows, local, obs, pair_obs,
 *              dd, input_rows, offset)
 * Robot spheres (centre: `local` (k, 3) in the frame `rows[i]`) against obstacle points
 * (obs (O, degree + 3, 3): position and derivatives; pair_obs (k,)): centre distance d and
 * its derivatives up to order degree + 2, the last one its drift, into dd (k, degree + 3),
 * and the input row into input_rows (k, n). Frame arrays as frame_jets writes them.
 * With `offset` (k,) (None: the distances themselves) it writes the constraint
 * h = offset - d instead: every derivative and the row change sign. */
typedef struct {
    Py_ssize_t n, k, degree, F, O, o, od;
    FRAME_FIELDS;
    const long long *rows;
    const double *local, *obs;
    const long long *pair_obs;
    double *dd, *input_rows;
    const double *offset;
} SpherePairsArgs;

#define T SpherePairsArgs
static const Arg sphere_pairs_spec[] = {
    SIZE(T, n, 1, PY_SSIZE_T_MAX), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1),
    FRAME_ARGS(T), A1(T, rows, 'q', 0, 1, k), A1(T, local, 'd', 0, 3, k),
    ARRAY(T, obs, 'd', LENGTH, 3, offsetof(T, O), offsetof(T, od), NO_DIM, offsetof(T, O)),
    A1(T, pair_obs, 'q', 0, 1, k), A2(T, dd, 'd', OUT, 1, k, od),
    A2(T, input_rows, 'd', OUT, 1, k, n), A1(T, offset, 'd', OPTIONAL, 1, k),
};
#undef T

static PyObject *sphere_pairs(PyObject *self, PyObject *args) {
    static const char *fn = "sphere_pairs";
    SpherePairsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, sphere_pairs_spec, COUNT(sphere_pairs_spec), &x) < 0)
        return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, sphere_pairs_spec, COUNT(sphere_pairs_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, degree = x.degree, F = x.F, O = x.O;
    int o = (int)x.o, od = (int)x.od;
    const double *pos = x.position, *rot = x.rotation, *lin = x.lin, *ang = x.ang;
    const double *ilin = x.input_lin, *iang = x.input_ang;
    const long long *rows = x.rows, *pobs = x.pair_obs;
    const double *local = x.local, *obs = x.obs, *offset = x.offset;
    double *dd = x.dd, *irow = x.input_rows;
    double sign = offset ? -1.0 : 1.0;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (rows[i] < 0 || rows[i] >= F || pobs[i] < 0 || pobs[i] >= O) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.sphere_pairs: pair %zd has frame row %lld and obstacle "
                         "%lld, expected 0..%zd and 0..%zd",
                         i, rows[i], pobs[i], F - 1, O - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t f = rows[i];
        const double *R = rot + f * 9, *loc = local + i * 3;
        double sw[3], *out = dd + i * od, *row = irow + i * n;
        for (int a = 0; a < 3; a++)
            sw[a] = R[a * 3] * loc[0] + R[a * 3 + 1] * loc[1] + R[a * 3 + 2] * loc[2];
        point_ball(n, (int)degree, pos + f * 3, lin + f * o * 3, ang + f * o * 3,
                   ilin + f * 3 * n, iang + f * 3 * n, sw, obs + pobs[i] * od * 3, out, row);
        if (sign < 0.0)
            for (Py_ssize_t c = 0; c < n; c++) row[c] = -row[c];
        if (offset) {
            for (int m = 0; m < od; m++) out[m] = -out[m];
            out[0] += offset[i];
        }
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* capsule_balls(n, k, degree, pos, rot, lin, ang, ilin, iang, rows, centre, axis, half,
 *               radius, obs, pair_obs, dd, input_rows, kind)
 * Capsule bodies (core centre `centre` (k, 3) and unit axis `axis` (k, 3) in the frame
 * rows[i], core half-length half (k,), capsule radius + ball radius radius (k,)) against
 * ball centres (obs, pair_obs as sphere_pairs). Where the ball centre is beside the core
 * (|(c - a).u| < half - 1e-6) the distance to the core line, with the closest point sliding:
 * w = c - a, s = w.u, e = w - s u (and their rates by Leibniz); beyond an end, the distance
 * to that end point. Writes dd (k, degree + 3), input_rows (k, n) and kind (k,) int64:
 * 1 line, 0 end point, -1 the ball centre on the core (within 1 nm: no direction to the
 * core; left to the caller). Overlapping shapes are fine: the distance is the core's.
 * `radius` is not read (the caller adds it). Frame arrays as frame_jets writes them. */
typedef struct {
    Py_ssize_t n, k, degree, F, O, o, od;
    FRAME_FIELDS;
    const long long *rows;
    const double *centre, *axis, *half, *radius, *obs;
    const long long *pair_obs;
    double *dd, *input_rows;
    long long *kind;
} CapsuleBallsArgs;

#define T CapsuleBallsArgs
static const Arg capsule_balls_spec[] = {
    SIZE(T, n, 1, PY_SSIZE_T_MAX), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1),
    FRAME_ARGS(T), A1(T, rows, 'q', 0, 1, k), A1(T, centre, 'd', 0, 3, k),
    A1(T, axis, 'd', 0, 3, k), A1(T, half, 'd', 0, 1, k), A1(T, radius, 'd', 0, 1, k),
    ARRAY(T, obs, 'd', LENGTH, 3, offsetof(T, O), offsetof(T, od), NO_DIM, offsetof(T, O)),
    A1(T, pair_obs, 'q', 0, 1, k), A2(T, dd, 'd', OUT, 1, k, od),
    A2(T, input_rows, 'd', OUT, 1, k, n), A1(T, kind, 'q', OUT, 1, k),
};
#undef T

static PyObject *capsule_balls(PyObject *self, PyObject *args) {
    static const char *fn = "capsule_balls";
    CapsuleBallsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, capsule_balls_spec, COUNT(capsule_balls_spec), &x) < 0)
        return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, capsule_balls_spec, COUNT(capsule_balls_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, degree = x.degree, F = x.F, O = x.O;
    int o = (int)x.o, od = (int)x.od;
    const double *pos = x.position, *rot = x.rotation, *lin = x.lin, *ang = x.ang;
    const double *ilin = x.input_lin, *iang = x.input_ang;
    const long long *rows = x.rows, *pobs = x.pair_obs;
    const double *centre = x.centre, *axis = x.axis, *half = x.half, *obs = x.obs;
    double *dd = x.dd, *irow = x.input_rows;
    long long *kind = x.kind;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (rows[i] < 0 || rows[i] >= F || pobs[i] < 0 || pobs[i] >= O) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.capsule_balls: pair %zd has frame row %lld and obstacle "
                         "%lld, expected 0..%zd and 0..%zd",
                         i, rows[i], pobs[i], F - 1, O - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t f = rows[i];
        const double *R = rot + f * 9, *L = lin + f * o * 3, *G = ang + f * o * 3;
        const double *ob = obs + pobs[i] * od * 3;
        const double *BL = ilin + f * 3 * n, *BA = iang + f * 3 * n;
        double off[3], ax[3], so[4][3], ua[4][3], w[4][3];
        for (int a = 0; a < 3; a++) {
            off[a] = R[a * 3] * centre[3 * i] + R[a * 3 + 1] * centre[3 * i + 1] +
                     R[a * 3 + 2] * centre[3 * i + 2];
            ax[a] = R[a * 3] * axis[3 * i] + R[a * 3 + 1] * axis[3 * i + 1] +
                    R[a * 3 + 2] * axis[3 * i + 2];
        }
        rigid_jets(off, G, (int)degree, so);
        rigid_jets(ax, G, (int)degree, ua);
        /* w = c - a, a = frame origin + off */
        for (int a = 0; a < 3; a++) w[0][a] = ob[a] - pos[f * 3 + a] - so[0][a];
        for (int m = 1; m < od; m++)
            for (int a = 0; a < 3; a++) w[m][a] = ob[3 * m + a] - L[3 * (m - 1) + a] - so[m][a];
        double s0 = w[0][0] * ua[0][0] + w[0][1] * ua[0][1] + w[0][2] * ua[0][2];
        double h = half[i];
        double *out = dd + i * od, *row = irow + i * n, nrm[3];
        /* input rows of the top derivatives: a's (point on the link) and u's (a direction) */
        int line = fabs(s0) < h - 1e-6;
        if (!line) { /* the end point a + sign(s0) h u: a point on the link */
            double sg = s0 >= 0.0 ? h : -h, endo[3];
            for (int a = 0; a < 3; a++) endo[a] = off[a] + sg * ax[a];
            double d = point_ball(n, (int)degree, pos + f * 3, L, G, BL, BA, endo, ob, out, row);
            kind[i] = d > 1e-9 ? 0 : -1;
            continue;
        }
        /* s^(m) = sum_j C(m, j) w^(j) . u^(m - j); e^(m) = w^(m) - sum_j C(m, j) s^(j) u^(m - j) */
        static const double C[4][4] = {{1, 0, 0, 0}, {1, 1, 0, 0}, {1, 2, 1, 0}, {1, 3, 3, 1}};
        double sj[4], e[4][3];
        for (int m = 0; m < od; m++) {
            double t = 0.0;
            for (int j = 0; j <= m; j++)
                t += C[m][j] * (w[j][0] * ua[m - j][0] + w[j][1] * ua[m - j][1] +
                                w[j][2] * ua[m - j][2]);
            sj[m] = t;
            for (int a = 0; a < 3; a++) {
                double v = w[m][a];
                for (int j = 0; j <= m; j++) v -= C[m][j] * sj[j] * ua[m - j][a];
                e[m][a] = v;
            }
        }
        double d = norm_jets(e, od, out, nrm);
        kind[i] = d > 1e-9 ? 1 : -1;
        /* input part of the top derivative: dw = -(B_lin + B_ang x off) (the point a),
         * du = B_ang x u; ds = dw.u + w.du; de = dw - ds u - s du; row = n . de
         *    = n.dw - (n.u) ds - s n.du, with n.u = 0 up to rounding (e is perpendicular) */
        double nu = nrm[0] * ua[0][0] + nrm[1] * ua[0][1] + nrm[2] * ua[0][2];
        /* n.dw = -(n.B_lin + (off x n).B_ang); n.du = (u x n).B_ang; w.dw, w.du likewise */
        double vn[3], un[3], uw[3];
        cross(off, nrm, vn);
        cross(ua[0], nrm, un);
        cross(ua[0], w[0], uw);
        for (Py_ssize_t c = 0; c < n; c++) {
            double bl[3] = {BL[c], BL[n + c], BL[2 * n + c]};
            double ba[3] = {BA[c], BA[n + c], BA[2 * n + c]};
            double n_dw = -(nrm[0] * bl[0] + nrm[1] * bl[1] + nrm[2] * bl[2] +
                            vn[0] * ba[0] + vn[1] * ba[1] + vn[2] * ba[2]);
            double n_du = un[0] * ba[0] + un[1] * ba[1] + un[2] * ba[2];
            /* u.dw = -(u.B_lin + (off x u).B_ang) */
            double ou[3];
            cross(off, ua[0], ou);
            double u_dw = -(ua[0][0] * bl[0] + ua[0][1] * bl[1] + ua[0][2] * bl[2] +
                            ou[0] * ba[0] + ou[1] * ba[1] + ou[2] * ba[2]);
            double w_du = uw[0] * ba[0] + uw[1] * ba[1] + uw[2] * ba[2];
            double ds = u_dw + w_du;
            row[c] = n_dw - nu * ds - sj[0] * n_du;
        }
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* ---- robot spheres against the closest feature of closed-form obstacles -------------- */

/* the shape codes of the pair kernels (shape_codes.py; 5: a convex mesh's hull) and the
 * feature kinds (invqp/geometry/features.py) */
enum {
    SHAPE_SPHERE = 0,
    SHAPE_HALFSPACE = 1,
    SHAPE_BOX = 2,
    SHAPE_CAPSULE = 3,
    SHAPE_CYLINDER = 4,
    SHAPE_CONVEX = 5
};
enum { FEAT_POINT = 0, FEAT_LINE = 1, FEAT_PLANE = 2, FEAT_CIRCLE = 3 };

/* one feature in its shape's frame (LocalFeature) */
typedef struct {
    int kind;
    double point[3], dir[3], radius, circle;
} Feature;

static void set_feature(Feature *f, int kind, double px, double py, double pz, double dx,
                        double dy, double dz, double radius, double circle) {
    f->kind = kind;
    f->point[0] = px; f->point[1] = py; f->point[2] = pz;
    f->dir[0] = dx; f->dir[1] = dy; f->dir[2] = dz;
    f->radius = radius;
    f->circle = circle;
}

/* convex meshes' hulls (MeshPlanes): mesh j has the planes plane_range[j] = (first, count)
 * of normals (p, 3) and offsets (p,) (n.x <= offset inside) and the vertices
 * vertex_range[j] of vertices (nv, 3); a point within tol [m] of a plane is on it */
typedef struct {
    Py_ssize_t m, p, nv;
    const long long *plane_range;
    const double *normals, *offsets;
    const long long *vertex_range;
    const double *vertices;
    double tol;
} Hulls;

static int range_ok(const long long *range, Py_ssize_t j, Py_ssize_t total) {
    long long first = range[2 * j], count = range[2 * j + 1];
    return first >= 0 && count >= 1 && first <= total && count <= total - first;
}

/* 0 when every mesh's ranges lie in the tables, else -1 with ValueError (argument `name`,
 * position `at`, of entry point fn) */
static int hulls_ok(const char *fn, const Hulls *h, const char *name, int at) {
    for (Py_ssize_t j = 0; j < h->m; j++) {
        if (!range_ok(h->plane_range, j, h->p) || !range_ok(h->vertex_range, j, h->nv)) {
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.%s: argument '%s' (%d): mesh %zd has planes "
                         "(%lld, %lld) and vertices (%lld, %lld), expected (first, count >= 1) "
                         "ranges within %zd planes and %zd vertices",
                         fn, name, at, j, h->plane_range[2 * j], h->plane_range[2 * j + 1],
                         h->vertex_range[2 * j], h->vertex_range[2 * j + 1], h->p, h->nv);
            return -1;
        }
    }
    return 0;
}

/* the point of mesh j's hull nearest y (its frame) into x [m]: y itself when inside,
 * else the nearest of the hull's vertices and of y's projections onto its face planes and
 * edge lines (two planes' intersections) that lie in the hull within tol — the closest
 * point is one of them (its active planes are a face, an edge or a vertex's) */
static void hull_nearest(const Hulls *h, long long j, const double *y, double *x) {
    long long first = h->plane_range[2 * j], count = h->plane_range[2 * j + 1];
    const double *N = h->normals, *b = h->offsets;
    double best = INFINITY, c[3];
    int inside = 1;
    for (long long l = first; l < first + count; l++)
        if (N[3 * l] * y[0] + N[3 * l + 1] * y[1] + N[3 * l + 2] * y[2] - b[l] > 0.0) inside = 0;
    if (inside) { memcpy(x, y, 3 * sizeof(double)); return; }
#define HULL_TRY(P)                                                                          \
    do {                                                                                     \
        int in = 1;                                                                          \
        for (long long q = first; q < first + count && in; q++)                              \
            in = N[3 * q] * (P)[0] + N[3 * q + 1] * (P)[1] + N[3 * q + 2] * (P)[2] - b[q] <=   \
                 h->tol;                                                                     \
        double e0 = (P)[0] - y[0], e1 = (P)[1] - y[1], e2 = (P)[2] - y[2];                   \
        double dist = e0 * e0 + e1 * e1 + e2 * e2;                                           \
        if (in && dist < best) { best = dist; memcpy(x, (P), 3 * sizeof(double)); }         \
    } while (0)
    for (long long l = first; l < first + count; l++) {
        const double *n1 = N + 3 * l;
        double g1 = n1[0] * y[0] + n1[1] * y[1] + n1[2] * y[2] - b[l];
        if (g1 <= 0.0) continue;
        for (int a = 0; a < 3; a++) c[a] = y[a] - g1 * n1[a];
        HULL_TRY(c);
        for (long long m = first; m < first + count; m++) {
            if (m == l) continue;
            const double *n2 = N + 3 * m;
            double g2 = n2[0] * y[0] + n2[1] * y[1] + n2[2] * y[2] - b[m];
            double cc = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2], det = 1.0 - cc * cc;
            if (det < 1e-12) continue; /* parallel planes: no edge */
            double l1 = (g1 - cc * g2) / det, l2 = (g2 - cc * g1) / det;
            for (int a = 0; a < 3; a++) c[a] = y[a] - l1 * n1[a] - l2 * n2[a];
            HULL_TRY(c);
        }
    }
    long long vf = h->vertex_range[2 * j], vc = h->vertex_range[2 * j + 1];
    for (long long l = vf; l < vf + vc; l++) HULL_TRY(h->vertices + 3 * l);
#undef HULL_TRY
}

/* the feature of a convex mesh's hull holding the surface point x (MeshPlanes.classify) */
static void mesh_feature(const Hulls *a, long long j, const double *x, Feature *f) {
    long long first = a->plane_range[2 * j], count = a->plane_range[2 * j + 1];
    long long act[2] = {-1, -1}, nact = 0, best = first;
    double best_gap = -INFINITY, gap[2] = {0.0, 0.0};
    for (long long l = first; l < first + count; l++) {
        const double *nl = a->normals + 3 * l;
        double g = nl[0] * x[0] + nl[1] * x[1] + nl[2] * x[2] - a->offsets[l];
        if (g > best_gap) { best_gap = g; best = l; }
        if (fabs(g) < a->tol) {
            if (nact < 2) { act[nact] = l; gap[nact] = g; }
            nact++;
        }
    }
    if (nact == 0) { act[0] = best; gap[0] = best_gap; nact = 1; }
    if (nact == 1) {
        const double *nl = a->normals + 3 * act[0];
        set_feature(f, FEAT_PLANE, x[0] - nl[0] * gap[0], x[1] - nl[1] * gap[0],
                    x[2] - nl[2] * gap[0], nl[0], nl[1], nl[2], 0.0, 0.0);
        return;
    }
    if (nact == 2) { /* the edge: its direction and the point of its line nearest x */
        const double *n1 = a->normals + 3 * act[0], *n2 = a->normals + 3 * act[1];
        double e[3];
        cross(n1, n2, e);
        double norm = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        double c = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2], det = 1.0 - c * c;
        double l1 = (gap[0] - c * gap[1]) / det, l2 = (gap[1] - c * gap[0]) / det;
        set_feature(f, FEAT_LINE, x[0] - l1 * n1[0] - l2 * n2[0], x[1] - l1 * n1[1] - l2 * n2[1],
                    x[2] - l1 * n1[2] - l2 * n2[2], e[0] / norm, e[1] / norm, e[2] / norm, 0.0,
                    0.0);
        return;
    }
    long long vf = a->vertex_range[2 * j], vc = a->vertex_range[2 * j + 1], near = vf;
    double best_d = INFINITY;
    for (long long l = vf; l < vf + vc; l++) {
        const double *v = a->vertices + 3 * l;
        double d0 = v[0] - x[0], d1 = v[1] - x[1], d2 = v[2] - x[2];
        double d = d0 * d0 + d1 * d1 + d2 * d2;
        if (d < best_d) { best_d = d; near = l; }
    }
    const double *v = a->vertices + 3 * near;
    set_feature(f, FEAT_POINT, v[0], v[1], v[2], 0.0, 0.0, 0.0, 0.0, 0.0);
}


/* the robot body's shape for the switch-safe bound of a ball (feature_pairs' `bound`) */
enum { BOUND_NONE = -1, BOUND_BOX = 2, BOUND_CAPSULE = 3, BOUND_CYLINDER = 4, BOUND_MESH = 5 };

/* defined with the jets below: a cylinder rim's exact distance (sphere_features), the band
 * weight of a body or obstacle shape */
static void rim_jets(Py_ssize_t n, int degree, const double *pos, const double *L,
                     const double *G, const double *BL, const double *BA, const double *s,
                     const double *ob, const double *centre, const double *axis, double R,
                     double *out, double *row, double *flat);
static void body_keep(long long bound, const double *size, long long kind_a, const double *y,
                      const double *dy, double band, double *keep, double *rate);

/* The closest feature of obstacle `code` (size, rotation R, centre c) to the point p, y =
 * R^T (p - c) (invqp/geometry/shapes/: Box._fill_features, HalfSpace, Capsule, Cylinder,
 * a convex mesh's hull: mesh `mesh` of h, ConvexMesh._fill_features):
 * a point of it ref, the projector P (I: a point, I - a a^T: a line, n n^T: a plane), the
 * plane's normal n and the obstacle's radius around it [m]; returns 1 for a plane, 2 for a
 * cylinder's rim (ref: the rim's nearest point; the caller takes the exact point-circle
 * distance), else 0. */
static int shape_feature(long long code, const double *size, const Hulls *h, long long mesh,
                         const double *R, const double *c, const double *y, double ref[3],
                         double P[9], double n[3], double *radius) {
    double w[3] = {0.0, 0.0, 0.0}, dir[3] = {0.0, 0.0, 0.0};
    int kind = 0; /* 0 point, 1 line, 2 plane */
    *radius = 0.0;
    if (code == SHAPE_SPHERE) {
        *radius = size[0];
    } else if (code == SHAPE_HALFSPACE) {
        for (int a = 0; a < 3; a++) w[a] = size[3] * size[a];
        for (int a = 0; a < 3; a++) dir[a] = R[3 * a] * size[0] + R[3 * a + 1] * size[1] + R[3 * a + 2] * size[2];
        kind = 2;
    } else if (code == SHAPE_BOX) {
        int outside[3], count = 0;
        for (int a = 0; a < 3; a++) {
            double h = size[a];
            w[a] = y[a] < -h ? -h : (y[a] > h ? h : y[a]);
            outside[a] = fabs(y[a]) > h;
            count += outside[a];
        }
        if (count == 0) { /* inside: the nearest face (the first of equal depths) */
            int axis = 0;
            double best = size[0] - fabs(y[0]);
            for (int a = 1; a < 3; a++)
                if (size[a] - fabs(y[a]) < best) { best = size[a] - fabs(y[a]); axis = a; }
            w[axis] = (y[axis] >= 0.0 ? 1.0 : -1.0) * size[axis];
            outside[axis] = 1;
            count = 1;
        }
        if (count == 1 || count == 2) {
            int axis = 0; /* plane: the one clamped axis; line: the one free axis */
            while (axis < 2 && outside[axis] != (count == 1)) axis++;
            double sg = count == 1 ? (y[axis] >= 0.0 ? 1.0 : -1.0) : 1.0;
            for (int a = 0; a < 3; a++) dir[a] = R[3 * a + axis] * sg;
            kind = count == 1 ? 2 : 1;
        }
    } else if (code == SHAPE_CYLINDER) { /* side (axis, radius), caps (planes), rims */
        double h = size[0], Rc = size[1], rho = hypot(y[0], y[1]), z = y[2];
        int in_z = fabs(z) <= h, in_r = rho <= Rc, cap_nearer = (h - fabs(z)) < (Rc - rho);
        double sg = z >= 0.0 ? 1.0 : -1.0;
        if (in_z && (!in_r || !cap_nearer)) { /* the side */
            for (int a = 0; a < 3; a++) dir[a] = R[3 * a + 2];
            *radius = Rc;
            kind = 1;
        } else if (in_r) { /* a cap */
            w[2] = sg * h;
            for (int a = 0; a < 3; a++) dir[a] = sg * R[3 * a + 2];
            kind = 2;
        } else { /* a rim: its point nearest y */
            w[0] = y[0] / rho * Rc;
            w[1] = y[1] / rho * Rc;
            w[2] = sg * h;
            kind = 3;
        }
    } else if (code == SHAPE_CONVEX) { /* the hull's feature holding its point nearest y */
        double x[3];
        Feature f;
        hull_nearest(h, mesh, y, x);
        mesh_feature(h, mesh, x, &f);
        memcpy(w, f.point, sizeof w);
        for (int a = 0; a < 3; a++) dir[a] = R[3 * a] * f.dir[0] + R[3 * a + 1] * f.dir[1] + R[3 * a + 2] * f.dir[2];
        kind = f.kind == FEAT_PLANE ? 2 : f.kind == FEAT_LINE ? 1 : 0;
    } else { /* capsule: the core segment along z */
        double hz = size[0];
        w[2] = y[2] < -hz ? -hz : (y[2] > hz ? hz : y[2]);
        *radius = size[1];
        if (fabs(y[2]) < hz) {
            for (int a = 0; a < 3; a++) dir[a] = R[3 * a + 2];
            kind = 1;
        }
    }
    for (int a = 0; a < 3; a++)
        ref[a] = c[a] + (w[0] * R[3 * a] + w[1] * R[3 * a + 1] + w[2] * R[3 * a + 2]);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            P[3 * i + j] = kind == 0 || kind == 3 ? (i == j)
                           : kind == 1            ? (i == j) - dir[i] * dir[j]
                                                  : dir[i] * dir[j];
    memcpy(n, dir, 3 * sizeof(double));
    return kind == 2 ? 1 : kind == 3 ? 2 : 0;
}

/* the band profile g(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 on [0, 1] (1 beyond) and g' at
 * x = delta / band, and delta's rate (switch_band.py) */
static void band_term(double delta, double rate, double band, double *g, double *dg) {
    double x = delta / band, c = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
    *g = c * c * c * c * (35.0 - 84.0 * c + 70.0 * c * c - 20.0 * c * c * c);
    *dg = x < 1.0 ? 140.0 * c * c * c * (1.0 - c) * (1.0 - c) * (1.0 - c) * rate / band : 0.0;
}

/* ||x| - h| and its rate, of x with rate dx (Shape.region_boundaries: abs_rate twice) */
static void boundary(double x, double dx, double h, double *delta, double *rate) {
    double a = fabs(x), ra = (x >= 0.0 ? 1.0 : -1.0) * dx;
    *delta = fabs(a - h);
    *rate = (a - h >= 0.0 ? 1.0 : -1.0) * ra;
}

/* kappa and its rate of a point y (velocity dy) in a box's or capsule's frame: the product
 * of g over the boundaries of its region (switch_band.keep_weight) */
static void keep_weight(long long code, const double *size, const double *y, const double *dy,
                        double band, double *keep, double *rate) {
    double g[3], dg[3];
    int m = 0;
    if (band <= 0.0) { *keep = 0.0; *rate = 0.0; return; }
    if (code == SHAPE_BOX) {
        for (int i = 0; i < 3; i++) {
            double dl, rl;
            boundary(y[i], dy[i], size[i], &dl, &rl);
            band_term(dl, rl, band, g + i, dg + i);
        }
        m = 3;
    } else {
        double dl, rl;
        boundary(y[2], dy[2], size[0], &dl, &rl);
        band_term(dl, rl, band, g, dg);
        m = 1;
    }
    double k = 1.0, r = 0.0;
    for (int i = 0; i < m; i++) k *= g[i];
    for (int i = 0; i < m; i++) {
        double others = 1.0;
        for (int j = 0; j < m; j++)
            if (j != i) others *= g[j];
        r += dg[i] * others;
    }
    *keep = k;
    *rate = r;
}

/* sphere_features(n, k, degree, pos, rot, lin, ang, ilin, iang, rows, local, obs, pair_obs,
 *                 shape, size, orient, mesh, m, plane_range, p, normals, offsets,
 *                 vertex_range, nv, vertices, tol, safe, band, dd, input_rows, radius)
 * Robot spheres (centre p: `local` (k, 3) in the frame rows[i]) against the closest feature
 * of obstacles of closed form (obs, pair_obs as sphere_pairs): shape (O,) int64, 0 sphere
 * (size[0] its radius), 1 half-space (size: the unit normal in its frame and the offset
 * [m]), 2 box (size: the half sides [m]), 3 capsule (size: the core's half-length and the
 * radius [m]), 5 a convex mesh (mesh[j] its hull in the tables m ... tol: Hulls; the hull's
 * point nearest p found here, its feature as MeshPlanes.classify names it); size (O, 4);
 * orient (O, 3, 3) the obstacle's rotation R. The feature
 * (shape_feature) gives ref, the projector P and, for planes, the normal n:
 * e = P (p - ref), e^(m) = P (p^(m) - c^(m)) (the feature translates with the obstacle);
 * d = |e| (kappa = 1) or n.e (a plane, kappa = 0), n = e / d;
 * dd = d, n.e', n.e'' + kappa (|e'|^2 - d'^2) / d, n.e''' + 3 kappa (e'.e'' - d' d'') / d
 * (the last the drift), row n^T (B_lin + B_ang x s). With `safe` (degree 1, switch-safe)
 * the pairs of boxes, capsules and cylinders blend d'' and d''' towards the curvature-free (meshes: all of it)
 * n.e'', n.e''' + kappa (e'.e'' - d' n.e'') / d by the band weight kappa(y) of width
 * band [m] (switch_band.py, PairTables._blend). Writes dd (k, degree + 3), input_rows
 * (k, n), radius (k,) the obstacle's radius around its feature [m]. The NumPy reference is
 * SpherePath._sphere_jets_reference. */
typedef struct {
    Py_ssize_t n, k, degree, F, O, o, od;
    FRAME_FIELDS;
    const long long *rows;
    const double *local, *obs;
    const long long *pair_obs, *shape;
    const double *size, *orient;
    const long long *mesh;
    Py_ssize_t m, p, nv;
    const long long *plane_range;
    const double *normals, *offsets;
    const long long *vertex_range;
    const double *vertices;
    double tol;
    int safe;
    double band;
    double *dd, *input_rows, *radius;
} SphereFeaturesArgs;

#define T SphereFeaturesArgs
static const Arg sphere_features_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1),
    FRAME_ARGS(T), A1(T, rows, 'q', 0, 1, k), A1(T, local, 'd', 0, 3, k),
    ARRAY(T, obs, 'd', LENGTH, 3, offsetof(T, O), offsetof(T, od), NO_DIM, offsetof(T, O)),
    A1(T, pair_obs, 'q', 0, 1, k), A1(T, shape, 'q', 0, 1, O), A1(T, size, 'd', 0, 4, O),
    A1(T, orient, 'd', 0, 9, O), A1(T, mesh, 'q', 0, 1, O), SIZE(T, m, 0, PY_SSIZE_T_MAX),
    A1(T, plane_range, 'q', 0, 2, m), SIZE(T, p, 0, PY_SSIZE_T_MAX), A1(T, normals, 'd', 0, 3, p),
    A1(T, offsets, 'd', 0, 1, p), A1(T, vertex_range, 'q', 0, 2, m),
    SIZE(T, nv, 0, PY_SSIZE_T_MAX), A1(T, vertices, 'd', 0, 3, nv), REAL(T, tol),
    TRUTH(T, safe), REAL(T, band), A2(T, dd, 'd', OUT, 1, k, od),
    A2(T, input_rows, 'd', OUT, 1, k, n), A1(T, radius, 'd', OUT, 1, k),
};
#undef T

static PyObject *sphere_features(PyObject *self, PyObject *args) {
    static const char *fn = "sphere_features";
    SphereFeaturesArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, sphere_features_spec, COUNT(sphere_features_spec), &x) < 0)
        return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, sphere_features_spec, COUNT(sphere_features_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, F = x.F, O = x.O;
    int o = (int)x.o, od = (int)x.od, degree = (int)x.degree;
    const long long *rows = x.rows, *pobs = x.pair_obs, *shape = x.shape;
    for (Py_ssize_t j = 0; j < O; j++) {
        if (shape[j] < SHAPE_SPHERE || shape[j] > SHAPE_CONVEX ||
            (shape[j] == SHAPE_CONVEX && (x.mesh[j] < 0 || x.mesh[j] >= x.m))) {
            release(&bs);
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.sphere_features: argument 'shape' (13): obstacle "
                         "%zd has shape %lld and mesh %lld, expected 0 (sphere), 1 (half-space), "
                         "2 (box), 3 (capsule), 4 (cylinder) or 5 (a convex mesh, with a mesh in "
                         "0..%zd)",
                         j, shape[j], x.mesh[j], x.m - 1);
            return NULL;
        }
    }
    Hulls hulls = {x.m, x.p, x.nv, x.plane_range, x.normals, x.offsets, x.vertex_range,
                   x.vertices, x.tol};
    if (hulls_ok(fn, &hulls, "plane_range", 18) < 0) {
        release(&bs);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        if (rows[i] < 0 || rows[i] >= F || pobs[i] < 0 || pobs[i] >= O) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.sphere_features: pair %zd has frame row %lld and "
                         "obstacle %lld, expected 0..%zd and 0..%zd",
                         i, rows[i], pobs[i], F - 1, O - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t f = rows[i], j = pobs[i];
        const double *R = x.rotation + f * 9, *loc = x.local + i * 3, *G = x.ang + f * o * 3;
        const double *L = x.lin + f * o * 3, *BL = x.input_lin + f * 3 * n;
        const double *BA = x.input_ang + f * 3 * n, *ob = x.obs + j * od * 3;
        const double *Ro = x.orient + 9 * j, *sz = x.size + 4 * j;
        double s[3], sj[4][3], p[4][3], e[4][3], ref[3], P[9], pn[3], y[3], dy[3], nrm[3];
        double *out = x.dd + i * od, *row = x.input_rows + i * n;
        for (int a = 0; a < 3; a++)
            s[a] = R[a * 3] * loc[0] + R[a * 3 + 1] * loc[1] + R[a * 3 + 2] * loc[2];
        rigid_jets(s, G, degree, sj);
        for (int a = 0; a < 3; a++) p[0][a] = x.position[f * 3 + a] + s[a];
        for (int m = 1; m < od; m++)
            for (int a = 0; a < 3; a++) p[m][a] = L[3 * (m - 1) + a] + sj[m][a];
        for (int a = 0; a < 3; a++) {
            y[a] = 0.0;
            dy[a] = 0.0;
            for (int b = 0; b < 3; b++) {
                y[a] += (p[0][b] - ob[b]) * Ro[3 * b + a];
                dy[a] += (p[1][b] - ob[3 + b]) * Ro[3 * b + a];
            }
        }
        int feat = shape_feature(shape[j], sz, &hulls, x.mesh[j], Ro, ob, y, ref, P, pn,
                                 x.radius + i);
        int planar = feat == 1;
        for (int m = 0; m < od; m++) {
            double r[3];
            for (int a = 0; a < 3; a++) r[a] = p[m][a] - (m ? ob[3 * m + a] : ref[a]);
            for (int a = 0; a < 3; a++)
                e[m][a] = r[0] * P[a] + r[1] * P[3 + a] + r[2] * P[6 + a];
        }
        double d, kappa = 1.0;
        if (planar) {
            memcpy(nrm, pn, sizeof nrm);
            d = nrm[0] * e[0][0] + nrm[1] * e[0][1] + nrm[2] * e[0][2];
            kappa = 0.0;
        } else {
            d = sqrt(e[0][0] * e[0][0] + e[0][1] * e[0][1] + e[0][2] * e[0][2]);
            double dn = d > 1e-12 ? d : 1e-12;
            for (int a = 0; a < 3; a++) nrm[a] = e[0][a] / dn;
        }
        double inv_d = kappa / (d > 1e-12 ? d : 1.0), dots[4];
        for (int m = 0; m < od; m++)
            dots[m] = e[m][0] * nrm[0] + e[m][1] * nrm[1] + e[m][2] * nrm[2];
        double e11 = e[1][0] * e[1][0] + e[1][1] * e[1][1] + e[1][2] * e[1][2];
        out[0] = d;
        out[1] = dots[1];
        out[2] = dots[2] + (e11 - dots[1] * dots[1]) * inv_d;
        double flat[2] = {0.0, 0.0};
        if (degree >= 1) {
            double e12 = e[1][0] * e[2][0] + e[1][1] * e[2][1] + e[1][2] * e[2][2];
            out[3] = dots[3] + 3.0 * (e12 - out[1] * out[2]) * inv_d;
            flat[0] = dots[2];
            flat[1] = dots[3] + (e12 - out[1] * dots[2]) * inv_d;
        }
        double sn[3];
        cross(s, nrm, sn);
        for (Py_ssize_t c = 0; c < n; c++)
            row[c] = nrm[0] * BL[c] + nrm[1] * BL[n + c] + nrm[2] * BL[2 * n + c] +
                     sn[0] * BA[c] + sn[1] * BA[n + c] + sn[2] * BA[2 * n + c];
        if (feat == 2) { /* a cylinder's rim: the exact point-circle distance */
            double centre[3], axis[3];
            for (int a = 0; a < 3; a++) {
                axis[a] = Ro[3 * a + 2];
                centre[a] = ob[a] + (y[2] >= 0.0 ? sz[0] : -sz[0]) * axis[a];
            }
            rim_jets(n, degree, x.position + f * 3, L, G, BL, BA, s, ob, centre, axis, sz[1], out,
                     row, flat);
        }
        int switching = shape[j] == SHAPE_BOX || shape[j] == SHAPE_CAPSULE ||
                        shape[j] == SHAPE_CYLINDER || shape[j] == SHAPE_CONVEX;
        if (degree >= 1 && x.safe && switching) {
            double keep = 0.0, rate = 0.0; /* meshes: the curvature term always left out */
            if (shape[j] == SHAPE_CONVEX)
                ;
            else if (shape[j] == SHAPE_CYLINDER)
                body_keep(BOUND_CYLINDER, sz, feat == 2 ? FEAT_CIRCLE : FEAT_POINT, y, dy, x.band,
                          &keep, &rate);
            else
                keep_weight(shape[j], sz, y, dy, x.band, &keep, &rate);
            double curvature = out[2] - flat[0], curvature_rate = out[3] - flat[1];
            out[2] = flat[0] + keep * curvature;
            out[3] = flat[1] + keep * curvature_rate + rate * curvature;
        }
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* ---- time jets with input maps, for the distances of moving features ----------------- */

/* A scalar (SJet) or vector (VJet) jet of order <= 3 over n <= 64 inputs: d[m] the m-th
 * time derivative (the top one its drift, u = 0), u the top one's input map (jets.py). */
typedef struct { double d[4]; double u[64]; } SJet;
typedef struct { double d[4][3]; double u[3][64]; } VJet;

static const double BINOM[4][4] = {{1, 0, 0, 0}, {1, 1, 0, 0}, {1, 2, 1, 0}, {1, 3, 3, 1}};

static void vj_sub(const VJet *a, const VJet *b, int od, Py_ssize_t n, VJet *out) {
    for (int m = 0; m < od; m++)
        for (int i = 0; i < 3; i++) out->d[m][i] = a->d[m][i] - b->d[m][i];
    for (int i = 0; i < 3; i++)
        for (Py_ssize_t c = 0; c < n; c++) out->u[i][c] = a->u[i][c] - b->u[i][c];
}

/* a.b by Leibniz' rule; input map a0.b_u + b0.a_u */
static void vj_dot(const VJet *a, const VJet *b, int od, Py_ssize_t n, SJet *out) {
    for (int m = 0; m < od; m++) {
        double t = 0.0;
        for (int i = 0; i <= m; i++)
            t += BINOM[m][i] * (a->d[i][0] * b->d[m - i][0] + a->d[i][1] * b->d[m - i][1] +
                                a->d[i][2] * b->d[m - i][2]);
        out->d[m] = t;
    }
    for (Py_ssize_t c = 0; c < n; c++)
        out->u[c] = a->d[0][0] * b->u[0][c] + a->d[0][1] * b->u[1][c] + a->d[0][2] * b->u[2][c] +
                    b->d[0][0] * a->u[0][c] + b->d[0][1] * a->u[1][c] + b->d[0][2] * a->u[2][c];
}

/* a x b; input map a0 x b_u - b0 x a_u */
static void vj_cross(const VJet *a, const VJet *b, int od, Py_ssize_t n, VJet *out) {
    for (int m = 0; m < od; m++) {
        double t[3] = {0.0, 0.0, 0.0}, x[3];
        for (int i = 0; i <= m; i++) {
            cross(a->d[i], b->d[m - i], x);
            for (int j = 0; j < 3; j++) t[j] += BINOM[m][i] * x[j];
        }
        memcpy(out->d[m], t, sizeof t);
    }
    for (Py_ssize_t c = 0; c < n; c++) {
        double bu[3] = {b->u[0][c], b->u[1][c], b->u[2][c]};
        double au[3] = {a->u[0][c], a->u[1][c], a->u[2][c]}, x[3], y[3];
        cross(a->d[0], bu, x);
        cross(b->d[0], au, y);
        for (int j = 0; j < 3; j++) out->u[j][c] = x[j] - y[j];
    }
}

/* s x (s a scalar jet); input map s0 x_u + x0 s_u */
static void sv_mul(const SJet *s, const VJet *x, int od, Py_ssize_t n, VJet *out) {
    for (int m = 0; m < od; m++) {
        double t[3] = {0.0, 0.0, 0.0};
        for (int i = 0; i <= m; i++)
            for (int j = 0; j < 3; j++) t[j] += BINOM[m][i] * (s->d[i] * x->d[m - i][j]);
        memcpy(out->d[m], t, sizeof t);
    }
    for (int j = 0; j < 3; j++)
        for (Py_ssize_t c = 0; c < n; c++)
            out->u[j][c] = s->d[0] * x->u[j][c] + x->d[0][j] * s->u[c];
}

/* f(g) from f, f', f'', f''' at g's value (Faa di Bruno, jets.compose) */
static void sj_compose(const SJet *g, const double f[4], int od, Py_ssize_t n, SJet *out) {
    double g1 = g->d[1], g2 = od > 2 ? g->d[2] : 0.0, g3 = od > 3 ? g->d[3] : 0.0;
    out->d[0] = f[0];
    out->d[1] = f[1] * g1;
    if (od > 2) out->d[2] = f[2] * g1 * g1 + f[1] * g2;
    if (od > 3) out->d[3] = f[3] * g1 * g1 * g1 + 3.0 * f[2] * g1 * g2 + f[1] * g3;
    for (Py_ssize_t c = 0; c < n; c++) out->u[c] = f[1] * g->u[c];
}

static void sj_sqrt(const SJet *g, int od, Py_ssize_t n, SJet *out) {
    double x = g->d[0] > 1e-300 ? g->d[0] : 1e-300, r = sqrt(x);
    double f[4] = {r, 0.5 / r, -0.25 / (x * r), 0.375 / (x * x * r)};
    sj_compose(g, f, od, n, out);
}

static void sj_reciprocal(const SJet *g, int od, Py_ssize_t n, SJet *out) {
    double i = 1.0 / g->d[0];
    double f[4] = {i, -(i * i), 2.0 * i * i * i, -6.0 * i * i * i * i};
    sj_compose(g, f, od, n, out);
}

static void vj_norm(const VJet *a, int od, Py_ssize_t n, SJet *out) {
    SJet sq;
    vj_dot(a, a, od, n, &sq);
    sj_sqrt(&sq, od, n, out);
}

/* the jets of a point (is_point) or a direction fixed on a link: world offset s from the
 * frame origin (frame rows pos, L, G, BL, BA as point_ball): a point o + s with input map
 * B_lin + B_ang x s; a direction s with input map B_ang x s */
static void link_jet(Py_ssize_t n, int degree, int is_point, const double *o, const double *L,
                     const double *G, const double *BL, const double *BA, const double *s,
                     VJet *out) {
    double sj[4][3];
    int od = degree + 3;
    rigid_jets(s, G, degree, sj);
    for (int a = 0; a < 3; a++) out->d[0][a] = (is_point ? o[a] : 0.0) + sj[0][a];
    for (int m = 1; m < od; m++)
        for (int a = 0; a < 3; a++) out->d[m][a] = (is_point ? L[3 * (m - 1) + a] : 0.0) + sj[m][a];
    for (Py_ssize_t c = 0; c < n; c++) {
        double ba[3] = {BA[c], BA[n + c], BA[2 * n + c]}, x[3];
        cross(ba, s, x);
        for (int a = 0; a < 3; a++) out->u[a][c] = (is_point ? BL[a * n + c] : 0.0) + x[a];
    }
}

static double clamp(double x, double h) { return x < -h ? -h : (x > h ? h : x); }

/* self_pairs(n, k, degree, pos, rot, lin, ang, ilin, iang, rows_a, centre_a, axis_a, half_a,
 *            rows_b, centre_b, axis_b, half_b, reach, dd, input_rows, kind)
 * Pairs of robot bodies with a segment core (a capsule: core centre `centre` (k, 3) and unit
 * axis `axis` (k, 3) in the frame rows[i], half-length half (k,) [m]; a sphere: half 0),
 * both moving with their links. The closest points of the two cores (the segments'
 * parameters, the line's one clamped, then the other's: exact for segments) name each
 * side's feature: the core line where the parameter is inside by more than 1e-6 m, else
 * that end point (a sphere: its centre), the Voronoi regions of Shape.classify when the
 * surfaces are apart. The distance of the features follows with every derivative and the
 * input row (feature_distance.py on the jets of jets.py: point-point, point-line, line-line
 * with the sign from the normal of the closest points). Overlapping surfaces are fine (Coal's
 * capsule and sphere witnesses lie on the same core points). Writes dd (k, degree + 3),
 * input_rows (k, n) and kind (k, 2) int64: 1 line, 0 point; -1 for a pair left to the
 * caller: the cores closer than 1 nm (no normal), or two core lines parallel within 1e-6
 * (their closest points are not unique). `reach` (k,), the sum of the radii, is not read
 * (the caller adds it). Frame arrays as frame_jets writes them. */
typedef struct {
    Py_ssize_t n, k, degree, F, o, od;
    FRAME_FIELDS;
    const long long *rows_a;
    const double *centre_a, *axis_a, *half_a;
    const long long *rows_b;
    const double *centre_b, *axis_b, *half_b, *reach;
    double *dd, *input_rows;
    long long *kind;
} SelfPairsArgs;

#define T SelfPairsArgs
static const Arg self_pairs_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1), FRAME_ARGS(T),
    A1(T, rows_a, 'q', 0, 1, k), A1(T, centre_a, 'd', 0, 3, k), A1(T, axis_a, 'd', 0, 3, k),
    A1(T, half_a, 'd', 0, 1, k), A1(T, rows_b, 'q', 0, 1, k), A1(T, centre_b, 'd', 0, 3, k),
    A1(T, axis_b, 'd', 0, 3, k), A1(T, half_b, 'd', 0, 1, k), A1(T, reach, 'd', 0, 1, k),
    A2(T, dd, 'd', OUT, 1, k, od), A2(T, input_rows, 'd', OUT, 1, k, n),
    A1(T, kind, 'q', OUT, 2, k),
};
#undef T

static PyObject *self_pairs(PyObject *self, PyObject *args) {
    static const char *fn = "self_pairs";
    SelfPairsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, self_pairs_spec, COUNT(self_pairs_spec), &x) < 0) return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, self_pairs_spec, COUNT(self_pairs_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, F = x.F;
    int o = (int)x.o, od = (int)x.od, degree = (int)x.degree;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (x.rows_a[i] < 0 || x.rows_a[i] >= F || x.rows_b[i] < 0 || x.rows_b[i] >= F) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.self_pairs: pair %zd has frame rows %lld and %lld, "
                         "expected 0..%zd",
                         i, x.rows_a[i], x.rows_b[i], F - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        const long long fr[2] = {x.rows_a[i], x.rows_b[i]};
        const double *cen[2] = {x.centre_a + 3 * i, x.centre_b + 3 * i};
        const double *axl[2] = {x.axis_a + 3 * i, x.axis_b + 3 * i};
        const double half[2] = {x.half_a[i], x.half_b[i]};
        double off[2][3], ax[2][3], core[2][3];
        double *out = x.dd + i * od, *row = x.input_rows + i * n;
        long long *kd = x.kind + 2 * i;
        for (int s = 0; s < 2; s++) {
            const double *R = x.rotation + 9 * fr[s];
            for (int a = 0; a < 3; a++) {
                off[s][a] = R[3 * a] * cen[s][0] + R[3 * a + 1] * cen[s][1] + R[3 * a + 2] * cen[s][2];
                ax[s][a] = R[3 * a] * axl[s][0] + R[3 * a + 1] * axl[s][1] + R[3 * a + 2] * axl[s][2];
                core[s][a] = x.position[3 * fr[s] + a] + off[s][a];
            }
        }
        /* closest points a + s u, b + t v of the cores: s = t u.v - u.r, t = v.r + s u.v */
        double r[3], par[2] = {0.0, 0.0};
        for (int a = 0; a < 3; a++) r[a] = core[0][a] - core[1][a];
        double uv = ax[0][0] * ax[1][0] + ax[0][1] * ax[1][1] + ax[0][2] * ax[1][2];
        double ur = ax[0][0] * r[0] + ax[0][1] * r[1] + ax[0][2] * r[2];
        double vr = ax[1][0] * r[0] + ax[1][1] * r[1] + ax[1][2] * r[2];
        if (half[0] > 0.0 && half[1] > 0.0) {
            double denom = 1.0 - uv * uv;
            par[0] = denom > 1e-12 ? clamp((uv * vr - ur) / denom, half[0]) : 0.0;
            par[1] = vr + par[0] * uv;
            if (fabs(par[1]) > half[1]) {
                par[1] = clamp(par[1], half[1]);
                par[0] = clamp(par[1] * uv - ur, half[0]);
            }
        } else if (half[0] > 0.0) {
            par[0] = clamp(-ur, half[0]);
        } else if (half[1] > 0.0) {
            par[1] = clamp(vr, half[1]);
        }
        double gap[3];
        for (int a = 0; a < 3; a++)
            gap[a] = core[1][a] + par[1] * ax[1][a] - core[0][a] - par[0] * ax[0][a];
        double dist = sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]);
        int line[2];
        for (int s = 0; s < 2; s++) line[s] = half[s] > 0.0 && fabs(par[s]) < half[s] - 1e-6;
        double w[3];
        cross(ax[0], ax[1], w);
        double wn = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        kd[0] = line[0];
        kd[1] = line[1];
        if (dist <= 1e-9 || (line[0] && line[1] && wn < 1e-6)) {
            kd[0] = kd[1] = -1;
            for (int m = 0; m < od; m++) out[m] = NAN;
            for (Py_ssize_t c = 0; c < n; c++) row[c] = NAN;
            continue;
        }
        /* each side's feature: its point (a line's: the core centre; an end's; a sphere's
         * centre) and direction, as jets on its link */
        VJet P[2], D[2];
        for (int s = 0; s < 2; s++) {
            Py_ssize_t f = fr[s];
            const double *pos = x.position + 3 * f, *L = x.lin + f * o * 3, *G = x.ang + f * o * 3;
            const double *BL = x.input_lin + f * 3 * n, *BA = x.input_ang + f * 3 * n;
            double pt[3];
            double h = line[s] || half[s] <= 0.0 ? 0.0 : (par[s] >= 0.0 ? half[s] : -half[s]);
            for (int a = 0; a < 3; a++) pt[a] = off[s][a] + h * ax[s][a];
            link_jet(n, degree, 1, pos, L, G, BL, BA, pt, &P[s]);
            if (line[s]) link_jet(n, degree, 0, pos, L, G, BL, BA, ax[s], &D[s]);
        }
        SJet d;
        if (line[0] && line[1]) { /* line_line: sign m.(x - y), m = a x b / |a x b| */
            VJet wj, mj, c;
            SJet wnj, inv, dm;
            vj_cross(&D[0], &D[1], od, n, &wj);
            vj_norm(&wj, od, n, &wnj);
            sj_reciprocal(&wnj, od, n, &inv);
            sv_mul(&inv, &wj, od, n, &mj);
            vj_sub(&P[0], &P[1], od, n, &c);
            vj_dot(&mj, &c, od, n, &dm);
            double sg = (w[0] * gap[0] + w[1] * gap[1] + w[2] * gap[2]) <= 0.0 ? 1.0 : -1.0;
            for (int m = 0; m < od; m++) d.d[m] = sg * dm.d[m];
            for (Py_ssize_t c2 = 0; c2 < n; c2++) d.u[c2] = sg * dm.u[c2];
        } else if (line[0] || line[1]) { /* point_line(x, y, a): |c - (a.c) a|, c = x - y */
            int l = line[0] ? 0 : 1;
            VJet c, ac, perp;
            SJet s;
            vj_sub(&P[1 - l], &P[l], od, n, &c);
            vj_dot(&D[l], &c, od, n, &s);
            sv_mul(&s, &D[l], od, n, &ac);
            vj_sub(&c, &ac, od, n, &perp);
            vj_norm(&perp, od, n, &d);
        } else { /* point_point */
            VJet c;
            vj_sub(&P[0], &P[1], od, n, &c);
            vj_norm(&c, od, n, &d);
        }
        memcpy(out, d.d, od * sizeof(double));
        memcpy(row, d.u, n * sizeof(double));
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* ---- feature pairs: the distance of a robot feature and an obstacle feature ---------- */

static void sj_add(const SJet *a, const SJet *b, int od, Py_ssize_t n, SJet *out) {
    for (int m = 0; m < od; m++) out->d[m] = a->d[m] + b->d[m];
    for (Py_ssize_t c = 0; c < n; c++) out->u[c] = a->u[c] + b->u[c];
}

/* a b of scalar jets (Leibniz); input map a0 b_u + b0 a_u */
static void sj_mul(const SJet *a, const SJet *b, int od, Py_ssize_t n, SJet *out) {
    double d[4];
    for (int m = 0; m < od; m++) {
        double t = 0.0;
        for (int i = 0; i <= m; i++) t += BINOM[m][i] * (a->d[i] * b->d[m - i]);
        d[m] = t;
    }
    for (Py_ssize_t c = 0; c < n; c++) out->u[c] = a->d[0] * b->u[c] + b->d[0] * a->u[c];
    memcpy(out->d, d, sizeof d);
}

/* jets of a point moving with a translation (motion: its derivatives 1..od-1), no input;
 * or (motion NULL) of a fixed vector */
static void moving_jet(const double *p, const double *motion, int od, Py_ssize_t n, VJet *out) {
    for (int a = 0; a < 3; a++) out->d[0][a] = p[a];
    for (int m = 1; m < od; m++)
        for (int a = 0; a < 3; a++) out->d[m][a] = motion ? motion[3 * (m - 1) + a] : 0.0;
    for (int a = 0; a < 3; a++)
        for (Py_ssize_t c = 0; c < n; c++) out->u[a][c] = 0.0;
}

/* point_circle(x, centre, axis, R): sqrt((rho - R)^2 + z^2), z = axis.c, rho = |c - z axis| */
static void point_circle_jet(const VJet *x, const VJet *centre, const VJet *axis, double R,
                             int od, Py_ssize_t n, SJet *out) {
    VJet c, za, radial;
    SJet z, rho, rr, zz, sum;
    vj_sub(x, centre, od, n, &c);
    vj_dot(axis, &c, od, n, &z);
    sv_mul(&z, axis, od, n, &za);
    vj_sub(&c, &za, od, n, &radial);
    vj_norm(&radial, od, n, &rho);
    rho.d[0] -= R;
    sj_mul(&rho, &rho, od, n, &rr);
    sj_mul(&z, &z, od, n, &zz);
    sj_add(&rr, &zz, od, n, &sum);
    sj_sqrt(&sum, od, n, out);
}

/* A robot sphere's centre (world offset s from its frame's origin) against a cylinder's rim
 * (circle centre and axis, radius R [m], translating with the obstacle jets ob): the exact
 * point-circle distance jets into out and its row into row, and at degree 1 the
 * curvature-free second derivative n.c'' and its rate n'.c'' + n.c''' into flat, with
 * n = q / d, q = c - (R / rho)(c - z a) (SpherePath._rim_jets). */
static void rim_jets(Py_ssize_t n, int degree, const double *pos, const double *L,
                     const double *G, const double *BL, const double *BA, const double *s,
                     const double *ob, const double *centre, const double *axis, double R,
                     double *out, double *row, double *flat) {
    int od = degree + 3;
    VJet xj, cj, aj;
    SJet d;
    link_jet(n, degree, 1, pos, L, G, BL, BA, s, &xj);
    moving_jet(centre, ob + 3, od, n, &cj);
    moving_jet(axis, NULL, od, n, &aj);
    point_circle_jet(&xj, &cj, &aj, R, od, n, &d);
    memcpy(out, d.d, od * sizeof(double));
    memcpy(row, d.u, n * sizeof(double));
    flat[0] = flat[1] = 0.0;
    if (degree < 1) return;
    VJet c, za, radial, t, q, nrm;
    SJet z, rn, shrink, inv;
    vj_sub(&xj, &cj, od, n, &c);
    vj_dot(&aj, &c, od, n, &z);
    sv_mul(&z, &aj, od, n, &za);
    vj_sub(&c, &za, od, n, &radial);
    vj_norm(&radial, od, n, &rn);
    sj_reciprocal(&rn, od, n, &shrink);
    for (int m = 0; m < od; m++) shrink.d[m] *= R;
    for (Py_ssize_t j = 0; j < n; j++) shrink.u[j] *= R;
    sv_mul(&shrink, &radial, od, n, &t);
    vj_sub(&c, &t, od, n, &q);
    sj_reciprocal(&d, od, n, &inv);
    sv_mul(&inv, &q, od, n, &nrm);
    for (int a = 0; a < 3; a++) {
        flat[0] += nrm.d[0][a] * c.d[2][a];
        flat[1] += nrm.d[1][a] * c.d[2][a] + nrm.d[0][a] * c.d[3][a];
    }
}

/* the distance of features (kind_a at pa, da) and (kind_b at pb, db) (feature_distance.py) */
static void feature_distance_jet(long long ka, long long kb, const VJet *pa, const VJet *da,
                                 const VJet *pb, const VJet *db, double ca, double cb, double sign,
                                 int od, Py_ssize_t n, SJet *out) {
    VJet c, t;
    SJet s;
    if (ka == FEAT_POINT && kb == FEAT_POINT) {
        vj_sub(pa, pb, od, n, &c);
        vj_norm(&c, od, n, out);
    } else if ((ka == FEAT_POINT && kb == FEAT_LINE) || (ka == FEAT_LINE && kb == FEAT_POINT)) {
        const VJet *x = ka == FEAT_POINT ? pa : pb, *y = ka == FEAT_POINT ? pb : pa;
        const VJet *a = ka == FEAT_POINT ? db : da;
        VJet perp;
        vj_sub(x, y, od, n, &c);
        vj_dot(a, &c, od, n, &s);
        sv_mul(&s, a, od, n, &t);
        vj_sub(&c, &t, od, n, &perp);
        vj_norm(&perp, od, n, out);
    } else if (ka == FEAT_POINT && kb == FEAT_PLANE) {
        vj_sub(pa, pb, od, n, &c);
        vj_dot(db, &c, od, n, out);
    } else if (ka == FEAT_PLANE && kb == FEAT_POINT) {
        vj_sub(pb, pa, od, n, &c);
        vj_dot(da, &c, od, n, out);
    } else if (ka == FEAT_LINE && kb == FEAT_LINE) {
        VJet w, m;
        SJet wn, inv, dm;
        vj_cross(da, db, od, n, &w);
        vj_norm(&w, od, n, &wn);
        sj_reciprocal(&wn, od, n, &inv);
        sv_mul(&inv, &w, od, n, &m);
        vj_sub(pa, pb, od, n, &c);
        vj_dot(&m, &c, od, n, &dm);
        for (int k = 0; k < od; k++) out->d[k] = sign * dm.d[k];
        for (Py_ssize_t j = 0; j < n; j++) out->u[j] = sign * dm.u[j];
    } else if (ka == FEAT_POINT && kb == FEAT_CIRCLE) {
        point_circle_jet(pa, pb, db, cb, od, n, out);
    } else { /* circle - point */
        point_circle_jet(pb, pa, da, ca, od, n, out);
    }
}

/* kappa and its rate for the robot body's shape (bound: BOUND_*; size: box half sides,
 * capsule or cylinder half-length and radius), the ball centre y (velocity dy) in its frame
 * and the robot feature's kind (a cylinder's rim: FEAT_CIRCLE) (Shape.region_boundaries) */
static void body_keep(long long bound, const double *size, long long kind_a, const double *y,
                      const double *dy, double band, double *keep, double *rate) {
    if (band <= 0.0 || bound == BOUND_MESH) { *keep = 0.0; *rate = 0.0; return; }
    if (bound == BOUND_BOX || bound == BOUND_CAPSULE) {
        keep_weight(bound == BOUND_BOX ? SHAPE_BOX : SHAPE_CAPSULE, size, y, dy, band, keep, rate);
        return;
    }
    double g[2], dg[2], dl, rl; /* cylinder: the end, and the rim's |rho - R| */
    boundary(y[2], dy[2], size[0], &dl, &rl);
    band_term(dl, rl, band, g, dg);
    double rho = hypot(y[0], y[1]), safe = rho > 1e-12 ? rho : 1e-12;
    double rr = (y[0] * dy[0] + y[1] * dy[1]) / safe, dr = fabs(rho - size[1]);
    double rdr = (rho - size[1] >= 0.0 ? 1.0 : -1.0) * rr;
    if (kind_a == FEAT_CIRCLE) band_term(dr, rdr, band, g + 1, dg + 1);
    else band_term(band, 0.0, band, g + 1, dg + 1);
    *keep = g[0] * g[1];
    *rate = dg[0] * g[1] + dg[1] * g[0];
}

/* feature_pairs(n, k, degree, pos, rot, lin, ang, ilin, iang, rows, kind, offset_a, dir_a,
 *               point_b, dir_b, motion, circle, sign, bound, body_size, body_local,
 *               body_axes, band, dd, input_rows)
 * The features Coal's closest points named (FeaturePath._closest_features): per pair
 * kind (k, 2) int64 (0 point, 1 line, 2 plane, 3 circle; the pairs of EXACT_PAIRS), the
 * robot feature's point and direction as world offsets from its frame's origin (frame
 * rows[i]): offset_a, dir_a (k, 3); the obstacle feature's point and direction point_b,
 * dir_b (k, 3) [m] translating with motion (k, degree + 2, 3) (velocity, acceleration, …);
 * circle (k, 2) the circles' radii [m]; sign (k,) of line-line (line_line_sign). The
 * distance and its derivatives d, …, d^(degree + 2) (the last its drift) into dd (k,
 * degree + 3) and the input row into input_rows (k, n), by C versions of jets.py's
 * operations on the formulas of feature_distance.py. With bound[i] >= 0 (a ball against
 * the robot body, switch-safe, degree 1; BOUND_* its shape of sizes body_size (k, 4)) the
 * curvature-free d'' and d''' in the body's frame (origin body_local (k, 3) in its frame's
 * axes, turned here into the world offset R_f b summed as numpy's einsum "kij,kj->ki" sums
 * it, (R0 b0 + R2 b2) + R1 b1, bit for bit; axes body_axes (k, 3, 3), columns) blended by the band
 * weight of width band [m] (FeaturePath._body_frame_bound). The NumPy reference is
 * FeaturePath._feature_distances_reference. */
typedef struct {
    Py_ssize_t n, k, degree, F, o, od;
    FRAME_FIELDS;
    const long long *rows, *kind;
    const double *offset_a, *dir_a, *point_b, *dir_b, *motion, *circle, *sign;
    const long long *bound;
    const double *body_size, *body_local, *body_axes;
    double band;
    double *dd, *input_rows;
} FeaturePairsArgs;

#define T FeaturePairsArgs
static const Arg feature_pairs_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1), FRAME_ARGS(T),
    A1(T, rows, 'q', 0, 1, k), A1(T, kind, 'q', 0, 2, k), A1(T, offset_a, 'd', 0, 3, k),
    A1(T, dir_a, 'd', 0, 3, k), A1(T, point_b, 'd', 0, 3, k), A1(T, dir_b, 'd', 0, 3, k),
    A2(T, motion, 'd', 0, 3, k, o), A1(T, circle, 'd', 0, 2, k), A1(T, sign, 'd', 0, 1, k),
    A1(T, bound, 'q', 0, 1, k), A1(T, body_size, 'd', 0, 4, k), A1(T, body_local, 'd', 0, 3, k),
    A1(T, body_axes, 'd', 0, 9, k), REAL(T, band), A2(T, dd, 'd', OUT, 1, k, od),
    A2(T, input_rows, 'd', OUT, 1, k, n),
};
#undef T

/* a pair of feature kinds with a closed form (EXACT_PAIRS): a point with any, line-line */
static int exact_pair(long long ka, long long kb) {
    if (ka < 0 || ka > 3 || kb < 0 || kb > 3) return 0;
    return ka == FEAT_POINT || kb == FEAT_POINT || (ka == FEAT_LINE && kb == FEAT_LINE);
}

static PyObject *feature_pairs(PyObject *self, PyObject *args) {
    static const char *fn = "feature_pairs";
    FeaturePairsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, feature_pairs_spec, COUNT(feature_pairs_spec), &x) < 0)
        return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, feature_pairs_spec, COUNT(feature_pairs_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, F = x.F;
    int o = (int)x.o, od = (int)x.od, degree = (int)x.degree;
    for (Py_ssize_t i = 0; i < k; i++) {
        long long ka = x.kind[2 * i], kb = x.kind[2 * i + 1], b = x.bound[i];
        if (x.rows[i] < 0 || x.rows[i] >= F) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.feature_pairs: pair %zd has frame row %lld, "
                         "expected 0..%zd",
                         i, x.rows[i], F - 1);
            return NULL;
        }
        if (!exact_pair(ka, kb) || !(b == BOUND_NONE || (b >= BOUND_BOX && b <= BOUND_MESH))) {
            release(&bs);
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.feature_pairs: argument 'kind' (10): pair %zd has "
                         "features (%lld, %lld) and bound %lld, expected a pair with a closed "
                         "form (point with any, line-line) and a bound of -1 or 2..5",
                         i, ka, kb, b);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t f = x.rows[i];
        const double *pos = x.position + 3 * f, *L = x.lin + f * o * 3, *G = x.ang + f * o * 3;
        const double *BL = x.input_lin + f * 3 * n, *BA = x.input_ang + f * 3 * n;
        const double *mot = x.motion + i * o * 3;
        long long ka = x.kind[2 * i], kb = x.kind[2 * i + 1];
        VJet pa, da, pb, db;
        SJet d;
        link_jet(n, degree, 1, pos, L, G, BL, BA, x.offset_a + 3 * i, &pa);
        link_jet(n, degree, 0, pos, L, G, BL, BA, x.dir_a + 3 * i, &da);
        moving_jet(x.point_b + 3 * i, mot, od, n, &pb);
        moving_jet(x.dir_b + 3 * i, NULL, od, n, &db);
        feature_distance_jet(ka, kb, &pa, &da, &pb, &db, x.circle[2 * i], x.circle[2 * i + 1],
                             x.sign[i], od, n, &d);
        double *out = x.dd + i * od;
        memcpy(out, d.d, od * sizeof(double));
        memcpy(x.input_rows + i * n, d.u, n * sizeof(double));
        if (x.bound[i] == BOUND_NONE || degree < 1) continue;
        /* the ball centre pb against the body: the unit normal from the feature to it, the
         * centre's coordinates y_i = r_i.(b - o) in the body's frame (normal_to_point,
         * body_frame_curvature_free) */
        VJet c, t, nrm, origin, rel;
        SJet s, len, inv;
        vj_sub(&pb, &pa, od, n, &c);
        if (ka == FEAT_PLANE) {
            nrm = da;
        } else {
            if (ka == FEAT_LINE) {
                vj_dot(&da, &c, od, n, &s);
                sv_mul(&s, &da, od, n, &t);
                vj_sub(&c, &t, od, n, &c);
            } else if (ka == FEAT_CIRCLE) {
                VJet radial;
                SJet rn, shrink;
                vj_dot(&da, &c, od, n, &s);
                sv_mul(&s, &da, od, n, &t);
                vj_sub(&c, &t, od, n, &radial);
                vj_norm(&radial, od, n, &rn);
                sj_reciprocal(&rn, od, n, &shrink);
                for (int m = 0; m < od; m++) shrink.d[m] *= x.circle[2 * i];
                for (Py_ssize_t j = 0; j < n; j++) shrink.u[j] *= x.circle[2 * i];
                sv_mul(&shrink, &radial, od, n, &t);
                vj_sub(&c, &t, od, n, &c);
            }
            vj_norm(&c, od, n, &len);
            sj_reciprocal(&len, od, n, &inv);
            sv_mul(&inv, &c, od, n, &nrm);
        }
        const double *Rf = x.rotation + 9 * f, *lb = x.body_local + 3 * i;
        double offset[3];
        for (int r = 0; r < 3; r++)
            offset[r] = (Rf[3 * r] * lb[0] + Rf[3 * r + 2] * lb[2]) + Rf[3 * r + 1] * lb[1];
        link_jet(n, degree, 1, pos, L, G, BL, BA, offset, &origin);
        vj_sub(&pb, &origin, od, n, &rel);
        double flat0 = 0.0, flat1 = 0.0, y[3], dy[3];
        const double *ax = x.body_axes + 9 * i;
        for (int a = 0; a < 3; a++) {
            double col[3] = {ax[a], ax[3 + a], ax[6 + a]};
            VJet r;
            SJet yi, nb;
            link_jet(n, degree, 0, pos, L, G, BL, BA, col, &r);
            vj_dot(&r, &rel, od, n, &yi);
            vj_dot(&r, &nrm, od, n, &nb);
            y[a] = yi.d[0];
            dy[a] = yi.d[1];
            flat0 += nb.d[0] * yi.d[2];
            flat1 += nb.d[1] * yi.d[2] + nb.d[0] * yi.d[3];
        }
        double keep, rate;
        body_keep(x.bound[i], x.body_size + 4 * i, ka, y, dy, x.band, &keep, &rate);
        double curvature = out[2] - flat0, curvature_rate = out[3] - flat1;
        out[2] = flat0 + keep * curvature;
        out[3] = flat1 + keep * curvature_rate + rate * curvature;
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* self_features(n, k, degree, pos, rot, lin, ang, ilin, iang, rows_a, rows_b, kind,
 *               offset_a, dir_a, offset_b, dir_b, circle, sign, dd, input_rows)
 * Self-collision pairs of any body shapes, once their closest points have named the
 * features (SelfCollisionConstraint._features): per pair the kinds (k, 2) int64 (0 point,
 * 1 line, 2 plane, 3 circle; the pairs of EXACT_PAIRS), each side's feature point and
 * direction as world offsets from its own frame's origin (frame rows rows_a[i], rows_b[i]):
 * offset_a, dir_a, offset_b, dir_b (k, 3) [m]; circle (k, 2) the circles' radii [m]; sign
 * (k,) of line-line (line_line_sign). Both sides move with their links (link_jet), unlike
 * feature_pairs' obstacle. The distance and its derivatives d, ..., d^(degree + 2) (the
 * last its drift) into dd (k, degree + 3) and the input row into input_rows (k, n). The
 * NumPy reference is SelfCollisionConstraint._feature_jets_reference. */
typedef struct {
    Py_ssize_t n, k, degree, F, o, od;
    FRAME_FIELDS;
    const long long *rows_a, *rows_b, *kind;
    const double *offset_a, *dir_a, *offset_b, *dir_b, *circle, *sign;
    double *dd, *input_rows;
} SelfFeaturesArgs;

#define T SelfFeaturesArgs
static const Arg self_features_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, degree, 0, 1), FRAME_ARGS(T),
    A1(T, rows_a, 'q', 0, 1, k), A1(T, rows_b, 'q', 0, 1, k), A1(T, kind, 'q', 0, 2, k),
    A1(T, offset_a, 'd', 0, 3, k), A1(T, dir_a, 'd', 0, 3, k), A1(T, offset_b, 'd', 0, 3, k),
    A1(T, dir_b, 'd', 0, 3, k), A1(T, circle, 'd', 0, 2, k), A1(T, sign, 'd', 0, 1, k),
    A2(T, dd, 'd', OUT, 1, k, od), A2(T, input_rows, 'd', OUT, 1, k, n),
};
#undef T

static PyObject *self_features(PyObject *self, PyObject *args) {
    static const char *fn = "self_features";
    SelfFeaturesArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, self_features_spec, COUNT(self_features_spec), &x) < 0)
        return NULL;
    x.o = x.degree + 2;
    x.od = x.degree + 3;
    if (parse_arrays(fn, args, self_features_spec, COUNT(self_features_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, F = x.F;
    int o = (int)x.o, od = (int)x.od, degree = (int)x.degree;
    for (Py_ssize_t i = 0; i < k; i++) {
        long long ka = x.kind[2 * i], kb = x.kind[2 * i + 1];
        if (x.rows_a[i] < 0 || x.rows_a[i] >= F || x.rows_b[i] < 0 || x.rows_b[i] >= F) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.self_features: pair %zd has frame rows (%lld, "
                         "%lld), expected 0..%zd",
                         i, x.rows_a[i], x.rows_b[i], F - 1);
            return NULL;
        }
        if (!exact_pair(ka, kb)) {
            release(&bs);
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.self_features: argument 'kind' (12): pair %zd "
                         "has features (%lld, %lld), expected a pair with a closed form (point "
                         "with any, line-line)",
                         i, ka, kb);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        VJet pa, da, pb, db;
        SJet d;
        for (int s = 0; s < 2; s++) {
            Py_ssize_t f = s == 0 ? x.rows_a[i] : x.rows_b[i];
            const double *pos = x.position + 3 * f, *L = x.lin + f * o * 3, *G = x.ang + f * o * 3;
            const double *BL = x.input_lin + f * 3 * n, *BA = x.input_ang + f * 3 * n;
            const double *off = (s == 0 ? x.offset_a : x.offset_b) + 3 * i;
            const double *dir = (s == 0 ? x.dir_a : x.dir_b) + 3 * i;
            link_jet(n, degree, 1, pos, L, G, BL, BA, off, s == 0 ? &pa : &pb);
            link_jet(n, degree, 0, pos, L, G, BL, BA, dir, s == 0 ? &da : &db);
        }
        feature_distance_jet(x.kind[2 * i], x.kind[2 * i + 1], &pa, &da, &pb, &db,
                             x.circle[2 * i], x.circle[2 * i + 1], x.sign[i], od, n, &d);
        memcpy(x.dd + i * od, d.d, od * sizeof(double));
        memcpy(x.input_rows + i * n, d.u, n * sizeof(double));
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* closed-form Phi (23)-(25), corrected (II), for r = 1, 2, 3 */
static inline double phi_row(const double *d, int r, double g) {
    if (r == 1) return d[0];
    if (r == 2) return d[1] > 0.0 ? d[0] - d[1] * d[1] / (2.0 * g) : d[0];
    double h = d[0], hd = d[1], hdd = d[2];
    double disc = hdd * hdd - 2.0 * g * hd;
    if ((hd <= 0.0 && hdd <= 0.0) || disc < 0.0) return h;
    double sq = sqrt(disc);
    double t = hdd < 0.0 ? 2.0 * hd / (sq - hdd) : (hdd + sq) / (-g);
    if (t < 0.0) t = 0.0;
    double p = h + t * (hd + t * (0.5 * hdd + t * (g / 6.0)));
    return p > h ? p : h;
}

/* invariance_core: the rows of invariance_rows (its arguments, checked by the caller:
 * every entry finite, 1 <= r <= 3); eps (k,) or NULL: the plain supervisor's margin
 * |a_i|.margin, which lowers the bound gamma of (26) and the lookahead's -h/dt by eps_i
 * (invariance.policy.lookahead_policy); returns the rows inside (d_policy[:, 0] > 0). */
static long invariance_core(Py_ssize_t k, long r, int look, const double *dp, const double *dpol,
                            const double *z, const double *g, const double *tay,
                            const double *eps, double *phi, unsigned char *act, double *zc) {
    if (r < 1 || r > 3) return -1; /* the table's range, restated for the compiler (ahead[3]) */
    long inside = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        const double *d = dp + i * r;
        double ph = phi_row(d, (int)r, g[i]), sw = ph;
        phi[i] = ph;
        if (look) {
            double full[4], ahead[3] = {0.0, 0.0, 0.0};
            for (int j = 0; j < r; j++) full[j] = d[j];
            full[r] = z[i];
            for (int j = 0; j < r; j++) {
                double s = 0.0;
                for (int l = 0; l <= r - j; l++) s += full[j + l] * tay[l];
                ahead[j] = s;
            }
            double pa = phi_row(ahead, (int)r, g[i]);
            if (pa > sw) sw = pa;
        }
        const double *q = dpol + i * r;
        inside += q[0] > 0.0;
        int active = sw >= 0.0, some_pos = 0, all_zero = 1;
        for (int j = 1; j < r; j++) {
            if (q[j] > 0.0) some_pos = 1;
            if (q[j] != 0.0) all_zero = 0;
        }
        int in_iv = (active && some_pos) || (sw > 0.0 && all_zero);
        act[i] = (unsigned char)active;
        if (active) {
            double cap = in_iv ? (eps ? g[i] - eps[i] : g[i]) : 0.0;
            if (look && r == 1) { /* (26), or back on the boundary by the period's end */
                double ahead_cap = eps ? -d[0] / tay[1] - eps[i] : -d[0] / tay[1];
                if (ph < 0.0 || ahead_cap > cap) cap = ahead_cap;
            }
            /* degree 1 with lookahead: the bound itself, not pinned at z_no */
            zc[i] = (look && r == 1) || z[i] > cap ? cap : z[i];
        } else {
            zc[i] = z[i];
        }
    }
    return inside;
}

/* invariance_rows(k, r, lookahead, d_phi, d_policy, z_no, gamma, taylor, phi, active, z_c)
 * Per row of relative degree r (1..3): Phi of d_phi (k, r); with `lookahead` the switch
 * value is max(Phi, Phi one period ahead under z_no (Taylor coefficients
 * taylor[i] = dt^i / i!)); the policy (26) on d_policy with that switch value: active
 * (uint8) and z_c; with `lookahead` z_c of an active row of degree 1 is its bound itself
 * (not min(z_no, bound)): -h/dt where h < 0, else the larger of (26) and -h/dt.
 * NumPy reference: invariance.lookahead_policy.
 * Writes phi (k,), active (k,), z_c (k,); returns the number of rows with
 * h = d_policy[:, 0] > 0 (inside the set), or -1 without writing anything when an entry of
 * d_phi, d_policy or z_no is not finite. */
typedef struct {
    Py_ssize_t k, r, r1;
    int lookahead;
    const double *d_phi, *d_policy, *z_no, *gamma, *taylor;
    double *phi;
    unsigned char *active;
    double *z_c;
} InvarianceRowsArgs;

#define T InvarianceRowsArgs
static const Arg invariance_rows_spec[] = {
    SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, r, 1, 3), TRUTH(T, lookahead),
    A2(T, d_phi, 'd', 0, 1, k, r), A2(T, d_policy, 'd', 0, 1, k, r), A1(T, z_no, 'd', 0, 1, k),
    A1(T, gamma, 'd', NEGATIVE, 1, k), A1(T, taylor, 'd', POSITIVE, 1, r1),
    A1(T, phi, 'd', OUT, 1, k), A1(T, active, 'b', OUT, 1, k), A1(T, z_c, 'd', OUT, 1, k),
};
#undef T

static PyObject *invariance_rows(PyObject *self, PyObject *args) {
    static const char *fn = "invariance_rows";
    InvarianceRowsArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, invariance_rows_spec, COUNT(invariance_rows_spec), &x) < 0)
        return NULL;
    x.r1 = x.r + 1;
    if (parse_arrays(fn, args, invariance_rows_spec, COUNT(invariance_rows_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t k = x.k;
    long r = (long)x.r;
    if (r < 1 || r > 3) { /* the table's range, restated for the compiler (ahead[3]) */
        release(&bs);
        PyErr_SetString(PyExc_SystemError, "invqp.kernels._kernel.invariance_rows: r beyond 1..3");
        return NULL;
    }
    int look = x.lookahead;
    const double *dp = x.d_phi, *dpol = x.d_policy, *z = x.z_no, *g = x.gamma, *tay = x.taylor;
    double *phi = x.phi, *zc = x.z_c;
    unsigned char *act = x.active;
    double check = 0.0;
    for (Py_ssize_t i = 0; i < k * r; i++) check += dp[i] * 0.0 + dpol[i] * 0.0;
    for (Py_ssize_t i = 0; i < k; i++) check += z[i] * 0.0;
    if (!isfinite(check)) { /* a NaN or inf anywhere: the caller names the constraint */
        release(&bs);
        return PyLong_FromLong(-1);
    }
    long inside = invariance_core(k, r, look, dp, dpol, z, g, tay, NULL, phi, act, zc);
    release(&bs);
    return PyLong_FromLong(inside);
}

/* policy_blocks(terms, blocks, n, v, lookahead, u_no, gamma, taylor, margin, A, z_nom, h, phi,
 *               active, z_c, z_pol, input_rows, inside, braking, restore_scale)
 * The policy (26) over every constraint of a cycle in one call (invariance.cycle_policy's
 * InvariancePolicy.evaluate; NumPy reference: invariance.cycle_policy.policy_blocks_reference).
 * terms: a sequence of (derivatives (k, r), rows (k, n), drifts (k,)) float64 triples
 * (ConstraintTerms; views of wider arrays are read through their strides), one per row of `blocks` (nb, 3): (r, start, stop) of the
 * constraint's rows among the K rows. Per row: A = a, z_nom = a.u_no + b; r = 0 (a bound on
 * the input): h = phi = z_nom, active = z_nom >= 0, z_pol = min(z_nom, 0), z_c = -b,
 * input_rows = 1; 1 <= r <= 3: h = d[:, 0], Phi of d with its column r - v raised by the
 * margin's eps = |a|.margin when r > v (augmented, margin given), the lookahead and (26) as
 * invariance_rows (d_policy = d; plain with a margin: gamma and -h/dt lowered by eps), then
 * with the lookahead the restoration of rows outside their set (r >= 2, Phi > 0 >= h):
 * z_pol lowered to gamma (1 + (braking - 1) min(1, Phi / restore_scale))
 * (cycle_policy.restoring_gamma; plain: minus eps), z_c = z_pol - b, inside[block] = rows
 * with h > 0.
 * Returns 0; -1 when a term is not as read here (not a triple of float64 arrays of those
 * shapes with strides >= 0, sharing no memory with an output, or r beyond 0..3): the caller runs
 * the reference, which converts or names it; -2 - b when block b has a non-finite
 * derivative or nominal value (its rows from r >= 1 on are not written). */
typedef struct {
    PyObject *terms;
    Py_ssize_t nb, n, v, K, r1;
    int lookahead;
    const long long *blocks;
    const double *u_no, *gamma, *taylor, *margin;
    double *A, *z_nom, *h, *phi;
    unsigned char *active;
    double *z_c, *z_pol;
    unsigned char *input_rows;
    long long *inside;
    double braking, restore_scale;
} PolicyBlocksArgs;

#define T PolicyBlocksArgs
static const Arg policy_blocks_spec[] = {
    {"terms", 'o', 0, 0, 0, 0, NONE_, 0, offsetof(T, terms)},
    ARRAY(T, blocks, 'q', LENGTH, 3, offsetof(T, nb), NO_DIM, NO_DIM, offsetof(T, nb)),
    SIZE(T, n, 1, PY_SSIZE_T_MAX), SIZE(T, v, 0, 7), TRUTH(T, lookahead),
    A1(T, u_no, 'd', 0, 1, n), ARRAY(T, gamma, 'd', NEGATIVE | LENGTH, 1, offsetof(T, K), NO_DIM, NO_DIM, offsetof(T, K)),
    A1(T, taylor, 'd', POSITIVE, 1, r1), A1(T, margin, 'd', OPTIONAL, 1, n), A2(T, A, 'd', OUT, 1, K, n), A1(T, z_nom, 'd', OUT, 1, K),
    A1(T, h, 'd', OUT, 1, K), A1(T, phi, 'd', OUT, 1, K), A1(T, active, 'b', OUT, 1, K),
    A1(T, z_c, 'd', OUT, 1, K), A1(T, z_pol, 'd', OUT, 1, K), A1(T, input_rows, 'b', OUT, 1, K),
    A1(T, inside, 'q', OUT, 1, nb), REAL(T, braking), REAL(T, restore_scale),
};
#undef T

/* a term's float64 array (derivatives, rows or drifts) as the caller gave it, views included:
 * its buffer and its strides in bytes (s1 = 0 for one dimension) */
typedef struct {
    Py_buffer b;
    Py_ssize_t s0, s1;
} TermArray;

#define TERM2(t, i, j) (*(const double *)((const char *)(t).b.buf + (i) * (t).s0 + (j) * (t).s1))
#define TERM1(t, i) (*(const double *)((const char *)(t).b.buf + (i) * (t).s0))

/* one float64 array of ndim dims and these sizes (d1 < 0: one dimension), any strides >= 0
 * (a view: a constraint's slice of a wider array), its buffer in t; 0 when it is, -1 (no
 * error set, nothing held) when it is not, or when it shares memory with an output of bs */
static int term_array(PyObject *o, TermArray *t, Py_ssize_t d0, Py_ssize_t d1, const Buffers *bs) {
    Py_buffer *b = &t->b;
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT) < 0) {
        PyErr_Clear();
        return -1;
    }
    const char *fmt = b->format ? b->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    int ndim = d1 < 0 ? 1 : 2;
    int ok = fmt[0] == 'd' && fmt[1] == '\0' && b->itemsize == 8 && b->ndim == ndim &&
             b->shape != NULL && b->strides != NULL && b->shape[0] == d0 &&
             (ndim == 1 || b->shape[1] == d1);
    if (ok) {
        t->s0 = b->strides[0];
        t->s1 = ndim == 2 ? b->strides[1] : 0;
        ok = t->s0 >= 0 && t->s1 >= 0;
    }
    if (ok && d0 > 0 && (ndim == 1 || d1 > 0)) { /* the bytes it spans, against the outputs */
        const char *lo = b->buf;
        const char *hi = lo + (d0 - 1) * t->s0 + (ndim == 2 ? (d1 - 1) * t->s1 : 0) + 8;
        for (int j = 0; j < bs->n && ok; j++) {
            const char *lo2 = bs->b[j].buf, *hi2 = lo2 + bs->b[j].len;
            if (bs->out[j] && bs->b[j].len && lo < hi2 && lo2 < hi) ok = 0;
        }
    }
    if (!ok) {
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

static PyObject *policy_blocks(PyObject *self, PyObject *args) {
    static const char *fn = "policy_blocks";
    PolicyBlocksArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, policy_blocks_spec, COUNT(policy_blocks_spec), &x) < 0) return NULL;
    x.terms = PyTuple_GET_ITEM(args, 0);
    x.r1 = 8; /* taylor: dt^i / i! for i = 0..7, as InvariancePolicy.taylor */
    if (parse_arrays(fn, args, policy_blocks_spec, COUNT(policy_blocks_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    if (!(x.braking >= 1.0) || !(x.restore_scale > 0.0) || !isfinite(x.braking) ||
        !isfinite(x.restore_scale)) {
        release(&bs);
        PyErr_Format(PyExc_ValueError,
                     "invqp.kernels._kernel.policy_blocks: arguments 'braking' (18) and "
                     "'restore_scale' (19) are %g and %g, expected a finite braking >= 1 and "
                     "a finite scale > 0",
                     x.braking, x.restore_scale);
        return NULL;
    }
    PyObject *seq = PySequence_Fast(x.terms, "invqp.kernels._kernel.policy_blocks: argument 'terms' (0): expected a sequence of (derivatives, rows, drifts)");
    if (seq == NULL) {
        release(&bs);
        return NULL;
    }
    if (PySequence_Fast_GET_SIZE(seq) != x.nb) {
        PyErr_Format(PyExc_ValueError,
                     "invqp.kernels._kernel.policy_blocks: argument 'terms' (0) has %zd items, "
                     "expected one per block (%zd)",
                     PySequence_Fast_GET_SIZE(seq), x.nb);
        Py_DECREF(seq);
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, v = x.v, K = x.K;
    long result = 0;
    int refused = 0;
    for (Py_ssize_t b = 0; b < x.nb && result == 0 && !refused; b++) {
        long long r = x.blocks[3 * b], start = x.blocks[3 * b + 1], stop = x.blocks[3 * b + 2];
        if (r < 0 || start < 0 || stop < start || stop > K) {
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.policy_blocks: argument 'blocks' (1): row %zd is "
                         "(%lld, %lld, %lld), expected (r >= 0, start, stop) with 0 <= start <= "
                         "stop <= %zd",
                         b, r, start, stop, K);
            refused = 1;
            break;
        }
        PyObject *item = PySequence_Fast_GET_ITEM(seq, b);
        Py_ssize_t k = (Py_ssize_t)(stop - start);
        if (r > 3 || !PyTuple_Check(item) ||
            PyTuple_GET_SIZE(item) < 3) {
            result = -1;
            break;
        }
        TermArray bd, br, bb;
        if (term_array(PyTuple_GET_ITEM(item, 0), &bd, k, (Py_ssize_t)r, &bs) < 0) {
            result = -1;
            break;
        }
        if (term_array(PyTuple_GET_ITEM(item, 1), &br, k, n, &bs) < 0) {
            PyBuffer_Release(&bd.b);
            result = -1;
            break;
        }
        if (term_array(PyTuple_GET_ITEM(item, 2), &bb, k, -1, &bs) < 0) {
            PyBuffer_Release(&bd.b);
            PyBuffer_Release(&br.b);
            result = -1;
            break;
        }
        double *A = x.A + start * n, *z = x.z_nom + start;
        for (Py_ssize_t i = 0; i < k; i++) {
            double s = 0.0;
            for (Py_ssize_t j = 0; j < n; j++) {
                double a = TERM2(br, i, j);
                A[i * n + j] = a;
                s += a * x.u_no[j];
            }
            z[i] = s + TERM1(bb, i);
        }
        if (r == 0) {
            for (Py_ssize_t i = 0; i < k; i++) {
                Py_ssize_t row = start + i;
                x.h[row] = x.phi[row] = z[i];
                x.active[row] = z[i] >= 0.0;
                x.z_pol[row] = z[i] > 0.0 ? 0.0 : z[i];
                x.z_c[row] = -TERM1(bb, i);
                x.input_rows[row] = 1;
            }
            x.inside[b] = 0;
        } else {
            double check = 0.0;
            for (Py_ssize_t i = 0; i < k; i++)
                for (long long c = 0; c < r; c++) check += TERM2(bd, i, c) * 0.0;
            for (Py_ssize_t i = 0; i < k; i++) check += z[i] * 0.0;
            /* the margin's worst case: augmented, on Phi's column r - v; plain, on the bounds */
            int worst = x.margin != NULL && r > v && v > 0, plain = x.margin != NULL && v == 0;
            double dloc[3 * 64], dphi[3 * 64], eps[64]; /* a chunk of the rows, contiguous */
            Py_ssize_t done = 0;
            long inside = 0;
            while (isfinite(check) && done < k) { /* in chunks of 64 rows */
                Py_ssize_t m = k - done < 64 ? k - done : 64;
                for (Py_ssize_t i = 0; i < m; i++)
                    for (long long c = 0; c < r; c++) dloc[i * r + c] = TERM2(bd, done + i, c);
                const double *dp = dloc;
                if (worst || plain)
                    for (Py_ssize_t i = 0; i < m; i++) {
                        double e = 0.0;
                        for (Py_ssize_t j = 0; j < n; j++)
                            e += fabs(A[(done + i) * n + j]) * x.margin[j];
                        eps[i] = e;
                    }
                if (worst) {
                    for (Py_ssize_t i = 0; i < m; i++) {
                        for (long long c = 0; c < r; c++) dphi[i * r + c] = dloc[i * r + c];
                        dphi[i * r + (r - v)] += eps[i];
                    }
                    dp = dphi;
                }
                Py_ssize_t row = start + done;
                for (Py_ssize_t i = 0; i < m; i++) {
                    x.h[row + i] = dloc[i * r];
                    x.input_rows[row + i] = 0;
                }
                inside += invariance_core(m, (long)r, x.lookahead, dp, dloc, z + done, x.gamma + row,
                                          x.taylor, plain ? eps : NULL, x.phi + row,
                                          x.active + row, x.z_pol + row);
                if (r >= 2 && x.lookahead) /* the restoration of rows outside (Phi > 0 >= h) */
                    for (Py_ssize_t i = 0; i < m; i++) {
                        double phi = x.phi[row + i];
                        if (!(phi > 0.0 && dloc[i * r] <= 0.0)) continue;
                        double scale = phi / x.restore_scale < 1.0 ? phi / x.restore_scale : 1.0;
                        double g = x.gamma[row + i] * (1.0 + (x.braking - 1.0) * scale);
                        if (plain) g -= eps[i]; /* the plain margin lowers gamma by eps_i */
                        if (g < x.z_pol[row + i]) x.z_pol[row + i] = g;
                    }
                for (Py_ssize_t i = 0; i < m; i++)
                    x.z_c[row + i] = x.z_pol[row + i] - TERM1(bb, done + i);
                done += m;
            }
            if (!isfinite(check)) result = -2 - (long)b;
            x.inside[b] = inside;
        }
        PyBuffer_Release(&bd.b);
        PyBuffer_Release(&br.b);
        PyBuffer_Release(&bb.b);
    }
    Py_DECREF(seq);
    release(&bs);
    if (refused) return NULL;
    return PyLong_FromLong(result);
}

/* impedance_core: the Cartesian impedance law (28) with joint, inertial and null-space terms and its time
 * derivative (invqp/controllers/cartesian_impedance.py states the equations; its NumPy
 * code is the reference). J, dJ: (3, n) position Jacobian of the frame and its rate;
 * M, C: (n, n) inertia and Coriolis matrices (read only when dm != 0 and, for C, order 1);
 * out: (order + 1, n); N: (n, n) the null-space projector (identity without null space);
 * gain: (n, n) the acceleration gain -J^T D J - D_q - d_M M - N D_n of the rate. */
static void impedance_core(Py_ssize_t n, long order, int ns, double dm, const double *q,
                           const double *dq, const double *ddq, const double *p,
                           const double *pd, const double *J, const double *dJ,
                           const double *g, const double *dg, const double *M,
                           const double *C, const double *qn, const double *K,
                           const double *D, const double *Dq, const double *Kn,
                           const double *Dn, double *out, double *N, double *gain) {
    double dp[3], f[3], w[64], Jw[3], AJw[3];
    for (int i = 0; i < 3; i++) {
        dp[i] = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) dp[i] += J[i * n + j] * dq[j];
        f[i] = -K[i] * (p[i] - pd[i]) - D[i] * dp[i];
    }
    double Ai[3][3] = {{0}};
    for (Py_ssize_t j = 0; j < n; j++) {
        double s = g[j] - Dq[j] * dq[j];
        for (int i = 0; i < 3; i++) s += J[i * n + j] * f[i];
        out[j] = s;
    }
    if (dm != 0.0)
        for (Py_ssize_t j = 0; j < n; j++) {
            double s = 0.0;
            for (Py_ssize_t l = 0; l < n; l++) s += M[j * n + l] * dq[l];
            out[j] -= dm * s;
        }
    for (Py_ssize_t a = 0; a < n; a++)
        for (Py_ssize_t b = 0; b < n; b++) N[a * n + b] = a == b ? 1.0 : 0.0;
    if (ns) { /* A = J J^T + lambda^2 I, its inverse by cofactors; N = I - J^T A^-1 J */
        double A[3][3];
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                double s = i == k ? 1e-6 : 0.0; /* PROJECTOR_DAMPING^2, (1 mm)^2 */
                for (Py_ssize_t j = 0; j < n; j++) s += J[i * n + j] * J[k * n + j];
                A[i][k] = s;
            }
        double c00 = A[1][1] * A[2][2] - A[1][2] * A[2][1];
        double c01 = A[0][2] * A[2][1] - A[0][1] * A[2][2];
        double c02 = A[0][1] * A[1][2] - A[0][2] * A[1][1];
        double det = A[0][0] * c00 + A[1][0] * c01 + A[2][0] * c02;
        Ai[0][0] = c00 / det; Ai[0][1] = c01 / det; Ai[0][2] = c02 / det;
        Ai[1][0] = (A[1][2] * A[2][0] - A[1][0] * A[2][2]) / det;
        Ai[1][1] = (A[0][0] * A[2][2] - A[0][2] * A[2][0]) / det;
        Ai[1][2] = (A[0][2] * A[1][0] - A[0][0] * A[1][2]) / det;
        Ai[2][0] = (A[1][0] * A[2][1] - A[1][1] * A[2][0]) / det;
        Ai[2][1] = (A[0][1] * A[2][0] - A[0][0] * A[2][1]) / det;
        Ai[2][2] = (A[0][0] * A[1][1] - A[0][1] * A[1][0]) / det;
        double AiJ[3][64];
        for (int i = 0; i < 3; i++)
            for (Py_ssize_t j = 0; j < n; j++)
                AiJ[i][j] = Ai[i][0] * J[j] + Ai[i][1] * J[n + j] + Ai[i][2] * J[2 * n + j];
        for (Py_ssize_t a = 0; a < n; a++)
            for (Py_ssize_t b = 0; b < n; b++)
                N[a * n + b] -= J[a] * AiJ[0][b] + J[n + a] * AiJ[1][b] + J[2 * n + a] * AiJ[2][b];
        for (Py_ssize_t j = 0; j < n; j++) w[j] = -Kn[j] * (q[j] - qn[j]) - Dn[j] * dq[j];
        for (Py_ssize_t a = 0; a < n; a++) {
            double s = 0.0;
            for (Py_ssize_t b = 0; b < n; b++) s += N[a * n + b] * w[b];
            out[a] += s;
        }
    }
    for (Py_ssize_t a = 0; a < n; a++)
        for (Py_ssize_t b = 0; b < n; b++) {
            double s = -(J[a] * D[0] * J[b] + J[n + a] * D[1] * J[n + b] +
                         J[2 * n + a] * D[2] * J[2 * n + b]);
            if (a == b) s -= Dq[a];
            if (dm != 0.0) s -= dm * M[a * n + b];
            if (ns) s -= N[a * n + b] * Dn[b];
            gain[a * n + b] = s;
        }
    if (order >= 1) {
        double *o1 = out + n, ddp[3], df[3];
        for (int i = 0; i < 3; i++) {
            ddp[i] = 0.0;
            for (Py_ssize_t j = 0; j < n; j++) ddp[i] += J[i * n + j] * ddq[j] + dJ[i * n + j] * dq[j];
            df[i] = -K[i] * dp[i] - D[i] * ddp[i];
        }
        for (Py_ssize_t j = 0; j < n; j++) {
            double s = dg[j] - Dq[j] * ddq[j];
            for (int i = 0; i < 3; i++) s += dJ[i * n + j] * f[i] + J[i * n + j] * df[i];
            o1[j] = s;
        }
        if (dm != 0.0)
            for (Py_ssize_t j = 0; j < n; j++) {
                double s = 0.0;
                for (Py_ssize_t l = 0; l < n; l++)
                    s += (C[j * n + l] + C[l * n + j]) * dq[l] + M[j * n + l] * ddq[l];
                o1[j] -= dm * s;
            }
        if (ns) { /* N' w + N w', N' = -(dJ^T A^-1 J + J^T A^-1 dJ - J^T A^-1 A' A^-1 J) */
            double dw[64], dJw[3], x[3], y[3], Jtw[3], dA[3][3];
            for (Py_ssize_t j = 0; j < n; j++) dw[j] = -Kn[j] * dq[j] - Dn[j] * ddq[j];
            for (int i = 0; i < 3; i++) {
                Jw[i] = dJw[i] = 0.0;
                for (Py_ssize_t j = 0; j < n; j++) {
                    Jw[i] += J[i * n + j] * w[j];
                    dJw[i] += dJ[i * n + j] * w[j];
                }
                for (int k = 0; k < 3; k++) {
                    double s = 0.0;
                    for (Py_ssize_t j = 0; j < n; j++)
                        s += dJ[i * n + j] * J[k * n + j] + J[i * n + j] * dJ[k * n + j];
                    dA[i][k] = s;
                }
            }
            for (int i = 0; i < 3; i++) AJw[i] = Ai[i][0] * Jw[0] + Ai[i][1] * Jw[1] + Ai[i][2] * Jw[2];
            /* x = A^-1 dJ w - A^-1 dA A^-1 J w; N' w = -(dJ^T A^-1 J w + J^T x) */
            for (int i = 0; i < 3; i++) Jtw[i] = dA[i][0] * AJw[0] + dA[i][1] * AJw[1] + dA[i][2] * AJw[2];
            for (int i = 0; i < 3; i++) y[i] = dJw[i] - Jtw[i];
            for (int i = 0; i < 3; i++) x[i] = Ai[i][0] * y[0] + Ai[i][1] * y[1] + Ai[i][2] * y[2];
            for (Py_ssize_t j = 0; j < n; j++) {
                double s = 0.0;
                for (int i = 0; i < 3; i++) s += dJ[i * n + j] * AJw[i] + J[i * n + j] * x[i];
                double t = 0.0;
                for (Py_ssize_t b = 0; b < n; b++) t += N[j * n + b] * dw[b];
                o1[j] += -s + t;
            }
        }
    }
}

/* impedance_at(n, order, nullspace, dm, q, dq, ddq, parent, kind, jR, jt, axis, row, Pt,
 *              support, target, g, dg, M, C, posture, K, D, Dq, Kn, Dn, out, N, gain,
 *              motion)
 * impedance_core with the frame's origin, Jacobian and rate from the compiled kinematics of
 * frame_motion (one frame: joint row, origin Pt (3,) in the joint, support (n,)), written
 * to motion (6 n + 3,): o, J_o (3, n), dJ_o (3, n). */
typedef struct {
    Py_ssize_t n, order, orders, row, motion_size;
    int nullspace;
    double dm;
    const double *q, *dq, *ddq;
    CHAIN_FIELDS;
    const double *Pt, *support, *target, *g, *dg, *M, *C, *posture, *K, *D, *Dq, *Kn, *Dn;
    double *out, *N, *gain, *motion;
} ImpedanceAtArgs;

#define T ImpedanceAtArgs
static const Arg impedance_at_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, order, 0, 1), TRUTH(T, nullspace), REAL(T, dm),
    A1(T, q, 'd', 0, 1, n), A1(T, dq, 'd', 0, 1, n), A1(T, ddq, 'd', 0, 1, n), CHAIN_ARGS(T),
    SIZE(T, row, 0, 64), A0(T, Pt, 'd', 0, 3), A1(T, support, 'd', 0, 1, n),
    A0(T, target, 'd', 0, 3), A1(T, g, 'd', 0, 1, n), A1(T, dg, 'd', 0, 1, n),
    A2(T, M, 'd', 0, 1, n, n), A2(T, C, 'd', 0, 1, n, n), A1(T, posture, 'd', 0, 1, n),
    A0(T, K, 'd', 0, 3), A0(T, D, 'd', 0, 3), A1(T, Dq, 'd', 0, 1, n), A1(T, Kn, 'd', 0, 1, n),
    A1(T, Dn, 'd', 0, 1, n), A2(T, out, 'd', OUT, 1, orders, n), A2(T, N, 'd', OUT, 1, n, n),
    A2(T, gain, 'd', OUT, 1, n, n), A1(T, motion, 'd', OUT, 1, motion_size),
};
#undef T

static PyObject *impedance_at(PyObject *self, PyObject *args) {
    static const char *fn = "impedance_at";
    ImpedanceAtArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, impedance_at_spec, COUNT(impedance_at_spec), &x) < 0)
        return NULL;
    if (x.row > x.n) {
        PyErr_Format(PyExc_ValueError,
                     "invqp.kernels._kernel.%s: argument 'row' (12) is %zd, expected 0..n = 0..%zd", fn,
                     x.row, x.n);
        return NULL;
    }
    x.orders = x.order + 1;
    x.motion_size = 6 * x.n + 3;
    if (parse_arrays(fn, args, impedance_at_spec, COUNT(impedance_at_spec), &x, &bs) < 0 ||
        chain_check(fn, x.n, x.parent, x.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Chain ch = {x.parent, x.kind, x.jR, x.jt, x.axis};
    Py_ssize_t n = x.n;
    long order = (long)x.order;
    long long row = x.row;
    int ns = x.nullspace;
    double dm = x.dm;
    const double *q = x.q, *dq = x.dq, *ddq = x.ddq, *Pt = x.Pt, *sf = x.support;
    const double *pd = x.target, *g = x.g, *dg = x.dg, *M = x.M, *C = x.C, *qn = x.posture;
    const double *K = x.K, *D = x.D, *Dq = x.Dq, *Kn = x.Kn, *Dn = x.Dn;
    double *out = x.out, *N = x.N, *gain = x.gain, *mo = x.motion;
    double Rj[64 * 9], tj[64 * 3], J[64 * 6], V[64][6], dS[64][6];
    fk(n, q, ch.parent, ch.kind, ch.jR, ch.jt, ch.axis, Rj, tj, J);
    twists(n, dq, ch.parent, J, V, dS);
    double *p = mo, *Jo = mo + 3, *dJo = mo + 3 + 3 * n;
    motion_core(n, row, Pt, sf, Rj, tj, J, V, dS, p, Jo, dJo);
    impedance_core(n, order, ns, dm, q, dq, ddq, p, pd, Jo, dJo, g, dg, M, C, qn, K, D, Dq, Kn,
                   Dn, out, N, gain);
    release(&bs);
    Py_RETURN_NONE;
}

/* implicit_nominal(n, c, dt, gain, Minv, u, x): x solving (c I - dt gain Minv) x = u, the
 * implicit step of the augmented nominal input, by Gaussian elimination with partial
 * pivoting; raises ZeroDivisionError on a singular matrix or a non-finite solution. */
typedef struct {
    Py_ssize_t n;
    double c, dt;
    const double *gain, *Minv, *u;
    double *x;
} ImplicitNominalArgs;

#define T ImplicitNominalArgs
static const Arg implicit_nominal_spec[] = {
    SIZE(T, n, 1, 64), REAL(T, c), REAL(T, dt), A2(T, gain, 'd', 0, 1, n, n),
    A2(T, Minv, 'd', 0, 1, n, n), A1(T, u, 'd', 0, 1, n), A1(T, x, 'd', OUT, 1, n),
};
#undef T

static PyObject *implicit_nominal(PyObject *self, PyObject *args) {
    static const char *fn = "implicit_nominal";
    ImplicitNominalArgs a;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, implicit_nominal_spec, COUNT(implicit_nominal_spec), &a) < 0)
        return NULL;
    if (parse_arrays(fn, args, implicit_nominal_spec, COUNT(implicit_nominal_spec), &a, &bs) <
        0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = a.n;
    double c = a.c, dt = a.dt;
    const double *G = a.gain, *Mi = a.Minv, *u = a.u;
    double *x = a.x;
    double S[64][65];
    for (Py_ssize_t i = 0; i < n; i++) {
        for (Py_ssize_t j = 0; j < n; j++) {
            double s = 0.0;
            for (Py_ssize_t l = 0; l < n; l++) s += G[i * n + l] * Mi[l * n + j];
            S[i][j] = (i == j ? c : 0.0) - dt * s;
        }
        S[i][n] = u[i];
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        Py_ssize_t piv = k;
        for (Py_ssize_t i = k + 1; i < n; i++)
            if (fabs(S[i][k]) > fabs(S[piv][k])) piv = i;
        if (!(fabs(S[piv][k]) > 0.0)) {
            release(&bs);
            PyErr_SetString(PyExc_ZeroDivisionError, "invqp.kernels._kernel.implicit_nominal: singular step matrix");
            return NULL;
        }
        if (piv != k)
            for (Py_ssize_t j = k; j <= n; j++) { double t = S[k][j]; S[k][j] = S[piv][j]; S[piv][j] = t; }
        for (Py_ssize_t i = k + 1; i < n; i++) {
            double f = S[i][k] / S[k][k];
            if (f != 0.0) for (Py_ssize_t j = k; j <= n; j++) S[i][j] -= f * S[k][j];
        }
    }
    double check = 0.0;
    for (Py_ssize_t i = n - 1; i >= 0; i--) {
        double s = S[i][n];
        for (Py_ssize_t j = i + 1; j < n; j++) s -= S[i][j] * x[j];
        x[i] = s / S[i][i];
        check += x[i] * 0.0;
    }
    release(&bs);
    if (!isfinite(check)) {
        PyErr_SetString(PyExc_ZeroDivisionError, "invqp.kernels._kernel.implicit_nominal: non-finite solution");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* qp_fast(n, k, G, h, u_no, Winv, identity, detect_tol, rank_tol, feas_tol, viol, u)
 * The analytic solution (8) of min (u - u_no)^T W (u - u_no) s.t. G u <= h from the rows
 * violated at u_no (viol = G u_no - h > detect_tol, m of them): u = u_no - W^-1 G_K^T lam,
 * (G_K W^-1 G_K^T) lam = viol_K, by Cholesky. Writes viol (k,) and u (n,). Returns
 * (code, value): code 0 with value = max(viol, 0) when no row is violated (u = u_no);
 * code 1 with value = max(G u - h) when (8) is the optimum (lam >= 0, the other rows hold
 * to feas_tol); code 2 when it is not applicable (m >= n, rank below rank_tol, lam < 0,
 * a row broken): the caller solves the QP; code 3 on a non-finite input or result. Winv
 * (n, n) is read unless identity. See invqp/qp/problem.py (CorrectiveQP._fast), its
 * reference. */
typedef struct {
    Py_ssize_t n, k;
    const double *G, *h, *u_no, *Winv;
    int identity;
    double detect_tol, rank_tol, feas_tol;
    double *viol, *u;
} QpFastArgs;

#define T QpFastArgs
static const Arg qp_fast_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), A2(T, G, 'd', 0, 1, k, n),
    A1(T, h, 'd', 0, 1, k), A1(T, u_no, 'd', 0, 1, n),
    ARRAY(T, Winv, 'd', SKIP, 1, offsetof(T, n), offsetof(T, n), NO_DIM, offsetof(T, identity)),
    TRUTH(T, identity), REAL(T, detect_tol), REAL(T, rank_tol), REAL(T, feas_tol),
    A1(T, viol, 'd', OUT, 1, k), A1(T, u, 'd', OUT, 1, n),
};
#undef T

static PyObject *qp_fast(PyObject *self, PyObject *args) {
    static const char *fn = "qp_fast";
    QpFastArgs a;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, qp_fast_spec, COUNT(qp_fast_spec), &a) < 0) return NULL;
    if (parse_arrays(fn, args, qp_fast_spec, COUNT(qp_fast_spec), &a, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = a.n, k = a.k;
    int identity = a.identity;
    double dtol = a.detect_tol, rtol = a.rank_tol, ftol = a.feas_tol;
    const double *G = a.G, *h = a.h, *u0 = a.u_no, *Wi = a.Winv;
    double *viol = a.viol, *u = a.u;
    int code;
    double value = 0.0, vmax = -INFINITY, check = 0.0;
    Py_ssize_t idx[64], m = 0;
    memcpy(u, u0, n * sizeof(double));
    for (Py_ssize_t j = 0; j < n; j++) check += u0[j] * u0[j];
    for (Py_ssize_t i = 0; i < k; i++) {
        double s = -h[i];
        for (Py_ssize_t j = 0; j < n; j++) s += G[i * n + j] * u0[j];
        viol[i] = s;
        check += s * s;
        if (s > vmax) vmax = s;
        if (s > dtol) {
            if (m < n) idx[m] = i;
            m++;
        }
    }
    if (!isfinite(check)) { code = 3; goto done; }
    if (!(vmax > dtol)) { code = 0; value = vmax > 0.0 ? vmax : 0.0; goto done; }
    if (m >= n) { code = 2; goto done; }
    double WG[64][64], S[64][64], lam[64];
    for (Py_ssize_t a = 0; a < m; a++) { /* rows of (W^-1 g_i)^T */
        const double *g = G + idx[a] * n;
        for (Py_ssize_t j = 0; j < n; j++) {
            if (identity) { WG[a][j] = g[j]; continue; }
            double s = 0.0;
            for (Py_ssize_t l = 0; l < n; l++) s += Wi[j * n + l] * g[l];
            WG[a][j] = s;
        }
    }
    for (Py_ssize_t a = 0; a < m; a++)
        for (Py_ssize_t b = 0; b <= a; b++) {
            double s = 0.0;
            for (Py_ssize_t j = 0; j < n; j++) s += WG[a][j] * G[idx[b] * n + j];
            S[a][b] = s;
        }
    /* Cholesky S = L L^T in place (lower triangle) */
    double dmin = INFINITY, dmaxv = 0.0;
    for (Py_ssize_t a = 0; a < m; a++) {
        for (Py_ssize_t b = 0; b <= a; b++) {
            double s = S[a][b];
            for (Py_ssize_t l = 0; l < b; l++) s -= S[a][l] * S[b][l];
            if (a == b) {
                if (!(s > 0.0)) { code = 2; goto done; }
                S[a][a] = sqrt(s);
                if (S[a][a] < dmin) dmin = S[a][a];
                if (S[a][a] > dmaxv) dmaxv = S[a][a];
            } else {
                S[a][b] = s / S[b][b];
            }
        }
    }
    if (m > 1 && !(dmin > rtol * dmaxv)) { code = 2; goto done; }
    for (Py_ssize_t a = 0; a < m; a++) { /* L y = viol_K, then L^T lam = y */
        double s = viol[idx[a]];
        for (Py_ssize_t l = 0; l < a; l++) s -= S[a][l] * lam[l];
        lam[a] = s / S[a][a];
    }
    for (Py_ssize_t a = m - 1; a >= 0; a--) {
        double s = lam[a];
        for (Py_ssize_t l = a + 1; l < m; l++) s -= S[l][a] * lam[l];
        lam[a] = s / S[a][a];
        if (m > 1 && lam[a] < 0.0) { code = 2; goto done; }
    }
    for (Py_ssize_t a = 0; a < m; a++)
        for (Py_ssize_t j = 0; j < n; j++) u[j] -= lam[a] * WG[a][j];
    double worst = -INFINITY, unorm = 0.0;
    for (Py_ssize_t j = 0; j < n; j++) unorm += u[j] * u[j];
    for (Py_ssize_t i = 0; i < k; i++) {
        double s = -h[i];
        for (Py_ssize_t j = 0; j < n; j++) s += G[i * n + j] * u[j];
        if (s > worst) worst = s;
    }
    if (!(worst <= ftol) || !isfinite(unorm)) { code = 2; memcpy(u, u0, n * sizeof(double)); goto done; }
    code = 1;
    value = worst;
done:
    release(&bs);
    return Py_BuildValue("(id)", code, value);
}

/* ---- the estimation kernels: rigid-body dynamics of the chain (ABA, CRBA), the extended-
 * state observer's step and the sensing compensation's prediction over the delay --------- */

/* The chain of fk with each joint's body: `body` (n, 14) per joint, in velocity order:
 * mass [kg], centre of mass (3) [m] in the joint frame, rotational inertia about it
 * (3 x 3, row-major) [kg m^2], the joint's armature [kg m^2]; gravity (3) [m/s^2] in the
 * world (invqp/robot/frames.py: inertia_table). */
typedef struct {
    Py_ssize_t n;
    const long long *parent, *kind;
    const double *jR, *jt, *axis, *body, *gravity;
} Bodies;

#define BODY_FIELDS const double *body, *gravity
#define BODY_ARGS(T) A1(T, body, 'd', 0, 14, n), A0(T, gravity, 'd', 0, 3)

/* joint k's placement in its parent at q: rotation R and translation p (fk's joint model) */
static void joint_pose(const Bodies *b, Py_ssize_t k, double q, double R[9], double p[3]) {
    const double *a = b->axis + 3 * k, *Rp = b->jR + 9 * k, *tp = b->jt + 3 * k;
    if (b->kind[k] == 0) {
        double c = cos(q), s = sin(q), v = 1.0 - c;
        double X[9] = {c + v * a[0] * a[0], v * a[0] * a[1] - s * a[2], v * a[0] * a[2] + s * a[1],
                       v * a[1] * a[0] + s * a[2], c + v * a[1] * a[1], v * a[1] * a[2] - s * a[0],
                       v * a[2] * a[0] - s * a[1], v * a[2] * a[1] + s * a[0], c + v * a[2] * a[2]};
        for (int i = 0; i < 3; i++) {
            p[i] = tp[i];
            for (int j = 0; j < 3; j++)
                R[3 * i + j] = Rp[3 * i] * X[j] + Rp[3 * i + 1] * X[3 + j] + Rp[3 * i + 2] * X[6 + j];
        }
    } else {
        memcpy(R, Rp, 9 * sizeof(double));
        for (int i = 0; i < 3; i++)
            p[i] = tp[i] + (Rp[3 * i] * a[0] + Rp[3 * i + 1] * a[1] + Rp[3 * i + 2] * a[2]) * q;
    }
}

/* joint k's motion subspace (linear; angular) in its own frame */
static void joint_axis(const Bodies *b, Py_ssize_t k, double S[6]) {
    const double *a = b->axis + 3 * k;
    int r = b->kind[k] == 0;
    for (int i = 0; i < 3; i++) { S[i] = r ? 0.0 : a[i]; S[3 + i] = r ? a[i] : 0.0; }
}

/* a motion (v, w) of the parent frame seen in the child's (R, p): (R^T (v - p x w), R^T w) */
static void motion_in(const double R[9], const double p[3], const double *m, double *out) {
    double c[3], w[6];
    cross(p, m + 3, c);
    for (int i = 0; i < 3; i++) { w[i] = m[i] - c[i]; w[3 + i] = m[3 + i]; }
    for (int i = 0; i < 3; i++) {
        out[i] = R[i] * w[0] + R[3 + i] * w[1] + R[6 + i] * w[2];
        out[3 + i] = R[i] * w[3] + R[3 + i] * w[4] + R[6 + i] * w[5];
    }
}

/* a force (f, n) of the child frame (R, p) seen in the parent's: (R f, R n + p x R f) */
static void force_out(const double R[9], const double p[3], const double *f, double *out) {
    double F[3], N[3], c[3];
    for (int i = 0; i < 3; i++) {
        F[i] = R[3 * i] * f[0] + R[3 * i + 1] * f[1] + R[3 * i + 2] * f[2];
        N[i] = R[3 * i] * f[3] + R[3 * i + 1] * f[4] + R[3 * i + 2] * f[5];
    }
    cross(p, F, c);
    for (int i = 0; i < 3; i++) { out[i] = F[i]; out[3 + i] = N[i] + c[i]; }
}

/* the 6 x 6 spatial inertia of a body row (mass m, com c, inertia Ic about the com):
 * [[m E, -m [c]x], [m [c]x, Ic - m [c]x [c]x]] */
static void body_matrix(const double *row, double I[36]) {
    double m = row[0];
    const double *c = row + 1, *Ic = row + 4;
    double X[9] = {0.0, -c[2], c[1], c[2], 0.0, -c[0], -c[1], c[0], 0.0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double xx = X[3 * i] * X[j] + X[3 * i + 1] * X[3 + j] + X[3 * i + 2] * X[6 + j];
            I[6 * i + j] = i == j ? m : 0.0;
            I[6 * i + 3 + j] = -m * X[3 * i + j];
            I[6 * (3 + i) + j] = m * X[3 * i + j];
            I[6 * (3 + i) + 3 + j] = Ic[3 * i + j] - m * xx;
        }
}

static void mat6_vec(const double I[36], const double *v, double *out) {
    for (int i = 0; i < 6; i++) {
        const double *r = I + 6 * i;
        out[i] = r[0] * v[0] + r[1] * v[1] + r[2] * v[2] + r[3] * v[3] + r[4] * v[4] + r[5] * v[5];
    }
}

/* out = X Y and out = X Y^T (3 x 3, row-major) */
static void mm3(const double *X, const double *Y, double *out) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] = X[3 * i] * Y[j] + X[3 * i + 1] * Y[3 + j] + X[3 * i + 2] * Y[6 + j];
}

static void mm3t(const double *X, const double *Y, double *out) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] =
                X[3 * i] * Y[3 * j] + X[3 * i + 1] * Y[3 * j + 1] + X[3 * i + 2] * Y[3 * j + 2];
}

/* add X^T I X to Ip: the child's (R, p) inertia I = [[A, B], [B^T, C]] seen in the parent
 * frame: rotated, A1 = R A R^T (B1, C1 likewise), then moved by P = [p]x:
 * [[A1, B1 - A1 P], [., C1 + P B1 + (P B1)^T - P A1 P]] */
static void inertia_out(const double R[9], const double p[3], const double I[36], double Ip[36]) {
    double A[9], B[9], C[9], Y[9], A1[9], B1[9], C1[9], AP[9], PB[9], PAP[9];
    double P[9] = {0.0, -p[2], p[1], p[2], 0.0, -p[0], -p[1], p[0], 0.0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            A[3 * i + j] = I[6 * i + j];
            B[3 * i + j] = I[6 * i + 3 + j];
            C[3 * i + j] = I[6 * (3 + i) + 3 + j];
        }
    mm3t(A, R, Y); mm3(R, Y, A1);
    mm3t(B, R, Y); mm3(R, Y, B1);
    mm3t(C, R, Y); mm3(R, Y, C1);
    mm3(A1, P, AP);
    mm3(P, B1, PB);
    mm3(P, AP, PAP);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double b = B1[3 * i + j] - AP[3 * i + j];
            Ip[6 * i + j] += A1[3 * i + j];
            Ip[6 * i + 3 + j] += b;
            Ip[6 * (3 + j) + i] += b;
            Ip[6 * (3 + i) + 3 + j] += C1[3 * i + j] + PB[3 * i + j] + PB[3 * j + i] - PAP[3 * i + j];
        }
}

/* the poses (R, p) and axes S of every joint at q */
static void poses(const Bodies *b, const double *q, double R[][9], double P[][3], double S[][6]) {
    for (Py_ssize_t k = 0; k < b->n; k++) {
        joint_pose(b, k, q[k], R[k], P[k]);
        joint_axis(b, k, S[k]);
    }
}

/* q'' = ABA(q, q', tau) (Featherstone's articulated-body algorithm in the joint frames, as
 * Pinocchio's aba: gravity as the base's acceleration -g, armature on each joint) */
static void aba(const Bodies *b, const double *q, const double *v, const double *tau,
                double *ddq) {
    Py_ssize_t n = b->n;
    double R[64][9], P[64][3], S[64][6], V[64][6], C[64][6], IA[64][36], PA[64][6];
    double U[64][6], D[64], u[64], A[64][6];
    poses(b, q, R, P, S);
    for (Py_ssize_t k = 0; k < n; k++) {
        double vj[6], h[6];
        for (int i = 0; i < 6; i++) vj[i] = S[k][i] * v[k];
        if (b->parent[k] < 0) memset(V[k], 0, sizeof V[k]);
        else motion_in(R[k], P[k], V[b->parent[k]], V[k]);
        for (int i = 0; i < 6; i++) V[k][i] += vj[i];
        mcross(V[k], vj, C[k]);
        body_matrix(b->body + 14 * k, IA[k]);
        mat6_vec(IA[k], V[k], h);
        /* v x* h = (w x f, w x n + v x f) */
        double a1[3], a2[3], a3[3];
        cross(V[k] + 3, h, a1);
        cross(V[k] + 3, h + 3, a2);
        cross(V[k], h, a3);
        for (int i = 0; i < 3; i++) { PA[k][i] = a1[i]; PA[k][3 + i] = a2[i] + a3[i]; }
    }
    for (Py_ssize_t k = n - 1; k >= 0; k--) {
        mat6_vec(IA[k], S[k], U[k]);
        double d = b->body[14 * k + 13], s = 0.0;
        for (int i = 0; i < 6; i++) { d += S[k][i] * U[k][i]; s += S[k][i] * PA[k][i]; }
        D[k] = d;
        u[k] = tau[k] - s;
        long long p = b->parent[k];
        if (p < 0) continue;
        double Ia[36], pa[6], t[6], f[6], Ud[6], ud = u[k] / d;
        for (int i = 0; i < 6; i++) Ud[i] = U[k][i] / d;
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 6; j++) Ia[6 * i + j] = IA[k][6 * i + j] - U[k][i] * Ud[j];
        mat6_vec(Ia, C[k], t);
        for (int i = 0; i < 6; i++) pa[i] = PA[k][i] + t[i] + U[k][i] * ud;
        inertia_out(R[k], P[k], Ia, IA[p]);
        force_out(R[k], P[k], pa, f);
        for (int i = 0; i < 6; i++) PA[p][i] += f[i];
    }
    const double a0[6] = {-b->gravity[0], -b->gravity[1], -b->gravity[2], 0.0, 0.0, 0.0};
    for (Py_ssize_t k = 0; k < n; k++) {
        long long p = b->parent[k];
        motion_in(R[k], P[k], p < 0 ? a0 : A[p], A[k]);
        double s = 0.0;
        for (int i = 0; i < 6; i++) { A[k][i] += C[k][i]; s += U[k][i] * A[k][i]; }
        ddq[k] = (u[k] - s) / D[k];
        for (int i = 0; i < 6; i++) A[k][i] += S[k][i] * ddq[k];
    }
}

/* M(q) (n, n) by the composite rigid-body algorithm (as Pinocchio's crba, armature on the
 * diagonal), both triangles */
static void crba(const Bodies *b, const double *q, double *M) {
    Py_ssize_t n = b->n;
    double R[64][9], P[64][3], S[64][6], Ic[64][36];
    poses(b, q, R, P, S);
    for (Py_ssize_t k = 0; k < n; k++) body_matrix(b->body + 14 * k, Ic[k]);
    for (Py_ssize_t k = n - 1; k >= 0; k--)
        if (b->parent[k] >= 0) inertia_out(R[k], P[k], Ic[k], Ic[b->parent[k]]);
    for (Py_ssize_t k = 0; k < n; k++) {
        double F[6], G[6], s = b->body[14 * k + 13];
        mat6_vec(Ic[k], S[k], F);
        for (int i = 0; i < 6; i++) s += S[k][i] * F[i];
        M[k * n + k] = s;
        for (Py_ssize_t j = k; b->parent[j] >= 0;) {
            force_out(R[j], P[j], F, G);
            memcpy(F, G, sizeof F);
            j = b->parent[j];
            s = 0.0;
            for (int i = 0; i < 6; i++) s += S[j][i] * F[i];
            M[j * n + k] = M[k * n + j] = s;
        }
    }
}

/* q'' = ABA(q, q', tau - D q') with the joint damping D (RobotModel.forward_dynamics) */
static void damped_aba(const Bodies *b, const double *damping, const double *q,
                       const double *dq, const double *tau, double *ddq) {
    double t[64];
    for (Py_ssize_t k = 0; k < b->n; k++) t[k] = tau[k] - damping[k] * dq[k];
    aba(b, q, dq, t, ddq);
}

/* extended_state_step(n, parent, kind, jR, jt, axis, body, gravity, damping, gains, dt, q,
 *                     tau, x, torque, rate)
 * One step of invqp/estimation/observers/extended_state.py (ExtendedStateObserver.update,
 * its reference): x (3, n) = (q, v, w) is advanced in place, a = ABA(q, v, tau - D v),
 * predict with A, B of period dt, correct with the gains L (3,) from the measured q; the
 * estimate M(q) w is written to torque (n,), whose previous value gives rate (n,) =
 * (new - old) / dt. */
typedef struct {
    Py_ssize_t n;
    CHAIN_FIELDS;
    BODY_FIELDS;
    const double *damping, *gains;
    double dt;
    const double *q, *tau;
    double *x, *torque, *rate;
} ExtendedStateArgs;

#define T ExtendedStateArgs
static const Arg extended_state_step_spec[] = {
    SIZE(T, n, 1, 64), CHAIN_ARGS(T), BODY_ARGS(T), A1(T, damping, 'd', 0, 1, n),
    A0(T, gains, 'd', 0, 3), REAL(T, dt), A1(T, q, 'd', 0, 1, n), A1(T, tau, 'd', 0, 1, n),
    A1(T, x, 'd', OUT, 3, n), A1(T, torque, 'd', OUT, 1, n), A1(T, rate, 'd', OUT, 1, n),
};
#undef T

static PyObject *extended_state_step(PyObject *self, PyObject *args) {
    static const char *fn = "extended_state_step";
    ExtendedStateArgs a;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, extended_state_step_spec, COUNT(extended_state_step_spec), &a) < 0)
        return NULL;
    if (!(a.dt > 0.0)) {
        PyErr_Format(PyExc_ValueError, "invqp.kernels._kernel.%s: argument 'dt' is %R, expected a "
                     "period > 0 [s]", fn, PyTuple_GET_ITEM(args, 10));
        return NULL;
    }
    if (parse_arrays(fn, args, extended_state_step_spec, COUNT(extended_state_step_spec), &a, &bs) <
            0 ||
        chain_check(fn, a.n, a.parent, a.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Bodies b = {a.n, a.parent, a.kind, a.jR, a.jt, a.axis, a.body, a.gravity};
    Py_ssize_t n = a.n;
    double h = a.dt, h2 = h * h / 2, *x = a.x, *x0 = x, *x1 = x + n, *x2 = x + 2 * n;
    const double *L = a.gains;
    double acc[64], M[64 * 64];
    damped_aba(&b, a.damping, x0, x1, a.tau, acc);
    for (Py_ssize_t k = 0; k < n; k++) {
        double p0 = x0[k] + h * x1[k] + h2 * x2[k] + h2 * acc[k];
        double p1 = x1[k] + h * x2[k] + h * acc[k];
        double p2 = x2[k];
        double e = a.q[k] - p0;
        x0[k] = p0 + L[0] * e;
        x1[k] = p1 + L[1] * e;
        x2[k] = p2 + L[2] * e;
    }
    crba(&b, x0, M);
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) s += M[i * n + j] * x2[j];
        a.rate[i] = (s - a.torque[i]) / h;
        a.torque[i] = s;
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* momentum_step(n, parent, kind, jR, jt, axis, body, gravity, damping, gain, dt, order, q, dq,
 *               tau, terms, raw, r, rate)
 * One update of invqp/estimation/observers/momentum.py (MomentumObserver.update, its
 * reference MomentumObserver._step_reference, Pinocchio's crba, Coriolis matrix and
 * gravity). At (q, q') the generalized momentum p = M(q) q' [Nm s] and
 * beta = C^T q' - g - D q' [Nm] in one pass over the chain: with the body velocities V_k,
 * the subtree momenta H_k = sum over k's subtree of I_j V_j and the subtree gravity forces
 * F_k = sum of I_j a_j (a_j the base's acceleration -gravity seen in body j), all in joint
 * k's frame, p_k = S_k . H_k + armature_k q'_k, g_k = S_k . F_k and
 * (C^T q')_k = d/dq_k (1/2 q'^T M q') = (V_k x S_k) . H_k (a turn of joint k moves its
 * subtree's velocities by S_k x (V - V_parent); the inertias' own turn cancels all but the
 * parent's velocity term, and V_parent x S_k = V_k x S_k). terms (2, n) holds the previous
 * (p, beta) and receives the new ones. With tau (n,) the mean torque of the interval dt
 * [s] > 0 (None: only the terms, e.g. the first measurement):
 * y = (p - p_prev) / dt - tau - (beta + beta_prev) / 2,
 * raw += (1 - e^{-gain dt}) (y - raw), r = raw (order 1) or r += (1 - e^{-gain dt})
 * (raw - r) (order 2), rate = (r_new - r_old) / dt. */
typedef struct {
    Py_ssize_t n;
    CHAIN_FIELDS;
    BODY_FIELDS;
    const double *damping;
    double gain, dt;
    Py_ssize_t order;
    const double *q, *dq, *tau;
    double *terms, *raw, *r, *rate;
} MomentumArgs;

#define T MomentumArgs
static const Arg momentum_step_spec[] = {
    SIZE(T, n, 1, 64), CHAIN_ARGS(T), BODY_ARGS(T), A1(T, damping, 'd', 0, 1, n), REAL(T, gain),
    REAL(T, dt), SIZE(T, order, 1, 2), A1(T, q, 'd', 0, 1, n), A1(T, dq, 'd', 0, 1, n),
    A1(T, tau, 'd', OPTIONAL, 1, n), A1(T, terms, 'd', OUT, 2, n), A1(T, raw, 'd', OUT, 1, n),
    A1(T, r, 'd', OUT, 1, n), A1(T, rate, 'd', OUT, 1, n),
};
#undef T

/* p = M(q) q' and beta = C^T q' - g - D q' of the chain (see momentum_step) */
static void momentum_terms(const Bodies *b, const double *damping, const double *q,
                           const double *dq, double *p, double *beta) {
    Py_ssize_t n = b->n;
    double R[64][9], P[64][3], S[64][6], V[64][6], A[64][6], H[64][6], F[64][6];
    const double a0[6] = {-b->gravity[0], -b->gravity[1], -b->gravity[2], 0.0, 0.0, 0.0};
    poses(b, q, R, P, S);
    for (Py_ssize_t k = 0; k < n; k++) {
        long long up = b->parent[k];
        double I[36];
        if (up < 0) memset(V[k], 0, sizeof V[k]);
        else motion_in(R[k], P[k], V[up], V[k]);
        for (int i = 0; i < 6; i++) V[k][i] += S[k][i] * dq[k];
        motion_in(R[k], P[k], up < 0 ? a0 : A[up], A[k]);
        body_matrix(b->body + 14 * k, I);
        mat6_vec(I, V[k], H[k]);
        mat6_vec(I, A[k], F[k]);
    }
    for (Py_ssize_t k = n - 1; k >= 0; k--) {
        double w[6], mom = b->body[14 * k + 13] * dq[k], ct = 0.0, g = 0.0;
        mcross(V[k], S[k], w);
        for (int i = 0; i < 6; i++) {
            mom += S[k][i] * H[k][i];
            ct += w[i] * H[k][i];
            g += S[k][i] * F[k][i];
        }
        p[k] = mom;
        beta[k] = ct - g - damping[k] * dq[k];
        long long up = b->parent[k];
        if (up < 0) continue;
        double f[6];
        force_out(R[k], P[k], H[k], f);
        for (int i = 0; i < 6; i++) H[up][i] += f[i];
        force_out(R[k], P[k], F[k], f);
        for (int i = 0; i < 6; i++) F[up][i] += f[i];
    }
}

static PyObject *momentum_step(PyObject *self, PyObject *args) {
    static const char *fn = "momentum_step";
    MomentumArgs a;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, momentum_step_spec, COUNT(momentum_step_spec), &a) < 0)
        return NULL;
    if (!(a.gain > 0.0)) {
        PyErr_Format(PyExc_ValueError, "invqp.kernels._kernel.%s: argument 'gain' (9) is %R, "
                     "expected an observer bandwidth > 0 [1/s]", fn, PyTuple_GET_ITEM(args, 9));
        return NULL;
    }
    if (PyTuple_GET_ITEM(args, 14) != Py_None && !(a.dt > 0.0)) {
        PyErr_Format(PyExc_ValueError, "invqp.kernels._kernel.%s: argument 'dt' (10) is %R, "
                     "expected a period > 0 [s]", fn, PyTuple_GET_ITEM(args, 10));
        return NULL;
    }
    if (parse_arrays(fn, args, momentum_step_spec, COUNT(momentum_step_spec), &a, &bs) < 0 ||
        chain_check(fn, a.n, a.parent, a.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Bodies b = {a.n, a.parent, a.kind, a.jR, a.jt, a.axis, a.body, a.gravity};
    Py_ssize_t n = a.n;
    double p[64], beta[64], *p0 = a.terms, *beta0 = a.terms + n;
    momentum_terms(&b, a.damping, a.q, a.dq, p, beta);
    if (a.tau) {
        double h = a.dt, k = -expm1(-a.gain * h);
        for (Py_ssize_t i = 0; i < n; i++) {
            double y = (p[i] - p0[i]) / h - a.tau[i] - 0.5 * (beta[i] + beta0[i]);
            double raw = a.raw[i] + k * (y - a.raw[i]), old = a.r[i];
            double r = a.order == 1 ? raw : old + k * (raw - old);
            a.raw[i] = raw;
            a.r[i] = r;
            a.rate[i] = (r - old) / h;
        }
    }
    memcpy(p0, p, n * sizeof(double));
    memcpy(beta0, beta, n * sizeof(double));
    release(&bs);
    Py_RETURN_NONE;
}

/* sensing_predict(n, k, m, parent, kind, jR, jt, axis, body, gravity, damping, coefficients,
 *                 disturbance, dt, alpha, half, acceleration, velocity_lag, lag, q, dq)
 * The state prediction of invqp/estimation/sensing.py (SensingCompensator.predict, its
 * reference SensingCompensator._predict_reference). The velocity lag (n,) is first
 * advanced in place by one sample when acceleration (n,) is given (None: no new sample):
 * lag <- (1 - alpha) (lag + dt a) + alpha half a; with velocity_lag, dq += lag. Then for
 * each of the k cycles of coefficients (k, m, n), oldest first, the torque
 * tau(s) = sum_j c_j s^j / j! of that cycle, two midpoint steps of dt / 2 of the model
 * q'' = ABA(q, q', tau(s) + disturbance - D q') (disturbance None: 0); (q, dq) advanced in
 * place. */
typedef struct {
    Py_ssize_t n, k, m;
    CHAIN_FIELDS;
    BODY_FIELDS;
    const double *damping, *coefficients, *disturbance;
    double dt, alpha, half;
    const double *acceleration;
    int velocity_lag;
    double *lag, *q, *dq;
} SensingPredictArgs;

#define T SensingPredictArgs
static const Arg sensing_predict_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), SIZE(T, m, 1, 16), CHAIN_ARGS(T),
    BODY_ARGS(T), A1(T, damping, 'd', 0, 1, n), A3(T, coefficients, 'd', 0, 1, k, m, n),
    A1(T, disturbance, 'd', OPTIONAL, 1, n), REAL(T, dt), REAL(T, alpha), REAL(T, half),
    A1(T, acceleration, 'd', OPTIONAL, 1, n), TRUTH(T, velocity_lag), A1(T, lag, 'd', OUT, 1, n),
    A1(T, q, 'd', OUT, 1, n), A1(T, dq, 'd', OUT, 1, n),
};
#undef T

/* tau(s) + d: sum_j (c_j s^j) / j! over the m rows of c, as sensing.ramp_value */
static void ramp_at(Py_ssize_t n, Py_ssize_t m, const double *c, double s, const double *d,
                    double *out) {
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = 0.0, fact = 1.0;
        for (Py_ssize_t j = 0; j < m; j++) {
            if (j > 1) fact *= (double)j;
            double sj = j == 0 ? 1.0 : j == 1 ? s : pow(s, (double)j); /* pow's, exactly */
            v += c[j * n + i] * sj / fact;
        }
        out[i] = v + d[i];
    }
}

static PyObject *sensing_predict(PyObject *self, PyObject *args) {
    static const char *fn = "sensing_predict";
    SensingPredictArgs a;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, sensing_predict_spec, COUNT(sensing_predict_spec), &a) < 0)
        return NULL;
    if (parse_arrays(fn, args, sensing_predict_spec, COUNT(sensing_predict_spec), &a, &bs) < 0 ||
        chain_check(fn, a.n, a.parent, a.kind) < 0) {
        release(&bs);
        return NULL;
    }
    Bodies b = {a.n, a.parent, a.kind, a.jR, a.jt, a.axis, a.body, a.gravity};
    Py_ssize_t n = a.n, m = a.m;
    double h = 0.5 * a.dt, *q = a.q, *dq = a.dq, *lag = a.lag;
    double tau[64], a1[64], a2[64], qm[64], dqm[64], zero[64];
    const double *acc = a.acceleration, *dist = a.disturbance ? a.disturbance : zero;
    if (acc) {
        double keep = 1.0 - a.alpha, ah = a.alpha * a.half;
        for (Py_ssize_t j = 0; j < n; j++) lag[j] = keep * (lag[j] + a.dt * acc[j]) + ah * acc[j];
    }
    if (a.velocity_lag)
        for (Py_ssize_t j = 0; j < n; j++) dq[j] = dq[j] + lag[j];
    for (Py_ssize_t j = 0; j < n; j++) zero[j] = 0.0;
    for (Py_ssize_t c = 0; c < a.k; c++) {
        const double *coeffs = a.coefficients + c * m * n;
        for (int i = 0; i < 2; i++) {
            double s = i * h;
            ramp_at(n, m, coeffs, s, dist, tau);
            damped_aba(&b, a.damping, q, dq, tau, a1);
            for (Py_ssize_t j = 0; j < n; j++) {
                qm[j] = q[j] + 0.5 * h * dq[j];
                dqm[j] = dq[j] + 0.5 * h * a1[j];
            }
            ramp_at(n, m, coeffs, s + 0.5 * h, dist, tau);
            damped_aba(&b, a.damping, qm, dqm, tau, a2);
            for (Py_ssize_t j = 0; j < n; j++) {
                q[j] = q[j] + h * dqm[j];
                dq[j] = dq[j] + h * a2[j];
            }
        }
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* pair_features(k, code, size, mesh, shape_a, shape_b, witness_a, witness_b, apart,
 *               rotation_a, rotation_b, m, plane_range, p, normals, offsets,
 *               vertex_range, nv, vertices, tol, parallel, aligned, kind, point_a, point_b,
 *               dir_a, dir_b,
 *               circle, radius)
 * The features holding the closest points Coal found for k pairs of shapes (the feature
 * path's robot body a and obstacle b; FeaturePath._closest_features): what Shape.classify
 * and reduce_pair do, pair by pair (the NumPy reference is
 * PairClassifier.classify_reference). Shapes: code (S,) int64 (SHAPE_*, 5 a convex mesh),
 * size (S, 4) as shape_codes.shape_code gives it, mesh (S,) the convex mesh's index (-1:
 * none); pair i of shapes shape_a[i], shape_b[i]. witness_a (k, 2, 3): both closest points
 * (a's, b's) in a's frame, witness_b (k, 2, 3) in b's frame [m]; apart (k,): the shapes are
 * apart (then boxes, capsules and cylinders classify the other point's Voronoi region);
 * rotation_a, rotation_b (k, 3, 3) the shapes' world orientations. Convex mesh j: planes
 * plane_range[j] = (first, count) of normals (p, 3), offsets (p,), and hull vertices
 * vertex_range[j] of vertices (nv, 3). tol [m]: a point this near a face boundary is on
 * it; parallel: two lines whose |a x b| is below it are parallel (the first is reduced);
 * aligned: ALIGNED of reduce_pair (lines whose points' gap is off their common normal). Writes the feature kinds (k, 2) (0 point, 1 line, 2 plane, 3 circle), each
 * feature's point and direction in its shape's frame (point_a, point_b, dir_a, dir_b (k,
 * 3); a point's direction 0), the circles' radii (k, 2) and the two radii around the
 * cores (k,) [m]. */

typedef struct {
    Py_ssize_t k, S, m, p, nv;
    const long long *code;
    const double *size;
    const long long *mesh, *shape_a, *shape_b;
    const double *witness_a, *witness_b;
    const unsigned char *apart;
    const double *rotation_a, *rotation_b;
    const long long *plane_range;
    const double *normals, *offsets;
    const long long *vertex_range;
    const double *vertices;
    double tol, parallel, aligned;
    long long *kind;
    double *point_a, *point_b, *dir_a, *dir_b, *circle, *radius;
} PairFeaturesArgs;

#define T PairFeaturesArgs
static const Arg pair_features_spec[] = {
    SIZE(T, k, 0, PY_SSIZE_T_MAX),
    ARRAY(T, code, 'q', LENGTH, 1, offsetof(T, S), NO_DIM, NO_DIM, offsetof(T, S)),
    A1(T, size, 'd', 0, 4, S), A1(T, mesh, 'q', 0, 1, S), A1(T, shape_a, 'q', 0, 1, k),
    A1(T, shape_b, 'q', 0, 1, k), A1(T, witness_a, 'd', 0, 6, k), A1(T, witness_b, 'd', 0, 6, k),
    A1(T, apart, 'b', 0, 1, k), A1(T, rotation_a, 'd', 0, 9, k), A1(T, rotation_b, 'd', 0, 9, k),
    SIZE(T, m, 0, PY_SSIZE_T_MAX), A1(T, plane_range, 'q', 0, 2, m), SIZE(T, p, 0, PY_SSIZE_T_MAX),
    A1(T, normals, 'd', 0, 3, p), A1(T, offsets, 'd', 0, 1, p), A1(T, vertex_range, 'q', 0, 2, m),
    SIZE(T, nv, 0, PY_SSIZE_T_MAX), A1(T, vertices, 'd', 0, 3, nv), REAL(T, tol),
    REAL(T, parallel), REAL(T, aligned),
    A1(T, kind, 'q', OUT, 2, k), A1(T, point_a, 'd', OUT, 3, k), A1(T, point_b, 'd', OUT, 3, k),
    A1(T, dir_a, 'd', OUT, 3, k), A1(T, dir_b, 'd', OUT, 3, k), A1(T, circle, 'd', OUT, 2, k),
    A1(T, radius, 'd', OUT, 1, k),
};
#undef T

/* the closest point of a box, capsule or cylinder to y (its frame), 0 if y is inside
 * (Shape.voronoi) */
static int voronoi(long long code, const double *s, const double *y, double *out) {
    if (code == SHAPE_BOX) {
        if (fabs(y[0]) <= s[0] && fabs(y[1]) <= s[1] && fabs(y[2]) <= s[2]) return 0;
        for (int i = 0; i < 3; i++) out[i] = fmin(fmax(y[i], -s[i]), s[i]);
        return 1;
    }
    double half = s[0], R = s[1];
    if (code == SHAPE_CAPSULE) {
        double cz = fmin(fmax(y[2], -half), half);
        double gap = sqrt(y[0] * y[0] + y[1] * y[1] + (y[2] - cz) * (y[2] - cz));
        if (gap <= R) return 0;
        double f = R / gap;
        out[0] = y[0] * f; out[1] = y[1] * f; out[2] = cz + (y[2] - cz) * f;
        return 1;
    }
    double rho = hypot(y[0], y[1]); /* a cylinder */
    if (rho <= R && fabs(y[2]) <= half) return 0;
    double f = rho > 0.0 ? fmin(1.0, R / rho) : 1.0;
    out[0] = y[0] * f; out[1] = y[1] * f; out[2] = fmin(fmax(y[2], -half), half);
    return 1;
}

/* the shapes of a pair kernel: code (S,) (SHAPE_*), size (S, 4) (shape_codes.py), mesh
 * (S,) each convex mesh's index into the Hulls (-1: none) */
typedef struct {
    Py_ssize_t S;
    const long long *code, *mesh;
    const double *size;
} Shapes;

/* 0 when every shape has a code in 0..5 (5 with a mesh of h), else -1 with ValueError */
static int shapes_ok(const char *fn, const Shapes *sh, const Hulls *h) {
    for (Py_ssize_t s = 0; s < sh->S; s++) {
        long long c = sh->code[s], j = sh->mesh[s];
        if (c < SHAPE_SPHERE || c > SHAPE_CONVEX || (c == SHAPE_CONVEX && (j < 0 || j >= h->m))) {
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.%s: argument 'code' (1): shape %zd has code %lld "
                         "and mesh %lld, expected a code in 0..5 (5 with a mesh in 0..%zd)",
                         fn, s, c, j, h->m - 1);
            return -1;
        }
    }
    return 0;
}

/* the feature of shape s holding its closest point x (its frame); `other`: the other
 * shape's closest point when apart, else NULL (Shape.classify) */
static void classify_shape(const Shapes *a, const Hulls *h, long long s, const double *x,
                           const double *other, Feature *f) {
    long long code = a->code[s];
    const double *sz = a->size + 4 * s;
    double tol = h->tol, p[3] = {x[0], x[1], x[2]};
    if (code == SHAPE_SPHERE) {
        set_feature(f, FEAT_POINT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, sz[0], 0.0);
        return;
    }
    if (code == SHAPE_HALFSPACE) {
        set_feature(f, FEAT_PLANE, sz[3] * sz[0], sz[3] * sz[1], sz[3] * sz[2], sz[0], sz[1],
                    sz[2], 0.0, 0.0);
        return;
    }
    if (code == SHAPE_CONVEX) {
        mesh_feature(h, a->mesh[s], x, f);
        return;
    }
    if (other != NULL) {
        double region[3];
        if (voronoi(code, sz, other, region)) memcpy(p, region, sizeof p);
    }
    if (code == SHAPE_BOX) {
        int on[3], count = 0;
        for (int i = 0; i < 3; i++) on[i] = fabs(p[i]) >= sz[i] - tol;
        if (!on[0] && !on[1] && !on[2]) { /* inside: the nearest face (the first of ties) */
            int best = 0;
            for (int i = 1; i < 3; i++)
                if (sz[i] - fabs(p[i]) < sz[best] - fabs(p[best])) best = i;
            on[best] = 1;
        }
        double snapped[3], sign[3];
        for (int i = 0; i < 3; i++) {
            sign[i] = p[i] >= 0.0 ? 1.0 : -1.0;
            snapped[i] = on[i] ? sign[i] * sz[i] : 0.0;
            count += on[i];
        }
        double d[3] = {0.0, 0.0, 0.0};
        int kind = count == 1 ? FEAT_PLANE : count == 2 ? FEAT_LINE : FEAT_POINT;
        for (int i = 0; i < 3; i++) {
            if (count == 1 && on[i]) d[i] = sign[i];
            if (count == 2 && !on[i]) d[i] = 1.0;
        }
        set_feature(f, kind, snapped[0], snapped[1], snapped[2], d[0], d[1], d[2], 0.0, 0.0);
        return;
    }
    double half = sz[0], R = sz[1];
    if (code == SHAPE_CAPSULE) {
        if (fabs(p[2]) < half - tol) set_feature(f, FEAT_LINE, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, R, 0.0);
        else set_feature(f, FEAT_POINT, 0.0, 0.0, copysign(half, p[2]), 0.0, 0.0, 0.0, R, 0.0);
        return;
    }
    double rho = hypot(p[0], p[1]); /* a cylinder */
    int side = rho >= R - tol, cap = fabs(p[2]) >= half - tol;
    if (!side && !cap) {
        side = (R - rho) < (half - fabs(p[2]));
        cap = !side;
    }
    double zc = copysign(half, p[2]);
    if (side && cap) set_feature(f, FEAT_CIRCLE, 0.0, 0.0, zc, 0.0, 0.0, 1.0, 0.0, R);
    else if (side) set_feature(f, FEAT_LINE, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, R, 0.0);
    else set_feature(f, FEAT_PLANE, 0.0, 0.0, zc, 0.0, 0.0, copysign(1.0, p[2]), 0.0, 0.0);
}

/* the point of a feature's core nearest x (core_point), as a POINT feature (radius kept) */
static void reduce_to_point(Feature *f, const double *x) {
    double *pt = f->point, *dir = f->dir, rel[3], t;
    for (int i = 0; i < 3; i++) rel[i] = x[i] - pt[i];
    t = dir[0] * rel[0] + dir[1] * rel[1] + dir[2] * rel[2];
    if (f->kind == FEAT_LINE) {
        for (int i = 0; i < 3; i++) pt[i] = pt[i] + dir[i] * t;
    } else if (f->kind == FEAT_PLANE) {
        for (int i = 0; i < 3; i++) pt[i] = x[i] - dir[i] * t;
    } else if (f->kind == FEAT_CIRCLE) {
        double radial[3];
        for (int i = 0; i < 3; i++) radial[i] = rel[i] - dir[i] * t;
        double nr = sqrt(radial[0] * radial[0] + radial[1] * radial[1] + radial[2] * radial[2]);
        if (nr < 1e-12) { /* on the axis: any rim point is nearest */
            const double ex[3] = {1.0, 0.0, 0.0}, ey[3] = {0.0, 1.0, 0.0};
            cross(dir, ex, radial);
            nr = sqrt(radial[0] * radial[0] + radial[1] * radial[1] + radial[2] * radial[2]);
            if (nr < 1e-6) {
                cross(dir, ey, radial);
                nr = sqrt(radial[0] * radial[0] + radial[1] * radial[1] + radial[2] * radial[2]);
            }
        }
        for (int i = 0; i < 3; i++) pt[i] = pt[i] + radial[i] / nr * f->circle;
    }
    f->kind = FEAT_POINT;
    f->circle = 0.0;
}

static void rotate(const double *R, const double *v, double *out) {
    for (int i = 0; i < 3; i++) out[i] = R[3 * i] * v[0] + R[3 * i + 1] * v[1] + R[3 * i + 2] * v[2];
}

/* The features of the pair (shapes sa, sb) holding its closest points: witness a and b
 * (wa: both points in a's frame, wb: both in b's frame [m]; apart: the shapes do not
 * touch) classified (Shape.classify), then reduce_pair where the pair has no closed form
 * (Ra, Rb the shapes' world orientations; lines closer than `parallel` to parallel, or
 * whose points' gap is off their common normal by more than `aligned`, are reduced) */
static void classify_pair(const Shapes *sh, const Hulls *h, long long sa, long long sb,
                          const double *wa, const double *wb, int apart, const double *Ra,
                          const double *Rb, double parallel, double aligned, Feature *fa,
                          Feature *fb) {
    classify_shape(sh, h, sa, wa, apart ? wa + 3 : NULL, fa);
    classify_shape(sh, h, sb, wb + 3, apart ? wb : NULL, fb);
    int ka = fa->kind, kb = fb->kind;
    if (ka == FEAT_LINE || !exact_pair(ka, kb)) { /* reduce_pair */
        int red_a = 0, red_b = 0;
        if (ka == FEAT_LINE && kb == FEAT_LINE) {
            double a_w[3], b_w[3], c[3], g[3], gw[3];
            rotate(Ra, fa->dir, a_w);
            rotate(Rb, fb->dir, b_w);
            cross(a_w, b_w, c);
            double norm = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            red_a = norm < parallel;
            if (!red_a && apart) { /* the gap along the common normal, else off the segments */
                for (int l = 0; l < 3; l++) g[l] = wa[3 + l] - wa[l];
                rotate(Ra, g, gw);
                double along = fabs(c[0] * gw[0] + c[1] * gw[1] + c[2] * gw[2]) / norm;
                red_a = along < (1.0 - aligned) * sqrt(gw[0] * gw[0] + gw[1] * gw[1] + gw[2] * gw[2]);
            }
        } else if (exact_pair(ka, kb)) {
        } else if (ka == FEAT_PLANE) {
            red_a = kb == FEAT_PLANE;
            red_b = kb != FEAT_PLANE;
        } else if (kb == FEAT_PLANE) {
            red_a = 1;
        } else {
            red_a = ka == FEAT_CIRCLE;
            red_b = ka != FEAT_CIRCLE;
        }
        if (red_a) reduce_to_point(fa, wa);
        if (red_b) reduce_to_point(fb, wb + 3);
    }
}

static PyObject *pair_features(PyObject *self, PyObject *args) {
    static const char *fn = "pair_features";
    PairFeaturesArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, pair_features_spec, COUNT(pair_features_spec), &x) < 0)
        return NULL;
    if (parse_arrays(fn, args, pair_features_spec, COUNT(pair_features_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Hulls h = {x.m, x.p, x.nv, x.plane_range, x.normals, x.offsets, x.vertex_range,
               x.vertices, x.tol};
    Shapes sh = {x.S, x.code, x.mesh, x.size};
    if (hulls_ok(fn, &h, "plane_range", 12) < 0 || shapes_ok(fn, &sh, &h) < 0) {
        release(&bs);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        if (x.shape_a[i] < 0 || x.shape_a[i] >= x.S || x.shape_b[i] < 0 || x.shape_b[i] >= x.S) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.pair_features: pair %zd has shapes (%lld, %lld), "
                         "expected 0..%zd",
                         i, x.shape_a[i], x.shape_b[i], x.S - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        const double *wa = x.witness_a + 6 * i, *wb = x.witness_b + 6 * i;
        Feature fa, fb;
        classify_pair(&sh, &h, x.shape_a[i], x.shape_b[i], wa, wb, x.apart[i] != 0,
                      x.rotation_a + 9 * i, x.rotation_b + 9 * i, x.parallel, x.aligned, &fa,
                      &fb);
        x.kind[2 * i] = fa.kind;
        x.kind[2 * i + 1] = fb.kind;
        for (int l = 0; l < 3; l++) {
            x.point_a[3 * i + l] = fa.point[l];
            x.point_b[3 * i + l] = fb.point[l];
            x.dir_a[3 * i + l] = fa.kind == FEAT_POINT ? 0.0 : fa.dir[l];
            x.dir_b[3 * i + l] = fb.kind == FEAT_POINT ? 0.0 : fb.dir[l];
        }
        x.circle[2 * i] = fa.circle;
        x.circle[2 * i + 1] = fb.circle;
        x.radius[i] = fa.radius + fb.radius;
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* ---- closest points of two convex shapes (GJK), for the feature path's pairs --------- */

/* a shape as the pair kernels read it (shape_codes.py, Hulls for meshes), placed at
 * (R, c) in the world */
typedef struct {
    long long code, mesh;
    const double *size, *R, *c;
} Placed;

/* The support point of the shape's core (a sphere's centre, a capsule's segment, the
 * solid itself for the others) in the world direction d, into p; returns the core's
 * radius (the sphere's or capsule's) [m]. */
static double support(const Placed *s, const Hulls *h, const double *d, double *p) {
    const double *R = s->R, *sz = s->size;
    double l[3], q[3] = {0.0, 0.0, 0.0}, radius = 0.0;
    for (int a = 0; a < 3; a++) l[a] = R[a] * d[0] + R[3 + a] * d[1] + R[6 + a] * d[2];
    if (s->code == SHAPE_SPHERE) {
        radius = sz[0];
    } else if (s->code == SHAPE_CAPSULE) {
        q[2] = l[2] >= 0.0 ? sz[0] : -sz[0];
        radius = sz[1];
    } else if (s->code == SHAPE_BOX) {
        for (int a = 0; a < 3; a++) q[a] = l[a] >= 0.0 ? sz[a] : -sz[a];
    } else if (s->code == SHAPE_CYLINDER) {
        double rho = hypot(l[0], l[1]);
        if (rho > 0.0) {
            q[0] = sz[1] * l[0] / rho;
            q[1] = sz[1] * l[1] / rho;
        }
        q[2] = l[2] >= 0.0 ? sz[0] : -sz[0];
    } else { /* a convex mesh: its hull vertex farthest along l */
        long long first = h->vertex_range[2 * s->mesh], count = h->vertex_range[2 * s->mesh + 1];
        double best = -INFINITY;
        for (long long v = first; v < first + count; v++) {
            const double *x = h->vertices + 3 * v;
            double t = x[0] * l[0] + x[1] * l[1] + x[2] * l[2];
            if (t > best) { best = t; memcpy(q, x, sizeof q); }
        }
    }
    for (int a = 0; a < 3; a++) p[a] = s->c[a] + R[3 * a] * q[0] + R[3 * a + 1] * q[1] + R[3 * a + 2] * q[2];
    return radius;
}

/* a vertex of GJK's simplex: w = a - b, a and b the support points on the two cores */
typedef struct { double w[3], a[3], b[3]; } GjkVertex;

static double dot3(const double *x, const double *y) { return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]; }

/* The point of the simplex S (n vertices) nearest the origin, as barycentric weights lam;
 * keeps only the vertices with a weight (Ericson, Real-Time Collision Detection, 5.1.2,
 * 5.1.5, 5.1.6, for the point 0); returns 0 when the origin is inside a tetrahedron. */
static int nearest_on_simplex(GjkVertex *S, int *n, double *lam);

static void keep_vertices(GjkVertex *S, int *n, double *lam, const int *idx, const double *w, int m) {
    GjkVertex T[4];
    for (int i = 0; i < m; i++) { T[i] = S[idx[i]]; lam[i] = w[i]; }
    for (int i = 0; i < m; i++) S[i] = T[i];
    *n = m;
}

/* the triangle (i, j, l) of S: writes idx (up to 3) and weights, returns how many */
static int triangle_region(const GjkVertex *S, int i, int j, int l, int *idx, double *w) {
    const double *a = S[i].w, *b = S[j].w, *c = S[l].w;
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int m = 0; m < 3; m++) {
        ab[m] = b[m] - a[m]; ac[m] = c[m] - a[m];
        ap[m] = -a[m]; bp[m] = -b[m]; cp[m] = -c[m];
    }
    double d1 = dot3(ab, ap), d2 = dot3(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) { idx[0] = i; w[0] = 1.0; return 1; }
    double d3 = dot3(ab, bp), d4 = dot3(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) { idx[0] = j; w[0] = 1.0; return 1; }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        double v = d1 / (d1 - d3);
        idx[0] = i; idx[1] = j; w[0] = 1.0 - v; w[1] = v;
        return 2;
    }
    double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) { idx[0] = l; w[0] = 1.0; return 1; }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        double v = d2 / (d2 - d6);
        idx[0] = i; idx[1] = l; w[0] = 1.0 - v; w[1] = v;
        return 2;
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        double v = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        idx[0] = j; idx[1] = l; w[0] = 1.0 - v; w[1] = v;
        return 2;
    }
    double denom = 1.0 / (va + vb + vc), v = vb * denom, u = vc * denom;
    idx[0] = i; idx[1] = j; idx[2] = l;
    w[0] = 1.0 - v - u; w[1] = v; w[2] = u;
    return 3;
}

static void weighted(const GjkVertex *S, const int *idx, const double *w, int m, double *v) {
    v[0] = v[1] = v[2] = 0.0;
    for (int i = 0; i < m; i++)
        for (int a = 0; a < 3; a++) v[a] += w[i] * S[idx[i]].w[a];
}

static int nearest_on_simplex(GjkVertex *S, int *n, double *lam) {
    int idx[4];
    double w[4];
    if (*n == 1) { lam[0] = 1.0; return 1; }
    if (*n == 2) {
        double ab[3];
        for (int m = 0; m < 3; m++) ab[m] = S[1].w[m] - S[0].w[m];
        double den = dot3(ab, ab), t = den > 0.0 ? -dot3(S[0].w, ab) / den : 0.0;
        if (t <= 0.0) { idx[0] = 0; w[0] = 1.0; keep_vertices(S, n, lam, idx, w, 1); }
        else if (t >= 1.0) { idx[0] = 1; w[0] = 1.0; keep_vertices(S, n, lam, idx, w, 1); }
        else { idx[0] = 0; idx[1] = 1; w[0] = 1.0 - t; w[1] = t; keep_vertices(S, n, lam, idx, w, 2); }
        return 1;
    }
    if (*n == 3) {
        int m = triangle_region(S, 0, 1, 2, idx, w);
        keep_vertices(S, n, lam, idx, w, m);
        return 1;
    }
    /* a tetrahedron: the nearest of the faces the origin lies beyond, inside if none */
    static const int face[4][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2}, {1, 3, 2, 0}};
    double best = INFINITY;
    int best_m = 0, best_idx[3] = {0, 0, 0}, outside_any = 0;
    double best_w[3] = {0.0, 0.0, 0.0};
    for (int f = 0; f < 4; f++) {
        const double *a = S[face[f][0]].w, *b = S[face[f][1]].w, *c = S[face[f][2]].w;
        const double *d = S[face[f][3]].w;
        double ab[3], ac[3], nrm[3], ad[3];
        for (int m = 0; m < 3; m++) { ab[m] = b[m] - a[m]; ac[m] = c[m] - a[m]; ad[m] = d[m] - a[m]; }
        cross(ab, ac, nrm);
        double side_o = -dot3(nrm, a), side_d = dot3(nrm, ad);
        if (!(side_o * side_d < 0.0 || side_d == 0.0)) continue; /* origin on d's side */
        outside_any = 1;
        int fi[3];
        double fw[3], v[3];
        int m = triangle_region(S, face[f][0], face[f][1], face[f][2], fi, fw);
        weighted(S, fi, fw, m, v);
        double dd = dot3(v, v);
        if (dd < best) {
            best = dd;
            best_m = m;
            for (int q = 0; q < m; q++) { best_idx[q] = fi[q]; best_w[q] = fw[q]; }
        }
    }
    if (!outside_any) return 0;
    keep_vertices(S, n, lam, best_idx, best_w, best_m);
    return 1;
}

/* GJK on a curved core (a cylinder's rim) converges slowly near the end: after 128
 * iterations the relative progress test (1e-14) may still be unmet with the distance known
 * far better than Coal knows it (5e-6 m). The iterations' support points bound the core
 * distance from below (v.w / |v|, a separating plane) and |v| bounds it from above; GJK
 * settles at the cap when the two are GJK_SETTLED [m] apart or closer. */
#define GJK_SETTLED 1e-10

/* The closest points of the cores of A and B by GJK, into pa and pb (world) with the cores'
 * radii ra, rb; returns 1, or 0 when the cores overlap or GJK does not settle. */
static int gjk_cores(const Placed *A, const Placed *B, const Hulls *h, double *pa, double *pb,
                     double *ra, double *rb) {
    GjkVertex S[4];
    double lam[4], v[3], d[3], lower = 0.0; /* the best lower bound on the distance [m] */
    int n = 0;
    for (int a = 0; a < 3; a++) v[a] = A->c[a] - B->c[a];
    if (dot3(v, v) == 0.0) v[0] = 1.0;
    for (int it = 0; it < 128; it++) {
        GjkVertex x;
        for (int a = 0; a < 3; a++) d[a] = -v[a];
        *ra = support(A, h, d, x.a);
        *rb = support(B, h, v, x.b);
        for (int a = 0; a < 3; a++) x.w[a] = x.a[a] - x.b[a];
        double vv = dot3(v, v), vw = dot3(v, x.w);
        if (n > 0 && vv - vw <= 1e-14 * vv) break; /* no progress: v is nearest */
        if (vw > 0.0 && vw / sqrt(vv) > lower) lower = vw / sqrt(vv);
        int again = 0;
        for (int i = 0; i < n; i++)
            if (S[i].w[0] == x.w[0] && S[i].w[1] == x.w[1] && S[i].w[2] == x.w[2]) again = 1;
        if (again) break;
        S[n++] = x;
        if (!nearest_on_simplex(S, &n, lam)) return 0; /* the origin in the simplex */
        for (int a = 0; a < 3; a++) {
            v[a] = 0.0;
            for (int i = 0; i < n; i++) v[a] += lam[i] * S[i].w[a];
        }
        if (dot3(v, v) < 1e-24) return 0; /* touching or overlapping cores */
        if (it == 127 && sqrt(dot3(v, v)) - lower > GJK_SETTLED) return 0; /* unsettled */
    }
    for (int a = 0; a < 3; a++) {
        pa[a] = pb[a] = 0.0;
        for (int i = 0; i < n; i++) { pa[a] += lam[i] * S[i].a[a]; pb[a] += lam[i] * S[i].b[a]; }
    }
    return 1;
}

/* The closest points of the convex shapes A and B into wit (6: on A, on B, world [m]), the
 * unit normal from A towards B and the distance [m]; returns 0 where they touch or overlap
 * (then the caller asks Coal) or GJK does not settle. A half-space B: A's support point
 * along its normal. */
static int closest_pair(const Placed *A, const Placed *B, const Hulls *h, double *wit,
                        double *nrm, double *dist) {
    double pa[3] = {0.0, 0.0, 0.0}, pb[3] = {0.0, 0.0, 0.0}, ra = 0.0, rb = 0.0;
    int ok;
    if (B->code == SHAPE_HALFSPACE) { /* a's support point along -n, and its foot */
        const double *sz = B->size, *R = B->R;
        double nw[3], down[3];
        for (int a = 0; a < 3; a++) {
            nw[a] = R[3 * a] * sz[0] + R[3 * a + 1] * sz[1] + R[3 * a + 2] * sz[2];
            down[a] = -nw[a];
        }
        ra = support(A, h, down, pa);
        double gap = dot3(nw, pa) - (sz[3] + dot3(nw, B->c));
        *dist = gap - ra;
        ok = *dist > 0.0;
        for (int a = 0; a < 3; a++) {
            nrm[a] = down[a];
            wit[a] = pa[a] - ra * nw[a];
            wit[3 + a] = pa[a] - gap * nw[a];
        }
    } else {
        ok = gjk_cores(A, B, h, pa, pb, &ra, &rb);
        double gap[3];
        for (int a = 0; a < 3; a++) gap[a] = pb[a] - pa[a];
        double core = sqrt(dot3(gap, gap));
        *dist = ok ? core - ra - rb : 0.0;
        ok = ok && core > 0.0 && *dist > 0.0;
        for (int a = 0; a < 3; a++) {
            nrm[a] = ok ? gap[a] / core : 0.0;
            wit[a] = pa[a] + ra * nrm[a];
            wit[3 + a] = pb[a] - rb * nrm[a];
        }
    }
    return ok;
}

/* convex_distance(k, code, size, mesh, shape_a, shape_b, rotation_a, centre_a, rotation_b,
 *                 centre_b, m, plane_range, p, normals, offsets, vertex_range, nv, vertices,
 *                 witness, normal, distance, found)
 * The closest points of k pairs of convex shapes (the feature path's robot body a against
 * obstacle b; ClosestPoints.find_reference asks Coal): shapes as pair_features
 * reads them (code, size, mesh (S,), 1 a half-space, 5 a convex mesh of the hull tables
 * m ... vertices), pair i of shapes shape_a[i] (placed at rotation_a[i] (3, 3), centre_a[i]
 * (3,)) and shape_b[i]. GJK on the cores (a sphere's centre, a capsule's segment, the
 * solid itself) and the cores' radii; a half-space b: the support point of a along its
 * normal. Writes the witnesses (k, 2, 3) on a and on b (world) [m], the unit normal (k, 3)
 * from a towards b and the distance (k,) [m]; found (k,) is 0 where the shapes overlap or
 * touch (the caller asks Coal: penetration) and 1 elsewhere. */
typedef struct {
    Py_ssize_t k, S, m, p, nv;
    const long long *code;
    const double *size;
    const long long *mesh, *shape_a, *shape_b;
    const double *rotation_a, *centre_a, *rotation_b, *centre_b;
    const long long *plane_range;
    const double *normals, *offsets;
    const long long *vertex_range;
    const double *vertices;
    double *witness, *normal, *distance;
    unsigned char *found;
} ConvexDistanceArgs;

#define T ConvexDistanceArgs
static const Arg convex_distance_spec[] = {
    SIZE(T, k, 0, PY_SSIZE_T_MAX),
    ARRAY(T, code, 'q', LENGTH, 1, offsetof(T, S), NO_DIM, NO_DIM, offsetof(T, S)),
    A1(T, size, 'd', 0, 4, S), A1(T, mesh, 'q', 0, 1, S), A1(T, shape_a, 'q', 0, 1, k),
    A1(T, shape_b, 'q', 0, 1, k), A1(T, rotation_a, 'd', 0, 9, k), A1(T, centre_a, 'd', 0, 3, k),
    A1(T, rotation_b, 'd', 0, 9, k), A1(T, centre_b, 'd', 0, 3, k), SIZE(T, m, 0, PY_SSIZE_T_MAX),
    A1(T, plane_range, 'q', 0, 2, m), SIZE(T, p, 0, PY_SSIZE_T_MAX), A1(T, normals, 'd', 0, 3, p),
    A1(T, offsets, 'd', 0, 1, p), A1(T, vertex_range, 'q', 0, 2, m),
    SIZE(T, nv, 0, PY_SSIZE_T_MAX), A1(T, vertices, 'd', 0, 3, nv),
    A1(T, witness, 'd', OUT, 6, k), A1(T, normal, 'd', OUT, 3, k), A1(T, distance, 'd', OUT, 1, k),
    A1(T, found, 'b', OUT, 1, k),
};
#undef T

static PyObject *convex_distance(PyObject *self, PyObject *args) {
    static const char *fn = "convex_distance";
    ConvexDistanceArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, convex_distance_spec, COUNT(convex_distance_spec), &x) < 0)
        return NULL;
    if (parse_arrays(fn, args, convex_distance_spec, COUNT(convex_distance_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Hulls h = {x.m, x.p, x.nv, x.plane_range, x.normals, x.offsets, x.vertex_range,
               x.vertices, 0.0};
    if (hulls_ok(fn, &h, "plane_range", 11) < 0) {
        release(&bs);
        return NULL;
    }
    Shapes sh = {x.S, x.code, x.mesh, x.size};
    if (shapes_ok(fn, &sh, &h) < 0) {
        release(&bs);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        long long a = x.shape_a[i], b = x.shape_b[i];
        if (a < 0 || a >= x.S || b < 0 || b >= x.S || x.code[a] == SHAPE_HALFSPACE) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.convex_distance: pair %zd has shapes (%lld, "
                         "%lld), expected 0..%zd (the first not a half-space)",
                         i, a, b, x.S - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        long long ia = x.shape_a[i], ib = x.shape_b[i];
        Placed A = {x.code[ia], x.mesh[ia], x.size + 4 * ia, x.rotation_a + 9 * i, x.centre_a + 3 * i};
        Placed B = {x.code[ib], x.mesh[ib], x.size + 4 * ib, x.rotation_b + 9 * i, x.centre_b + 3 * i};
        double nrm[3], dist;
        int ok = closest_pair(&A, &B, &h, x.witness + 6 * i, nrm, &dist);
        memcpy(x.normal + 3 * i, nrm, sizeof nrm);
        x.distance[i] = dist;
        x.found[i] = (unsigned char)ok;
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* feature_features(k, position, rotation, rows, code, size, mesh, shape_a, shape_b,
 *                  body_rotation, local, pair_obstacle, obstacle_rotation, obstacle_centre,
 *                  m, plane_range, p, normals, offsets, vertex_range, nv, vertices, tol,
 *                  parallel, aligned, kind, circle, radius, offset_a, dir_a, point_b, dir_b, sign,
 *                  world_rotation, found)
 * The features holding the closest points of the feature path's k pairs, in the world
 * (FeaturePath._closest_features; its reference _closest_features_reference): robot body
 * shape_a[i] on the frame rows[i] of the cycle's frames (position (F, 3), rotation (F, 3,
 * 3)), placed in it at local[i] [m] with body_rotation[i] (3, 3); obstacle shape_b[i]
 * (pair_obstacle[i] of obstacle_rotation (O, 3, 3), obstacle_centre (O, 3) [m]); shapes
 * and hulls as pair_features reads them. Per pair: GJK's closest points (closest_pair),
 * each side's feature (classify_pair), then as world offsets: the robot feature's point
 * offset_a from the frame's origin and direction dir_a, the obstacle feature's point_b
 * [m] and dir_b (k, 3), kind (k, 2), the circles' radii circle (k, 2) and the radii
 * around the cores radius (k,) [m], the line-line sign (k,) (line_line_sign) and the
 * body's world orientation world_rotation (k, 3, 3). found (k,) is 0 where the shapes
 * touch or overlap (the pair's outputs are then not written: the caller asks Coal). */
typedef struct {
    Py_ssize_t k, F, S, O, m, p, nv;
    const double *position, *rotation;
    const long long *rows, *code;
    const double *size;
    const long long *mesh, *shape_a, *shape_b;
    const double *body_rotation, *local;
    const long long *pair_obstacle;
    const double *obstacle_rotation, *obstacle_centre;
    const long long *plane_range;
    const double *normals, *offsets;
    const long long *vertex_range;
    const double *vertices;
    double tol, parallel, aligned;
    long long *kind;
    double *circle, *radius, *offset_a, *dir_a, *point_b, *dir_b, *sign, *world_rotation;
    unsigned char *found;
} FeatureFeaturesArgs;

#define T FeatureFeaturesArgs
static const Arg feature_features_spec[] = {
    SIZE(T, k, 0, PY_SSIZE_T_MAX),
    ARRAY(T, position, 'd', LENGTH, 3, offsetof(T, F), NO_DIM, NO_DIM, offsetof(T, F)),
    A1(T, rotation, 'd', 0, 9, F), A1(T, rows, 'q', 0, 1, k),
    ARRAY(T, code, 'q', LENGTH, 1, offsetof(T, S), NO_DIM, NO_DIM, offsetof(T, S)),
    A1(T, size, 'd', 0, 4, S), A1(T, mesh, 'q', 0, 1, S), A1(T, shape_a, 'q', 0, 1, k),
    A1(T, shape_b, 'q', 0, 1, k), A1(T, body_rotation, 'd', 0, 9, k), A1(T, local, 'd', 0, 3, k),
    A1(T, pair_obstacle, 'q', 0, 1, k),
    ARRAY(T, obstacle_rotation, 'd', LENGTH, 9, offsetof(T, O), NO_DIM, NO_DIM, offsetof(T, O)),
    A1(T, obstacle_centre, 'd', 0, 3, O), SIZE(T, m, 0, PY_SSIZE_T_MAX),
    A1(T, plane_range, 'q', 0, 2, m), SIZE(T, p, 0, PY_SSIZE_T_MAX), A1(T, normals, 'd', 0, 3, p),
    A1(T, offsets, 'd', 0, 1, p), A1(T, vertex_range, 'q', 0, 2, m),
    SIZE(T, nv, 0, PY_SSIZE_T_MAX), A1(T, vertices, 'd', 0, 3, nv), REAL(T, tol),
    REAL(T, parallel), REAL(T, aligned), A1(T, kind, 'q', OUT, 2, k), A1(T, circle, 'd', OUT, 2, k),
    A1(T, radius, 'd', OUT, 1, k), A1(T, offset_a, 'd', OUT, 3, k), A1(T, dir_a, 'd', OUT, 3, k),
    A1(T, point_b, 'd', OUT, 3, k), A1(T, dir_b, 'd', OUT, 3, k), A1(T, sign, 'd', OUT, 1, k),
    A1(T, world_rotation, 'd', OUT, 9, k), A1(T, found, 'b', OUT, 1, k),
};
#undef T

/* C = A B of 3 x 3 row-major matrices */
static void matmul3(const double *A, const double *B, double *C) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

/* R^T (x - c) */
static void to_frame(const double *R, const double *c, const double *x, double *out) {
    double d[3] = {x[0] - c[0], x[1] - c[1], x[2] - c[2]};
    for (int a = 0; a < 3; a++) out[a] = d[0] * R[a] + d[1] * R[3 + a] + d[2] * R[6 + a];
}

static PyObject *feature_features(PyObject *self, PyObject *args) {
    static const char *fn = "feature_features";
    FeatureFeaturesArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, feature_features_spec, COUNT(feature_features_spec), &x) < 0)
        return NULL;
    if (parse_arrays(fn, args, feature_features_spec, COUNT(feature_features_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Hulls h = {x.m, x.p, x.nv, x.plane_range, x.normals, x.offsets, x.vertex_range,
               x.vertices, x.tol};
    Shapes sh = {x.S, x.code, x.mesh, x.size};
    if (hulls_ok(fn, &h, "plane_range", 15) < 0 || shapes_ok(fn, &sh, &h) < 0) {
        release(&bs);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        long long a = x.shape_a[i], b = x.shape_b[i], f = x.rows[i], j = x.pair_obstacle[i];
        if (a < 0 || a >= x.S || b < 0 || b >= x.S || x.code[a] == SHAPE_HALFSPACE || f < 0 ||
            f >= x.F || j < 0 || j >= x.O) {
            release(&bs);
            PyErr_Format(PyExc_IndexError,
                         "invqp.kernels._kernel.feature_features: pair %zd has shapes (%lld, "
                         "%lld), frame row %lld and obstacle %lld, expected shapes in 0..%zd "
                         "(the first not a half-space), a row in 0..%zd and an obstacle in "
                         "0..%zd",
                         i, a, b, f, j, x.S - 1, x.F - 1, x.O - 1);
            return NULL;
        }
    }
    for (Py_ssize_t i = 0; i < x.k; i++) {
        long long sa = x.shape_a[i], sb = x.shape_b[i], f = x.rows[i], j = x.pair_obstacle[i];
        const double *Rf = x.rotation + 9 * f, *pf = x.position + 3 * f;
        const double *Rb = x.obstacle_rotation + 9 * j, *cb = x.obstacle_centre + 3 * j;
        const double *loc = x.local + 3 * i;
        double *Ra = x.world_rotation + 9 * i, ca[3], wit[6], nrm[3], dist;
        matmul3(Rf, x.body_rotation + 9 * i, Ra);
        rotate(Rf, loc, ca);
        for (int a = 0; a < 3; a++) ca[a] += pf[a];
        Placed A = {x.code[sa], x.mesh[sa], x.size + 4 * sa, Ra, ca};
        Placed B = {x.code[sb], x.mesh[sb], x.size + 4 * sb, Rb, cb};
        x.found[i] = (unsigned char)closest_pair(&A, &B, &h, wit, nrm, &dist);
        if (!x.found[i]) continue;
        double wa[6], wb[6];
        for (int w = 0; w < 2; w++) {
            to_frame(Ra, ca, wit + 3 * w, wa + 3 * w);
            to_frame(Rb, cb, wit + 3 * w, wb + 3 * w);
        }
        Feature fa, fb;
        classify_pair(&sh, &h, sa, sb, wa, wb, 1, Ra, Rb, x.parallel, x.aligned, &fa, &fb);
        x.kind[2 * i] = fa.kind;
        x.kind[2 * i + 1] = fb.kind;
        x.circle[2 * i] = fa.circle;
        x.circle[2 * i + 1] = fb.circle;
        x.radius[i] = fa.radius + fb.radius;
        double anchor[3], la[3] = {0.0, 0.0, 0.0}, lb[3] = {0.0, 0.0, 0.0}, m[3];
        if (fa.kind != FEAT_POINT) memcpy(la, fa.dir, sizeof la);
        if (fb.kind != FEAT_POINT) memcpy(lb, fb.dir, sizeof lb);
        rotate(x.body_rotation + 9 * i, fa.point, anchor);
        for (int a = 0; a < 3; a++) anchor[a] += loc[a];
        double *oa = x.offset_a + 3 * i, *da = x.dir_a + 3 * i, *pb = x.point_b + 3 * i;
        double *db = x.dir_b + 3 * i;
        rotate(Rf, anchor, oa);
        rotate(Ra, la, da);
        rotate(Rb, fb.point, pb);
        for (int a = 0; a < 3; a++) pb[a] += cb[a];
        rotate(Rb, lb, db);
        cross(da, db, m);
        x.sign[i] = dot3(m, nrm) <= 0.0 ? 1.0 : -1.0;
    }
    release(&bs);
    Py_RETURN_NONE;
}

/* ---- the relaxed corrective QP in u alone (semi-smooth Newton, bounded) ------------- */

/* argmin |A x - b| over the p columns cols of A (m x n row-major; m >= p) by Householder
 * QR of [A_cols | b] (LAPACK's dlarfg reflectors) in the work array W (m x (p + 1),
 * column-major) and back substitution into x (p); returns 0 when R is singular or the
 * answer is not finite. Every operation in a fixed order, as relaxed_newton_reference.py's scalar
 * reference repeats it (ill-conditioned relaxed problems amplify any other rounding). */
static int rn_least_squares(Py_ssize_t m, Py_ssize_t n, const double *A, const double *b,
                            const int *cols, int p, double *W, double *x) {
    for (int j = 0; j < p; j++)
        for (Py_ssize_t i = 0; i < m; i++) W[j * m + i] = A[i * n + cols[j]];
    for (Py_ssize_t i = 0; i < m; i++) W[p * m + i] = b[i];
    for (int j = 0; j < p; j++) { /* LAPACK's dlarfg: H = I - tau v v^T, v = (1, c_tail s) */
        double *c = W + j * m, tail = 0.0;
        for (Py_ssize_t i = j + 1; i < m; i++) tail += c[i] * c[i];
        double alpha = c[j], beta = -copysign(sqrt(alpha * alpha + tail), alpha);
        if (beta == 0.0) return 0;
        double tau = tail == 0.0 ? 0.0 : (beta - alpha) / beta, scal = 1.0 / (alpha - beta);
        if (tail != 0.0)
            for (Py_ssize_t i = j + 1; i < m; i++) c[i] *= scal;
        else
            beta = alpha;
        for (int l = j + 1; l <= p; l++) { /* the later columns (and b): y - tau v (v.y) */
            double *y = W + l * m, s = y[j];
            for (Py_ssize_t i = j + 1; i < m; i++) s += c[i] * y[i];
            s *= tau;
            y[j] -= s;
            for (Py_ssize_t i = j + 1; i < m; i++) y[i] -= s * c[i];
        }
        c[j] = beta;
    }
    for (int j = p - 1; j >= 0; j--) { /* R x = (Q^T b)[:p] */
        double s = W[p * m + j];
        for (int l = j + 1; l < p; l++) s -= W[l * m + j] * x[l];
        double r = W[j * m + j];
        if (r == 0.0) return 0;
        x[j] = s / r;
        if (!isfinite(x[j])) return 0;
    }
    return 1;
}

/* argmin |A u - b| s.t. lo <= u <= hi (the bounded-variable least squares of
 * relaxed_newton_reference._bounded, step for step) into u; returns 0 when it does not
 * settle or a least squares fails. work: m (n + 2) + 3 n doubles, cols: 2 n ints. */
static int rn_bounded(Py_ssize_t m, Py_ssize_t n, const double *A, const double *b,
                      const double *lo, const double *hi, double *u, double *work, int *cols) {
    double *W = work, *x = W + m * (n + 1), *cand = x + n, *grad = cand + n, *rhs = grad + n;
    int *isfree = cols + n, p = 0;
    for (Py_ssize_t j = 0; j < n; j++) cols[p++] = (int)j;
    if (!rn_least_squares(m, n, A, b, cols, p, W, x)) return 0;
    int inside = 1;
    for (Py_ssize_t j = 0; j < n; j++) inside = inside && x[j] >= lo[j] && x[j] <= hi[j];
    if (inside) { memcpy(u, x, n * sizeof(double)); return 1; }
    double scale = 0.0;
    for (Py_ssize_t j = 0; j < n; j++) {
        double s = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) s += A[i * n + j] * b[i];
        scale = fmax(scale, fabs(s));
        isfree[j] = x[j] > lo[j] && x[j] < hi[j];
        u[j] = fmin(fmax(x[j], lo[j]), hi[j]);
    }
    scale += 1.0;
    for (Py_ssize_t it = 0; it < 4 * n + 10; it++) {
        p = 0;
        for (Py_ssize_t j = 0; j < n; j++) if (isfree[j]) cols[p++] = (int)j;
        for (Py_ssize_t i = 0; i < m; i++) {
            double s = b[i];
            for (Py_ssize_t j = 0; j < n; j++) if (!isfree[j]) s -= A[i * n + j] * u[j];
            rhs[i] = s;
        }
        if (p > 0 && !rn_least_squares(m, n, A, rhs, cols, p, W, x)) return 0;
        memcpy(cand, u, n * sizeof(double));
        for (int l = 0; l < p; l++) cand[cols[l]] = x[l];
        int outside = 0;
        for (Py_ssize_t j = 0; j < n; j++)
            if (isfree[j] && (cand[j] < lo[j] || cand[j] > hi[j])) outside = 1;
        if (!outside) {
            memcpy(u, cand, n * sizeof(double));
            for (Py_ssize_t j = 0; j < n; j++) grad[j] = 0.0;
            for (Py_ssize_t i = 0; i < m; i++) {
                double r = -b[i];
                for (Py_ssize_t j = 0; j < n; j++) r += A[i * n + j] * u[j];
                for (Py_ssize_t j = 0; j < n; j++) grad[j] += A[i * n + j] * r;
            }
            double tol = 1e-12 * scale, worst = -1.0;
            Py_ssize_t release = -1;
            for (Py_ssize_t j = 0; j < n; j++) {
                int wrong = !isfree[j] && ((u[j] <= lo[j] && grad[j] < -tol) ||
                                           (u[j] >= hi[j] && grad[j] > tol));
                if (wrong && fabs(grad[j]) > worst) { worst = fabs(grad[j]); release = j; }
            }
            if (release < 0) return 1;
            isfree[release] = 1;
            continue;
        }
        double alpha = INFINITY;
        for (Py_ssize_t j = 0; j < n; j++) {
            double d = cand[j] - u[j];
            if (!isfree[j] || !(cand[j] < lo[j] || cand[j] > hi[j])) continue;
            double t = d < 0.0 ? (lo[j] - u[j]) / d : d > 0.0 ? (hi[j] - u[j]) / d : INFINITY;
            alpha = fmin(alpha, t);
        }
        for (Py_ssize_t j = 0; j < n; j++) {
            u[j] = fmin(fmax(u[j] + alpha * (cand[j] - u[j]), lo[j]), hi[j]);
            isfree[j] = isfree[j] && u[j] > lo[j] && u[j] < hi[j];
        }
    }
    return 0;
}

/* relaxed_newton(n, k, Lt, u_no, G, h, rho, soft, lo, hi, steps, u)
 * The relaxed problem min ½|Lt (u - u_no)|² + ½ Σ_soft rho_i max(0, g_i u - h_i)² s.t.
 * lo <= u <= hi (relaxed_newton.relaxed_in_u: Lt (n, n) the weight's factor W = Lt^T Lt,
 * G (k, n), h, rho (k,) > 0, soft (k,) the rows that may relax, lo, hi (n,) the bounds,
 * ±inf for none) by at most `steps` damped semi-smooth Newton steps, each the bounded
 * least squares of the rows violated, sorted by weight rho_i |g_i|² (rn_bounded); violated
 * rows that are the same row up to its sign (g_j = ±g_i bit for bit: both bounds of one
 * joint's speed, when the set between them is empty) are one row of the summed weight at
 * their weighted mean bound (rn_violated), the same quadratic without the rank-deficient
 * pair that loses 1e-7 of u in the QR. Writes
 * u (n,); returns 1 when the rows the minimiser violates repeat (u is then the exact
 * minimiser), 0 otherwise (the caller solves the QP). The NumPy reference is
 * relaxed_newton_reference.relaxed_newton_reference. */
typedef struct {
    Py_ssize_t n, k, steps;
    const double *Lt, *u_no, *G, *h, *rho;
    const unsigned char *soft;
    const double *lo, *hi;
    double *u;
} RelaxedNewtonArgs;

#define T RelaxedNewtonArgs
static const Arg relaxed_newton_spec[] = {
    SIZE(T, n, 1, 64), SIZE(T, k, 0, PY_SSIZE_T_MAX), A2(T, Lt, 'd', 0, 1, n, n),
    A1(T, u_no, 'd', 0, 1, n), A2(T, G, 'd', 0, 1, k, n), A1(T, h, 'd', 0, 1, k),
    A1(T, rho, 'd', POSITIVE, 1, k), A1(T, soft, 'b', 0, 1, k), A1(T, lo, 'd', 0, 1, n),
    A1(T, hi, 'd', 0, 1, n), SIZE(T, steps, 0, 1000), A1(T, u, 'd', OUT, 1, n),
};
#undef T

/* The least-squares rows of the soft rows violated at e (e_i > 0), by weight descending
 * (stable) into A (rows sqrt(w) g) and b (their sqrt(w) bound); returns their count. A
 * violated row equal to an earlier one's g up to the sign (bit for bit, |g|² equal
 * first) joins that row: rho_i (g u - h_i)² + rho_j (s g u - h_j)² is (rho_i + rho_j)
 * (g u - c)² plus a constant, c = (rho_i h_i + s rho_j h_j) / (rho_i + rho_j). A row
 * alone keeps sqrt(rho_i) g_i and sqrt(rho_i) h_i. As relaxed_newton_reference._violated. */
static Py_ssize_t rn_violated(const RelaxedNewtonArgs *x, const double *e, const double *gn2,
                              const double *weight, const double *root, double *acc_rho,
                              double *acc_h, double *eff, int *count, int *order,
                              double *A, double *b) {
    Py_ssize_t n = x->n, k = x->k, q = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (!(x->soft[i] && e[i] > 0.0)) continue;
        const double *g = x->G + i * n;
        int joined = 0;
        for (Py_ssize_t r = 0; r < q && !joined; r++) {
            int j = order[r];
            if (gn2[j] != gn2[i]) continue;
            const double *gj = x->G + j * n;
            int same = 1, opposite = 1;
            for (Py_ssize_t c = 0; c < n; c++) {
                same = same && g[c] == gj[c];
                opposite = opposite && g[c] == -gj[c];
            }
            if (!same && !opposite) continue;
            acc_rho[j] += x->rho[i];
            acc_h[j] += (same ? x->h[i] : -x->h[i]) * x->rho[i];
            count[j]++;
            joined = 1;
        }
        if (joined) continue;
        acc_rho[i] = x->rho[i];
        acc_h[i] = x->h[i] * x->rho[i];
        count[i] = 1;
        order[q++] = (int)i; /* in row order; sorted by weight below */
    }
    for (Py_ssize_t r = 0; r < q; r++) {
        int i = order[r];
        eff[i] = count[i] == 1 ? weight[i] : acc_rho[i] * gn2[i];
    }
    for (Py_ssize_t r = 1; r < q; r++) { /* insertion sort: descending, stable */
        int i = order[r];
        Py_ssize_t at = r;
        while (at > 0 && eff[order[at - 1]] < eff[i]) { order[at] = order[at - 1]; at--; }
        order[at] = i;
    }
    for (Py_ssize_t r = 0; r < q; r++) {
        int i = order[r];
        double rt = count[i] == 1 ? root[i] : sqrt(acc_rho[i]);
        for (Py_ssize_t j = 0; j < n; j++) A[r * n + j] = x->G[i * n + j] * rt;
        b[r] = count[i] == 1 ? x->h[i] * root[i] : acc_h[i] / rt;
    }
    return q;
}

/* a row within this much of its boundary, relative to 1 + |h_i| + sum_j |g_ij u_j|, is on it
 * (relaxed_newton_reference.EDGE) */
#define RN_EDGE 1e-12

/* f at u and e = G u - h (relaxed_newton's `value`) */
static double rn_value(const RelaxedNewtonArgs *x, const double *top, const double *u, double *e) {
    Py_ssize_t n = x->n, k = x->k;
    double f = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double d = -top[i];
        for (Py_ssize_t j = 0; j < n; j++) d += x->Lt[i * n + j] * u[j];
        f += d * d;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        double s = -x->h[i];
        for (Py_ssize_t j = 0; j < n; j++) s += x->G[i * n + j] * u[j];
        e[i] = s;
        if (x->soft[i] && s > 0.0) f += x->rho[i] * s * s;
    }
    return f / 2.0;
}

static PyObject *relaxed_newton(PyObject *self, PyObject *args) {
    static const char *fn = "relaxed_newton";
    RelaxedNewtonArgs x;
    Buffers bs;
    bs.n = 0;
    if (parse_scalars(fn, args, relaxed_newton_spec, COUNT(relaxed_newton_spec), &x) < 0)
        return NULL;
    if (parse_arrays(fn, args, relaxed_newton_spec, COUNT(relaxed_newton_spec), &x, &bs) < 0) {
        release(&bs);
        return NULL;
    }
    Py_ssize_t n = x.n, k = x.k, m_max = k + n;
    for (Py_ssize_t j = 0; j < n; j++) {
        if (isnan(x.lo[j]) || isnan(x.hi[j]) || x.lo[j] > x.hi[j]) {
            release(&bs);
            PyErr_Format(PyExc_ValueError,
                         "invqp.kernels._kernel.relaxed_newton: argument 'lo' (8): input %zd has "
                         "a lower bound above its upper one (or NaN), expected lo <= hi",
                         j);
            return NULL;
        }
    }
    /* 8 k + 5 n for the vectors, m_max (n + 1) for A and b, m_max (n + 2) + 3 n for rn_bounded */
    size_t doubles = (size_t)(8 * k + 8 * n + m_max * (n + 1) + m_max * (n + 2));
    double *mem = PyMem_Malloc(doubles * sizeof(double));
    int *ints = PyMem_Malloc((size_t)(2 * k + 2 * n) * sizeof(int));
    if (mem == NULL || ints == NULL) {
        PyMem_Free(mem);
        PyMem_Free(ints);
        release(&bs);
        return PyErr_NoMemory();
    }
    double *top = mem, *e = top + n, *e_new = e + k, *u_new = e_new + k, *step = u_new + n;
    double *weight = step + n, *root = weight + k, *gradf = root + k, *trial = gradf + n;
    double *gn2 = trial + n, *acc_rho = gn2 + k, *acc_h = acc_rho + k, *eff = acc_h + k;
    double *A = eff + k, *b = A + m_max * n, *work = b + m_max;
    int *order = ints, *cols = order + k, *count = cols + 2 * n;
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) s += x.Lt[i * n + j] * x.u_no[j];
        top[i] = s;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        root[i] = sqrt(x.rho[i]);
        double s = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) s += x.G[i * n + j] * x.G[i * n + j];
        gn2[i] = s;
        weight[i] = x.rho[i] * s;
    }
    double *u = x.u;
    for (Py_ssize_t j = 0; j < n; j++) u[j] = fmin(fmax(x.u_no[j], x.lo[j]), x.hi[j]);
    double f = rn_value(&x, top, u, e);
    int solved = 0;
    for (Py_ssize_t it = 0; it < x.steps && !solved; it++) {
        Py_ssize_t q =
            rn_violated(&x, e, gn2, weight, root, acc_rho, acc_h, eff, count, order, A, b);
        Py_ssize_t m = q + n;
        memcpy(A + q * n, x.Lt, n * n * sizeof(double));
        memcpy(b + q, top, n * sizeof(double));
        if (!rn_bounded(m, n, A, b, x.lo, x.hi, u_new, work, cols)) break;
        double f_new = rn_value(&x, top, u_new, e_new);
        /* the rows the minimiser violates are S again (a row that left or joined S within
         * rounding of its boundary, RN_EDGE, counts as either: on a kink of f the two
         * quadratics share the minimiser, and S would cycle between them) */
        int same = 1;
        for (Py_ssize_t i = 0; i < k && same; i++) {
            if (!x.soft[i] || (e_new[i] > 0.0) == (e[i] > 0.0)) continue;
            double scale = 1.0 + fabs(x.h[i]);
            for (Py_ssize_t j = 0; j < n; j++) scale += fabs(x.G[i * n + j] * u_new[j]);
            same = fabs(e_new[i]) <= RN_EDGE * scale;
        }
        if (same) {
            memcpy(u, u_new, n * sizeof(double));
            solved = 1;
            break;
        }
        /* damp the step until f decreases enough (Armijo) */
        double slope = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) gradf[j] = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            double d = -top[i];
            for (Py_ssize_t j = 0; j < n; j++) d += x.Lt[i * n + j] * u[j];
            for (Py_ssize_t j = 0; j < n; j++) gradf[j] += x.Lt[i * n + j] * d;
        }
        for (Py_ssize_t i = 0; i < k; i++) {
            double w = x.soft[i] && e[i] > 0.0 ? x.rho[i] * e[i] : 0.0;
            for (Py_ssize_t j = 0; j < n; j++) gradf[j] += x.G[i * n + j] * w;
        }
        for (Py_ssize_t j = 0; j < n; j++) {
            step[j] = u_new[j] - u[j];
            slope += step[j] * gradf[j];
        }
        double alpha = 1.0;
        while (f_new > f + 1e-4 * alpha * slope && alpha > 1e-6) {
            alpha /= 2.0;
            for (Py_ssize_t j = 0; j < n; j++) trial[j] = u[j] + alpha * step[j];
            f_new = rn_value(&x, top, trial, e_new);
        }
        for (Py_ssize_t j = 0; j < n; j++) u[j] = u[j] + alpha * step[j];
        f = f_new;
        memcpy(e, e_new, k * sizeof(double));
    }
    PyMem_Free(mem);
    PyMem_Free(ints);
    release(&bs);
    return PyLong_FromLong(solved);
}

static PyMethodDef methods[] = {
    {"frame_jets", frame_jets, METH_VARARGS, "Frame jets from the joint positions on."},
    {"frame_motion", frame_motion, METH_VARARGS, "Frame origins, Jacobians and their rates."},
    {"sphere_pairs", sphere_pairs, METH_VARARGS, "Robot-sphere to obstacle-point distance jets."},
    {"capsule_balls", capsule_balls, METH_VARARGS, "Capsule-body to ball-centre distance jets."},
    {"sphere_features", sphere_features, METH_VARARGS,
     "Robot-sphere to closed-form obstacle feature distance jets."},
    {"self_pairs", self_pairs, METH_VARARGS, "Robot sphere/capsule pair distance jets."},
    {"feature_pairs", feature_pairs, METH_VARARGS, "Robot-feature to obstacle-feature distance jets."},
    {"self_features", self_features, METH_VARARGS, "Self-collision feature pair distance jets."},
    {"invariance_rows", invariance_rows, METH_VARARGS, "Phi, lookahead and policy (26)."},
    {"policy_blocks", policy_blocks, METH_VARARGS, "The policy (26) over every constraint of a cycle."},
    {"impedance_at", impedance_at, METH_VARARGS, "impedance with the frame's kinematics."},
    {"implicit_nominal", implicit_nominal, METH_VARARGS, "Implicit step of the nominal input."},
    {"qp_fast", qp_fast, METH_VARARGS, "Analytic QP solution (8) of the violated rows."},
    {"extended_state_step", extended_state_step, METH_VARARGS,
     "One step of the extended-state observer (ABA, CRBA)."},
    {"momentum_step", momentum_step, METH_VARARGS,
     "One update of the momentum observer (p = M q', C^T q' - g - D q')."},
    {"sensing_predict", sensing_predict, METH_VARARGS, "The state predicted over the delay."},
    {"pair_features", pair_features, METH_VARARGS, "The features holding two shapes' closest points."},
    {"convex_distance", convex_distance, METH_VARARGS, "Closest points of convex shape pairs (GJK)."},
    {"feature_features", feature_features, METH_VARARGS,
     "The feature path's closest features, in the world."},
    {"relaxed_newton", relaxed_newton, METH_VARARGS, "The relaxed QP in u alone (bounded Newton)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel",
                                    "invqp's compiled cycle kernels", -1, methods};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&module); }
