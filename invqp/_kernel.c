/* invqp._kernel: the compiled cycle kernels (forward kinematics and frame jets, distance
 * jets of robot spheres and capsules against balls, invariance functions with the switching
 * policy, the Cartesian impedance law, the implicit nominal step, the QP's analytic fast
 * path). Plain C over the buffer protocol: every argument is a C-contiguous float64, int64
 * or bool NumPy array that the Python callers allocate; `arg` checks type and size, and
 * outputs are written in place. Each kernel has a NumPy reference next to its caller
 * (docs/kernel.md lists them) that tests/test_kernels.py compares it with.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

typedef struct {
    Py_buffer b[40];
    int n;
} Buffers;

static void release(Buffers *bs) {
    for (int i = 0; i < bs->n; i++) PyBuffer_Release(&bs->b[i]);
    bs->n = 0;
}

/* the buffer of argument i, writable or not, C-contiguous, of `count` items of type
 * `kind`: 'd' float64, 'q' int64, 'b' one-byte bool or uint8. Anything else (another
 * dtype, a wrong size, a strided view) raises: a misread array must never become a
 * torque. */
static void *arg(Buffers *bs, PyObject *args, Py_ssize_t i, Py_ssize_t count, char kind,
                 int writable) {
    PyObject *o = PyTuple_GET_ITEM(args, i);
    Py_buffer *b = &bs->b[bs->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, b, flags) < 0) return NULL;
    bs->n++;
    const char *fmt = b->format ? b->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    int size = kind == 'b' ? 1 : 8;
    int ok = fmt[1] == '\0' && b->itemsize == size;
    if (kind == 'd') ok = ok && fmt[0] == 'd';
    else if (kind == 'q') ok = ok && (fmt[0] == 'q' || fmt[0] == 'l');
    else ok = ok && (fmt[0] == '?' || fmt[0] == 'B');
    if (!ok || b->len != count * size) {
        PyErr_Format(PyExc_ValueError,
                     "invqp._kernel: argument %zd is %zd bytes of format '%s', expected %zd "
                     "items of type '%c'",
                     i, b->len, b->format ? b->format : "B", count, kind);
        return NULL;
    }
    return b->buf;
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

/* The chain tables of fk from the arguments i .. i + 4 (parent, kind, jR, jt, axis). */
typedef struct {
    const long long *parent, *kind;
    const double *jR, *jt, *axis;
} Chain;

static int chain_args(Buffers *bs, PyObject *args, Py_ssize_t i, Py_ssize_t n, Chain *c) {
    c->parent = arg(bs, args, i, n, 'q', 0);
    c->kind = c->parent ? arg(bs, args, i + 1, n, 'q', 0) : NULL;
    c->jR = c->kind ? arg(bs, args, i + 2, n * 9, 'd', 0) : NULL;
    c->jt = c->jR ? arg(bs, args, i + 3, n * 3, 'd', 0) : NULL;
    c->axis = c->jt ? arg(bs, args, i + 4, n * 3, 'd', 0) : NULL;
    if (!c->axis) return -1;
    for (Py_ssize_t k = 0; k < n; k++) {
        if (c->parent[k] >= k || c->parent[k] < -1 || c->kind[k] < 0 || c->kind[k] > 1) {
            PyErr_SetString(PyExc_ValueError, "invqp._kernel: joints not in parent-first order");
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
 * invqp/kinematics.py (frame_jets). */
static PyObject *frame_jets(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 24) {
        PyErr_SetString(PyExc_TypeError, "frame_jets takes 24 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    Py_ssize_t F = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 1));
    long degree = PyLong_AsLong(PyTuple_GET_ITEM(args, 2));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || n > 64 || F < 0 || degree < 0 || degree > 1) {
        PyErr_SetString(PyExc_ValueError, "frame_jets: 0 < n <= 64, F >= 0, degree 0 or 1");
        return NULL;
    }
    int o = (int)degree + 2;
    Chain ch;
    const double *q = arg(&bs, args, 3, n, 'd', 0);
    const double *dq = q ? arg(&bs, args, 4, n, 'd', 0) : NULL;
    const double *ddq = dq ? arg(&bs, args, 5, n, 'd', 0) : NULL;
    const double *dddq = ddq ? arg(&bs, args, 6, n, 'd', 0) : NULL;
    if (!dddq || chain_args(&bs, args, 7, n, &ch) < 0) { release(&bs); return NULL; }
    const double *W = arg(&bs, args, 12, n * n, 'd', 0);
    const long long *rows = W ? arg(&bs, args, 13, F, 'q', 0) : NULL;
    const double *PR = rows ? arg(&bs, args, 14, F * 9, 'd', 0) : NULL;
    const double *Pt = PR ? arg(&bs, args, 15, F * 3, 'd', 0) : NULL;
    const double *sup = Pt ? arg(&bs, args, 16, F * n, 'd', 0) : NULL;
    const double *Minv = sup ? arg(&bs, args, 17, n * n, 'd', 0) : NULL;
    double *pos = Minv ? arg(&bs, args, 18, F * 3, 'd', 1) : NULL;
    double *rot = pos ? arg(&bs, args, 19, F * 9, 'd', 1) : NULL;
    double *lin = rot ? arg(&bs, args, 20, F * o * 3, 'd', 1) : NULL;
    double *ang = lin ? arg(&bs, args, 21, F * o * 3, 'd', 1) : NULL;
    double *ilin = ang ? arg(&bs, args, 22, F * 3 * n, 'd', 1) : NULL;
    double *iang = ilin ? arg(&bs, args, 23, F * 3 * n, 'd', 1) : NULL;
    if (!iang) { release(&bs); return NULL; }
    for (Py_ssize_t f = 0; f < F; f++) {
        if (rows[f] < 0 || rows[f] > n) {
            release(&bs);
            PyErr_SetString(PyExc_IndexError, "frame_jets: frame row out of range");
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
 * writes them, from the arguments first .. first + 5, for F frames, n joints and o orders. */
typedef struct {
    const double *pos, *rot, *lin, *ang, *ilin, *iang;
} Frames;

static int frame_args(Buffers *bs, PyObject *args, Py_ssize_t first, Py_ssize_t F, Py_ssize_t n,
                      int o, Frames *fr) {
    fr->pos = arg(bs, args, first, F * 3, 'd', 0);
    fr->rot = fr->pos ? arg(bs, args, first + 1, F * 9, 'd', 0) : NULL;
    fr->lin = fr->rot ? arg(bs, args, first + 2, F * o * 3, 'd', 0) : NULL;
    fr->ang = fr->lin ? arg(bs, args, first + 3, F * o * 3, 'd', 0) : NULL;
    fr->ilin = fr->ang ? arg(bs, args, first + 4, F * 3 * n, 'd', 0) : NULL;
    fr->iang = fr->ilin ? arg(bs, args, first + 5, F * 3 * n, 'd', 0) : NULL;
    return fr->iang ? 0 : -1;
}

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
static PyObject *frame_motion(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 16) {
        PyErr_SetString(PyExc_TypeError, "frame_motion takes 16 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    Py_ssize_t F = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 1));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || n > 64 || F < 0) {
        PyErr_SetString(PyExc_ValueError, "frame_motion: 0 < n <= 64, F >= 0");
        return NULL;
    }
    Chain ch;
    const double *q = arg(&bs, args, 2, n, 'd', 0);
    const double *dq = q ? arg(&bs, args, 3, n, 'd', 0) : NULL;
    if (!dq || chain_args(&bs, args, 4, n, &ch) < 0) { release(&bs); return NULL; }
    const long long *rows = arg(&bs, args, 9, F, 'q', 0);
    const double *PR = rows ? arg(&bs, args, 10, F * 9, 'd', 0) : NULL;
    const double *Pt = PR ? arg(&bs, args, 11, F * 3, 'd', 0) : NULL;
    const double *sup = Pt ? arg(&bs, args, 12, F * n, 'd', 0) : NULL;
    double *pos = sup ? arg(&bs, args, 13, F * 3, 'd', 1) : NULL;
    double *jac = pos ? arg(&bs, args, 14, F * 3 * n, 'd', 1) : NULL;
    double *djac = jac ? arg(&bs, args, 15, F * 3 * n, 'd', 1) : NULL;
    if (!djac) { release(&bs); return NULL; }
    for (Py_ssize_t f = 0; f < F; f++) {
        if (rows[f] < 0 || rows[f] > n) {
            release(&bs);
            PyErr_SetString(PyExc_IndexError, "frame_motion: frame row out of range");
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
static PyObject *sphere_pairs(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 16) {
        PyErr_SetString(PyExc_TypeError, "sphere_pairs takes 16 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    Py_ssize_t k = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 1));
    long degree = PyLong_AsLong(PyTuple_GET_ITEM(args, 2));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || k < 0 || degree < 0 || degree > 1) {
        PyErr_SetString(PyExc_ValueError, "sphere_pairs: n > 0, k >= 0, degree 0 or 1");
        return NULL;
    }
    Py_ssize_t F = PyObject_Length(PyTuple_GET_ITEM(args, 3));
    Py_ssize_t O = PyObject_Length(PyTuple_GET_ITEM(args, 11));
    if (F < 0 || O < 0) return NULL;
    int o = (int)degree + 2, od = (int)degree + 3;
    Frames fr;
    if (frame_args(&bs, args, 3, F, n, o, &fr) < 0) { release(&bs); return NULL; }
    const double *pos = fr.pos, *rot = fr.rot, *lin = fr.lin, *ang = fr.ang;
    const double *ilin = fr.ilin, *iang = fr.iang;
    const long long *rows = arg(&bs, args, 9, k, 'q', 0);
    const double *local = rows ? arg(&bs, args, 10, k * 3, 'd', 0) : NULL;
    const double *obs = local ? arg(&bs, args, 11, O * od * 3, 'd', 0) : NULL;
    const long long *pobs = obs ? arg(&bs, args, 12, k, 'q', 0) : NULL;
    double *dd = pobs ? arg(&bs, args, 13, k * od, 'd', 1) : NULL;
    double *irow = dd ? arg(&bs, args, 14, k * n, 'd', 1) : NULL;
    if (!irow) { release(&bs); return NULL; }
    const double *offset = NULL;
    if (PyTuple_GET_ITEM(args, 15) != Py_None) {
        offset = arg(&bs, args, 15, k, 'd', 0);
        if (!offset) { release(&bs); return NULL; }
    }
    double sign = offset ? -1.0 : 1.0;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (rows[i] < 0 || rows[i] >= F || pobs[i] < 0 || pobs[i] >= O) {
            release(&bs);
            PyErr_SetString(PyExc_IndexError, "sphere_pairs: frame or obstacle out of range");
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
static PyObject *capsule_balls(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 19) {
        PyErr_SetString(PyExc_TypeError, "capsule_balls takes 19 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    Py_ssize_t k = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 1));
    long degree = PyLong_AsLong(PyTuple_GET_ITEM(args, 2));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || k < 0 || degree < 0 || degree > 1) {
        PyErr_SetString(PyExc_ValueError, "capsule_balls: n > 0, k >= 0, degree 0 or 1");
        return NULL;
    }
    Py_ssize_t F = PyObject_Length(PyTuple_GET_ITEM(args, 3));
    Py_ssize_t O = PyObject_Length(PyTuple_GET_ITEM(args, 14));
    if (F < 0 || O < 0) return NULL;
    int o = (int)degree + 2, od = (int)degree + 3;
    Frames fr;
    if (frame_args(&bs, args, 3, F, n, o, &fr) < 0) { release(&bs); return NULL; }
    const double *pos = fr.pos, *rot = fr.rot, *lin = fr.lin, *ang = fr.ang;
    const double *ilin = fr.ilin, *iang = fr.iang;
    const long long *rows = arg(&bs, args, 9, k, 'q', 0);
    const double *centre = rows ? arg(&bs, args, 10, k * 3, 'd', 0) : NULL;
    const double *axis = centre ? arg(&bs, args, 11, k * 3, 'd', 0) : NULL;
    const double *half = axis ? arg(&bs, args, 12, k, 'd', 0) : NULL;
    const double *rad = half ? arg(&bs, args, 13, k, 'd', 0) : NULL;
    const double *obs = rad ? arg(&bs, args, 14, O * od * 3, 'd', 0) : NULL;
    const long long *pobs = obs ? arg(&bs, args, 15, k, 'q', 0) : NULL;
    double *dd = pobs ? arg(&bs, args, 16, k * od, 'd', 1) : NULL;
    double *irow = dd ? arg(&bs, args, 17, k * n, 'd', 1) : NULL;
    long long *kind = irow ? arg(&bs, args, 18, k, 'q', 1) : NULL;
    if (!kind) { release(&bs); return NULL; }
    for (Py_ssize_t i = 0; i < k; i++) {
        if (rows[i] < 0 || rows[i] >= F || pobs[i] < 0 || pobs[i] >= O) {
            release(&bs);
            PyErr_SetString(PyExc_IndexError, "capsule_balls: frame or obstacle out of range");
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
static PyObject *invariance_rows(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 11) {
        PyErr_SetString(PyExc_TypeError, "invariance_rows takes 11 arguments");
        return NULL;
    }
    Py_ssize_t k = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    long r = PyLong_AsLong(PyTuple_GET_ITEM(args, 1));
    int look = PyObject_IsTrue(PyTuple_GET_ITEM(args, 2));
    if (PyErr_Occurred()) return NULL;
    if (k < 0 || r < 1 || r > 3) {
        PyErr_SetString(PyExc_ValueError, "invariance_rows: k >= 0 and r in 1..3");
        return NULL;
    }
    const double *dp = arg(&bs, args, 3, k * r, 'd', 0);
    const double *dpol = dp ? arg(&bs, args, 4, k * r, 'd', 0) : NULL;
    const double *z = dpol ? arg(&bs, args, 5, k, 'd', 0) : NULL;
    const double *g = z ? arg(&bs, args, 6, k, 'd', 0) : NULL;
    const double *tay = g ? arg(&bs, args, 7, r + 1, 'd', 0) : NULL;
    double *phi = tay ? arg(&bs, args, 8, k, 'd', 1) : NULL;
    unsigned char *act = phi ? arg(&bs, args, 9, k, 'b', 1) : NULL;
    double *zc = act ? arg(&bs, args, 10, k, 'd', 1) : NULL;
    if (!zc) { release(&bs); return NULL; }
    double check = 0.0;
    for (Py_ssize_t i = 0; i < k * r; i++) check += dp[i] * 0.0 + dpol[i] * 0.0;
    for (Py_ssize_t i = 0; i < k; i++) check += z[i] * 0.0;
    if (!isfinite(check)) { /* a NaN or inf anywhere: the caller names the constraint */
        release(&bs);
        return PyLong_FromLong(-1);
    }
    long inside = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        const double *d = dp + i * r;
        double ph = phi_row(d, (int)r, g[i]), sw = ph;
        phi[i] = ph;
        if (look) {
            double full[4], ahead[3];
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
            double cap = in_iv ? g[i] : 0.0;
            if (look && r == 1) { /* (26), or back on the boundary by the period's end */
                double ahead_cap = -d[0] / tay[1];
                if (ph < 0.0 || ahead_cap > cap) cap = ahead_cap;
            }
            /* degree 1 with lookahead: the bound itself, not pinned at z_no */
            zc[i] = (look && r == 1) || z[i] > cap ? cap : z[i];
        } else {
            zc[i] = z[i];
        }
    }
    release(&bs);
    return PyLong_FromLong(inside);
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
static PyObject *impedance_at(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 30) {
        PyErr_SetString(PyExc_TypeError, "impedance_at takes 30 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    long order = PyLong_AsLong(PyTuple_GET_ITEM(args, 1));
    int ns = PyObject_IsTrue(PyTuple_GET_ITEM(args, 2));
    double dm = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 3));
    long long row = PyLong_AsLongLong(PyTuple_GET_ITEM(args, 12));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || n > 64 || order < 0 || order > 1 || row < 0 || row > n) {
        PyErr_SetString(PyExc_ValueError, "impedance_at: 0 < n <= 64, order 0 or 1, 0 <= row <= n");
        return NULL;
    }
    Chain ch;
    const double *q = arg(&bs, args, 4, n, 'd', 0);
    const double *dq = q ? arg(&bs, args, 5, n, 'd', 0) : NULL;
    const double *ddq = dq ? arg(&bs, args, 6, n, 'd', 0) : NULL;
    if (!ddq || chain_args(&bs, args, 7, n, &ch) < 0) { release(&bs); return NULL; }
    const double *Pt = arg(&bs, args, 13, 3, 'd', 0);
    const double *sf = Pt ? arg(&bs, args, 14, n, 'd', 0) : NULL;
    const double *pd = sf ? arg(&bs, args, 15, 3, 'd', 0) : NULL;
    const double *g = pd ? arg(&bs, args, 16, n, 'd', 0) : NULL;
    const double *dg = g ? arg(&bs, args, 17, n, 'd', 0) : NULL;
    const double *M = dg ? arg(&bs, args, 18, n * n, 'd', 0) : NULL;
    const double *C = M ? arg(&bs, args, 19, n * n, 'd', 0) : NULL;
    const double *qn = C ? arg(&bs, args, 20, n, 'd', 0) : NULL;
    const double *K = qn ? arg(&bs, args, 21, 3, 'd', 0) : NULL;
    const double *D = K ? arg(&bs, args, 22, 3, 'd', 0) : NULL;
    const double *Dq = D ? arg(&bs, args, 23, n, 'd', 0) : NULL;
    const double *Kn = Dq ? arg(&bs, args, 24, n, 'd', 0) : NULL;
    const double *Dn = Kn ? arg(&bs, args, 25, n, 'd', 0) : NULL;
    double *out = Dn ? arg(&bs, args, 26, (order + 1) * n, 'd', 1) : NULL;
    double *N = out ? arg(&bs, args, 27, n * n, 'd', 1) : NULL;
    double *gain = N ? arg(&bs, args, 28, n * n, 'd', 1) : NULL;
    double *mo = gain ? arg(&bs, args, 29, 6 * n + 3, 'd', 1) : NULL;
    if (!mo) { release(&bs); return NULL; }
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
static PyObject *implicit_nominal(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 7) {
        PyErr_SetString(PyExc_TypeError, "implicit_nominal takes 7 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    double c = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 1));
    double dt = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 2));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || n > 64) {
        PyErr_SetString(PyExc_ValueError, "implicit_nominal: 0 < n <= 64");
        return NULL;
    }
    const double *G = arg(&bs, args, 3, n * n, 'd', 0);
    const double *Mi = G ? arg(&bs, args, 4, n * n, 'd', 0) : NULL;
    const double *u = Mi ? arg(&bs, args, 5, n, 'd', 0) : NULL;
    double *x = u ? arg(&bs, args, 6, n, 'd', 1) : NULL;
    if (!x) { release(&bs); return NULL; }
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
            PyErr_SetString(PyExc_ZeroDivisionError, "implicit_nominal: singular step matrix");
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
        PyErr_SetString(PyExc_ZeroDivisionError, "implicit_nominal: non-finite solution");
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
static PyObject *qp_fast(PyObject *self, PyObject *args) {
    Buffers bs = {.n = 0};
    if (PyTuple_GET_SIZE(args) != 12) {
        PyErr_SetString(PyExc_TypeError, "qp_fast takes 12 arguments");
        return NULL;
    }
    Py_ssize_t n = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 0));
    Py_ssize_t k = PyLong_AsSsize_t(PyTuple_GET_ITEM(args, 1));
    int identity = PyObject_IsTrue(PyTuple_GET_ITEM(args, 6));
    double dtol = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 7));
    double rtol = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 8));
    double ftol = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 9));
    if (PyErr_Occurred()) return NULL;
    if (n <= 0 || n > 64 || k < 0) {
        PyErr_SetString(PyExc_ValueError, "qp_fast: 0 < n <= 64, k >= 0");
        return NULL;
    }
    const double *G = arg(&bs, args, 2, k * n, 'd', 0);
    const double *h = G ? arg(&bs, args, 3, k, 'd', 0) : NULL;
    const double *u0 = h ? arg(&bs, args, 4, n, 'd', 0) : NULL;
    const double *Wi = NULL;
    if (u0 && !identity) Wi = arg(&bs, args, 5, n * n, 'd', 0);
    double *viol = (u0 && (identity || Wi)) ? arg(&bs, args, 10, k, 'd', 1) : NULL;
    double *u = viol ? arg(&bs, args, 11, n, 'd', 1) : NULL;
    if (!u) { release(&bs); return NULL; }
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

static PyMethodDef methods[] = {
    {"frame_jets", frame_jets, METH_VARARGS, "Frame jets from the joint positions on."},
    {"frame_motion", frame_motion, METH_VARARGS, "Frame origins, Jacobians and their rates."},
    {"sphere_pairs", sphere_pairs, METH_VARARGS, "Robot-sphere to obstacle-point distance jets."},
    {"capsule_balls", capsule_balls, METH_VARARGS, "Capsule-body to ball-centre distance jets."},
    {"invariance_rows", invariance_rows, METH_VARARGS, "Phi, lookahead and policy (26)."},
    {"impedance_at", impedance_at, METH_VARARGS, "impedance with the frame's kinematics."},
    {"implicit_nominal", implicit_nominal, METH_VARARGS, "Implicit step of the nominal input."},
    {"qp_fast", qp_fast, METH_VARARGS, "Analytic QP solution (8) of the violated rows."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel",
                                    "invqp's compiled cycle kernels", -1, methods};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&module); }
