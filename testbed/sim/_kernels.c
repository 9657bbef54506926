/* testbed.sim._kernels: the simulator's per-step kernels (``wheel_kernel``, ``snapshot_kernel``) in C.
 *
 * What: two functions (they replaced a numba build of the same maths, with the same arguments and
 * outputs): ``wheel_kernel`` does steps 2-6 of ``Simulator.step`` for every wheel (the tyre springs or
 * Bullet's centre of pressure, the carrier slips, the combined-slip forces, the spin torques and their
 * housing reactions, the axles' roll springs); ``snapshot_kernel`` is ``testbed.sim.state.snapshot``
 * (the buffer of every array field of a ``SimState`` and its scalar fields by ``SC_*``). The constant
 * arrays come from ``testbed.sim.kernel_arrays.pack_wheels`` / ``pack_snapshot``. ``wheel_step`` binds
 * ``wheel_kernel``'s constants (checked once) and PyBullet's ``applyExternalForce`` / ``applyExternalTorque``
 * into a ``WheelStep`` whose ``step`` runs the same maths and then makes the calls
 * ``Simulator._forces_compiled`` made in Python (same arguments to the bit, same order, built here:
 * ~8 us of Python glue less per step), returning the torques and F_z, F_x, F_y as lists of floats.
 *
 * Why C: numba cost ~130 MiB per process (peak RSS after import and a first step: 206 MiB with numba,
 * 77 MiB without) and ~0.7 s of start-up (8 s with a cold cache), and its unboxing of PyBullet's nested
 * result tuples cost more than the arithmetic (wheel_kernel: ~20 us a call with numba, ~4 us here).
 * Here the tuples are read directly (``PyTuple_GET_ITEM``, ``PyFloat_AS_DOUBLE``) and the arrays
 * through the buffer protocol (C-contiguous float64 / int64 / bool, no numpy headers).
 *
 * Bit for bit: the same equations in the same order of floating-point operations as the scalar Python
 * (``testbed.sim.kernel``, ``testbed.sim.state``); libm's tan, atan, atan2, asin, sin, cos, tanh and
 * sqrt as CPython's ``math`` calls them; ``math.hypot`` as CPython 3.11's own algorithm (``py_hypot``,
 * also exported for its test); Python's float ``%`` and ``min``/``max``. Built with
 * ``-O2 -ffp-contract=off -fno-fast-math`` (``setup.py``): no FMA contraction, IEEE semantics, so the
 * results are those of the scalar Python. ``tests/sim/test_ckernels.py`` pins them (wheel by wheel and
 * field by field over the states of real runs, both contact models, tyre on and off) and
 * ``tests/sim/test_reference_run.py`` a whole run.
 *
 * Built by ``pip install`` (``setup.py``: an optional extension; if it fails to build, ``Simulator``
 * falls back to the scalar Python with a warning; an editable install does not rebuild it after a change
 * here: run ``pip install -e .`` again). Every argument is checked (types, dtypes,
 * contiguity, shapes, index ranges) before anything is computed or written: a bad call raises
 * TypeError or ValueError, never crashes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* rows of wheel_kernel's ``out`` (= kernel_arrays.OUT_*) */
enum { OUT_FX_W, OUT_FY_W, OUT_FZ_W, OUT_CX, OUT_CY, OUT_APPLY, OUT_FZ, OUT_FX, OUT_FY, OUT_ROWS };
/* entries of snapshot_kernel's second result (= kernel_arrays.SC_*) */
enum {
    SC_LLT_A, SC_LLT_B, SC_ROLL_A, SC_PITCH_A, SC_YAW_A, SC_ROLL_B, SC_PITCH_B, SC_YAW_B, SC_ARTICULATION,
    SC_SPEED, SC_AX_TRAILER, SC_AY_TRAILER, SC_STEER_L, SC_STEER_R, SC_FIFTH_WHEEL, SC_TIP_TRAILER,
    SC_TIP_SIDE_TRAILER, SC_TIP_TRACTOR, SC_TIP_SIDE_TRACTOR, SC_CHK, SC_N
};

#define SLIP_V_MIN_MPS 3.0 /* = kernel.SLIP_V_MIN_MPS (exported; Simulator checks it) */

static PyObject *np_empty = NULL; /* numpy.empty, for snapshot_kernel's results */

/* ---------------------------------------------------------------------------------------------- */
/* libm wrappers kept out of line: GCC would otherwise merge sin(x) and cos(x) of one argument into a
 * sincos call; the scalar Python calls them separately */
static __attribute__((noinline)) double c_sin(double x) { return sin(x); }
static __attribute__((noinline)) double c_cos(double x) { return cos(x); }
/* v**2 as CPython computes a float to the power 2 (libm's pow; GCC would otherwise fold pow(v, 2.0) into
 * v * v, which differs from glibc's pow by an ulp for some v) */
static __attribute__((noinline)) double c_pow2(double v)
{
    volatile double two = 2.0;
    return pow(v, two);
}

/* x y as an unevaluated sum hi + lo, exactly (Dekker's mul12, as CPython 3.11's dl_mul) */
static inline void dl_mul(double x, double y, double *hi, double *lo)
{
    double c = 134217729.0 * x; /* 2^27 + 1: Veltkamp's split */
    double xh = c - (c - x);
    double xl = x - xh;
    c = 134217729.0 * y;
    double yh = c - (c - y);
    double yl = y - yh;
    double p = xh * yh;
    double q = xh * yl + xl * yh;
    double z = p + q;
    *hi = z;
    *lo = p - z + q + xl * yl;
}

/* math.hypot of CPython 3.11 for two arguments (its vector_norm) */
static double py_hypot(double x, double y)
{
    double ax = x < 0.0 ? -x : x;
    double ay = y < 0.0 ? -y : y;
    if (isinf(ax) || isinf(ay)) return INFINITY;
    if (isnan(ax) || isnan(ay)) return NAN;
    double mx = ax > ay ? ax : ay;
    if (mx == 0.0) return mx;
    double post = 1.0;
    int e;
    (void)frexp(mx, &e);
    if (e < -1023) { /* subnormal: 2^-e would overflow; CPython divides by DBL_MIN first */
        ax /= DBL_MIN;
        ay /= DBL_MIN;
        post = DBL_MIN;
        (void)frexp(mx / DBL_MIN, &e);
    }
    double scale = ldexp(1.0, -e);
    double csum = 1.0, frac1 = 0.0, frac2 = 0.0, hi, lo, s, v;
    double vs[2] = {ax, ay};
    for (int k = 0; k < 2; k++) {
        v = vs[k] * scale;
        dl_mul(v, v, &hi, &lo);
        s = csum + hi;
        frac2 += hi - (s - csum);
        csum = s;
        frac1 += lo;
    }
    double h = sqrt(csum - 1.0 + (frac1 + frac2));
    dl_mul(-h, h, &hi, &lo);
    s = csum + hi;
    frac2 += hi - (s - csum);
    csum = s;
    frac1 += lo;
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h);
    return post * (h / scale);
}

/* Python's float %: the result has the sign of the divisor */
static double py_mod(double vx, double wx)
{
    double mod = fmod(vx, wx);
    if (mod) {
        if ((wx < 0) != (mod < 0)) mod += wx;
    }
    else {
        mod = copysign(0.0, wx);
    }
    return mod;
}

/* ---------------------------------------------------------------------------------------------- */
/* argument checks */

static void where(char *w, size_t n, const char *name, Py_ssize_t i, Py_ssize_t j, Py_ssize_t k)
{
    if (i < 0)
        snprintf(w, n, "%s", name);
    else if (j < 0)
        snprintf(w, n, "%s[%zd]", name, i);
    else if (k < 0)
        snprintf(w, n, "%s[%zd][%zd]", name, i, j);
    else
        snprintf(w, n, "%s[%zd][%zd][%zd]", name, i, j, k);
}

/* length of a tuple or list, or -1 with TypeError */
static Py_ssize_t seq_size(PyObject *s, const char *name, Py_ssize_t i, Py_ssize_t j)
{
    if (PyTuple_Check(s)) return PyTuple_GET_SIZE(s);
    if (PyList_Check(s)) return PyList_GET_SIZE(s);
    char w[128];
    where(w, sizeof w, name, i, j, -1);
    PyErr_Format(PyExc_TypeError, "%s must be a tuple or list, got %.100s", w, Py_TYPE(s)->tp_name);
    return -1;
}

/* item k of a tuple or list already checked by seq_size (borrowed; no Python code runs while held) */
static inline PyObject *seq_get(PyObject *s, Py_ssize_t k)
{
    return PyTuple_Check(s) ? PyTuple_GET_ITEM(s, k) : PyList_GET_ITEM(s, k);
}

static int too_short(const char *name, Py_ssize_t i, Py_ssize_t j, Py_ssize_t got, Py_ssize_t need, int exact)
{
    char w[128];
    where(w, sizeof w, name, i, j, -1);
    PyErr_Format(PyExc_ValueError, "%s has %zd entries, %s %zd", w, got, exact ? "expected" : "needs at least", need);
    return -1;
}

/* a float (or an int) without running any Python code */
static int item_double(PyObject *o, double *x, const char *name, Py_ssize_t i, Py_ssize_t j, Py_ssize_t k)
{
    if (PyFloat_Check(o)) {
        *x = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    if (PyLong_Check(o)) {
        *x = PyLong_AsDouble(o);
        return (*x == -1.0 && PyErr_Occurred()) ? -1 : 0;
    }
    char w[128];
    where(w, sizeof w, name, i, j, k);
    PyErr_Format(PyExc_TypeError, "%s must be a float, got %.100s", w, Py_TYPE(o)->tp_name);
    return -1;
}

/* exactly n floats of a tuple or list: name[i][j] */
static int read_vec(PyObject *s, Py_ssize_t n, double *out, const char *name, Py_ssize_t i, Py_ssize_t j)
{
    Py_ssize_t len = seq_size(s, name, i, j);
    if (len < 0) return -1;
    if (len != n) return too_short(name, i, j, len, n, 1);
    for (Py_ssize_t k = 0; k < n; k++)
        if (item_double(seq_get(s, k), out + k, name, i, j, k) < 0) return -1;
    return 0;
}

typedef struct {
    double p[3], q[4], v[3], w[3];
} Link;

/* a getLinkState(s) entry: position [0], quaternion [1], and (with velocities) [6], [7]; name[i] */
static int read_link(PyObject *s, Link *L, int velocities, const char *name, Py_ssize_t i)
{
    Py_ssize_t len = seq_size(s, name, i, -1);
    if (len < 0) return -1;
    if (len < (velocities ? 8 : 2)) return too_short(name, i, -1, len, velocities ? 8 : 2, 0);
    /* name[i][field], or name[field] for a single link state (i < 0) */
#define AT(f) (i < 0 ? (f) : i), (i < 0 ? -1 : (f))
    if (read_vec(seq_get(s, 0), 3, L->p, name, AT(0)) < 0) return -1;
    if (read_vec(seq_get(s, 1), 4, L->q, name, AT(1)) < 0) return -1;
    if (!velocities) return 0;
    if (read_vec(seq_get(s, 6), 3, L->v, name, AT(6)) < 0) return -1;
    return read_vec(seq_get(s, 7), 3, L->w, name, AT(7));
#undef AT
}

/* getJointStates: (position, velocity) of every entry */
static int read_joints(PyObject *js, Py_ssize_t n, double *pos, double *vel, const char *name)
{
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *s = seq_get(js, k);
        Py_ssize_t len = seq_size(s, name, k, -1);
        if (len < 0) return -1;
        if (len < 2) return too_short(name, k, -1, len, 2, 0);
        if (item_double(seq_get(s, 0), pos + k, name, k, 0, -1) < 0) return -1;
        if (item_double(seq_get(s, 1), vel + k, name, k, 1, -1) < 0) return -1;
    }
    return 0;
}

static int arg_double(PyObject *o, const char *name, double *x)
{
    if (!PyFloat_Check(o) && !PyLong_Check(o) && !PyIndex_Check(o) && !PyNumber_Check(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be a float, got %.100s", name, Py_TYPE(o)->tp_name);
        return -1;
    }
    *x = PyFloat_AsDouble(o);
    if (*x == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s must be a float, got %.100s", name, Py_TYPE(o)->tp_name);
        return -1;
    }
    return 0;
}

static int arg_index(PyObject *o, const char *name, Py_ssize_t lo, Py_ssize_t hi, Py_ssize_t *x)
{
    if (!PyIndex_Check(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be an int, got %.100s", name, Py_TYPE(o)->tp_name);
        return -1;
    }
    *x = PyNumber_AsSsize_t(o, PyExc_OverflowError);
    if (*x == -1 && PyErr_Occurred()) return -1;
    if (*x < lo || *x >= hi) {
        PyErr_Format(PyExc_ValueError, "%s = %zd is out of range [%zd, %zd)", name, *x, lo, hi);
        return -1;
    }
    return 0;
}

static int arg_bool(PyObject *o, const char *name, int *x)
{
    *x = PyObject_IsTrue(o);
    if (*x < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s must be a bool, got %.100s", name, Py_TYPE(o)->tp_name);
        return -1;
    }
    return 0;
}

/* kinds of array element */
#define K_F64 'd'
#define K_I64 'q'
#define K_BOOL '?'

static const char *kind_name(char kind)
{
    return kind == K_F64 ? "float64" : kind == K_I64 ? "int64" : "bool";
}

static int kind_ok(const Py_buffer *v, char kind)
{
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=' || (PY_LITTLE_ENDIAN && *f == '<')) f++;
    if (f[0] == '\0' || f[1] != '\0') return 0;
    switch (kind) {
    case K_F64: return f[0] == 'd' && v->itemsize == 8;
    case K_I64: return (f[0] == 'l' || f[0] == 'q') && v->itemsize == 8;
    default: return f[0] == '?' && v->itemsize == 1;
    }
}

/* a C-contiguous array of ``kind`` with ``ndim`` dimensions and the given sizes (-1: any) */
static int get_array(PyObject *o, const char *name, char kind, int writable, int ndim, Py_ssize_t d0,
                     Py_ssize_t d1, Py_ssize_t d2, Py_buffer *v)
{
    if (!PyObject_CheckBuffer(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be a numpy array of %s, got %.100s", name, kind_name(kind),
                     Py_TYPE(o)->tp_name);
        return -1;
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, v, flags) < 0) {
        PyErr_Clear();
        v->obj = NULL;
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s array", name, writable ? ", writable" : "");
        return -1;
    }
    if (!kind_ok(v, kind)) {
        PyErr_Format(PyExc_TypeError, "%s must be an array of %s, got format '%s' (itemsize %zd)", name,
                     kind_name(kind), v->format ? v->format : "B", v->itemsize);
        return -1;
    }
    Py_ssize_t want[3] = {d0, d1, d2};
    int ok = v->ndim == ndim;
    for (int k = 0; ok && k < ndim; k++)
        if (want[k] >= 0 && v->shape[k] != want[k]) ok = 0;
    if (!ok) {
        char got[96] = "", exp[96] = "";
        size_t g = 0, e = 0;
        for (int k = 0; k < v->ndim && g < sizeof got - 24; k++)
            g += (size_t)snprintf(got + g, sizeof got - g, k ? ", %zd" : "%zd", v->shape[k]);
        for (int k = 0; k < ndim && k < 3; k++) {
            if (want[k] >= 0)
                e += (size_t)snprintf(exp + e, sizeof exp - e, k ? ", %zd" : "%zd", want[k]);
            else
                e += (size_t)snprintf(exp + e, sizeof exp - e, k ? ", *" : "*");
        }
        PyErr_Format(PyExc_ValueError, "%s must have shape (%s), got (%s)", name, exp, got);
        return -1;
    }
    return 0;
}

static int index_range(const int64_t *a, Py_ssize_t n, int64_t lo, int64_t hi, const char *name)
{
    for (Py_ssize_t k = 0; k < n; k++)
        if (a[k] < lo || a[k] >= hi) {
            PyErr_Format(PyExc_ValueError, "%s[%zd] = %lld is out of range [%lld, %lld)", name, k, (long long)a[k],
                         (long long)lo, (long long)hi);
            return -1;
        }
    return 0;
}

static void release_all(Py_buffer *b, int n)
{
    for (int k = 0; k < n; k++)
        if (b[k].obj != NULL) PyBuffer_Release(&b[k]);
}

/* ---------------------------------------------------------------------------------------------- */
/* wheel_kernel */

PyDoc_STRVAR(wheel_kernel_doc,
"wheel_kernel(ls, js, spring, tyre_on, fz_b, mx, my, dt, q_drive, spin_smooth, tan_alpha_max, sph, n_sph,\n"
"             r_e_a, f_r_a, kc, driven, row_a, roll_k, roll_c, out, torques, react) -> float\n\n"
"Steps 2-6 of Simulator.step for every wheel, the maths of testbed.sim.kernel in one call (scalar reference:\n"
"Simulator._wheel_forces): ``ls`` getLinkStates of the n wheels then the trailer (velocities on), ``js`` getJointStates\n"
"of the n spin, na roll and the fifth-wheel roll joints; ``fz_b``, ``mx``, ``my`` (n,) Bullet's contact\n"
"sums; ``sph`` (n, m, 4), ``n_sph`` (n,) int64, ``r_e_a``, ``f_r_a`` (n,), ``kc`` (n, 16), ``driven`` (n,)\n"
"bool, ``row_a`` (n,) int64 in [0, 3), ``roll_k``, ``roll_c`` (na,) (kernel_arrays.pack_wheels). Writes\n"
"``out`` (9, n), ``torques`` (n + na,), ``react`` (3, 3); returns the sum of the state values read.");

enum { W_FZB, W_MX, W_MY, W_SPH, W_NSPH, W_RE, W_FR, W_KC, W_DRV, W_ROW, W_RK, W_RC, W_OUT, W_TQ, W_RCT, W_NB };

/* the constants and output buffers of wheel_kernel (the arrays of kernel_arrays.pack_wheels), checked */
typedef struct {
    Py_ssize_t n, na, m;
    const double *sph, *r_e_a, *f_r_a, *kca, *roll_k, *roll_c;
    const int64_t *n_sph, *row_a;
    const unsigned char *driven;
    double *out, *torques, *react;
} WConsts;

/* steps 2-6 for every wheel (wheel_kernel's, WheelStep.step's and Stepper.advance's maths) on the link
 * states L[0..n] (the wheels, then the trailer) and the joint positions / rates of the n spin, na roll
 * and the fifth-wheel roll joints; writes K's outputs and returns the sum of the state values read */
static double wheel_math(const WConsts *K, const Link *L, const double *jpos, const double *jvel, int spring,
                         int tyre_on, const double *fz_b, const double *mxa, const double *mya, double dt,
                         double q_drive, double spin_smooth, double tam)
{
    const Py_ssize_t n = K->n, na = K->na, m = K->m;
    const double *sph = K->sph, *r_e_a = K->r_e_a, *f_r_a = K->f_r_a, *kca = K->kca;
    const double *roll_k = K->roll_k, *roll_c = K->roll_c;
    const int64_t *n_sph = K->n_sph, *row_a = K->row_a;
    const unsigned char *driven = K->driven;
    double *out = K->out, *torques = K->torques, *react = K->react;
    /* the computation (Simulator._wheel_forces and testbed.sim.kernel, line by line) */
    const Link *tl = &L[n];
    double chk = 0.0;
    for (int k = 0; k < 3; k++) chk += tl->p[k];
    for (int k = 0; k < 4; k++) chk += tl->q[k];
    for (int k = 0; k < 3; k++) chk += tl->v[k];
    for (int k = 0; k < 3; k++) chk += tl->w[k];
    for (Py_ssize_t j = 0; j < n + na + 1; j++) chk += jvel[j];
    for (int k = 0; k < 9; k++) react[k] = 0.0;
#define OUT(r, i) out[(r) * n + (i)]
    for (Py_ssize_t i = 0; i < n; i++) {
        const Link *s = &L[i];
        const double px = s->p[0], py = s->p[1], pz = s->p[2];
        const double qx = s->q[0], qy = s->q[1], qz = s->q[2], qw = s->q[3];
        const double vx0 = s->v[0], vy0 = s->v[1], vz0 = s->v[2];
        const double ox = s->w[0], oy = s->w[1], oz = s->w[2];
        chk += px + py + pz + qx + qy + qz + qw + vx0 + vy0 + vz0 + ox + oy + oz;
        const double spin = jvel[i];
        const double yx = 2.0 * (qx * qy - qw * qz);
        const double yy = 1.0 - 2.0 * (qx * qx + qz * qz);
        const double yz = 2.0 * (qy * qz + qw * qx);
        double f, cx, cy;
        /* 2. normal force and contact point */
        if (spring) { /* kernel.spring_contact */
            const double vrot = ox * yy - oy * yx;
            double m_off = 0.0;
            f = 0.0;
            for (int64_t k = 0; k < n_sph[i]; k++) {
                const double *sp = sph + (i * m + k) * 4;
                const double off = sp[0];
                const double delta = sp[1] - (pz + off * yz);
                if (delta > 0.0) {
                    const double fs = sp[2] * delta - sp[3] * (vz0 + off * vrot);
                    if (fs > 0.0) {
                        f += fs;
                        m_off += fs * off;
                    }
                }
            }
            if (f > 0.0) {
                cx = px + m_off / f * yx;
                cy = py + m_off / f * yy;
            }
            else {
                cx = px;
                cy = py;
            }
        }
        else {
            f = fz_b[i];
            if (f > 0.0) {
                cx = mxa[i] / f + vx0 * dt;
                cy = mya[i] / f + vy0 * dt;
            }
            else {
                cx = px;
                cy = py;
            }
        }
        OUT(OUT_FZ, i) = f;
        OUT(OUT_APPLY, i) = 0.0;
        if (!tyre_on) {
            OUT(OUT_FX, i) = 0.0;
            OUT(OUT_FY, i) = 0.0;
            continue;
        }
        /* 3. kernel.carrier_slips */
        const double r_e = r_e_a[i];
        const double nrm = py_hypot(yx, yy);
        const double hx = yy / nrm;
        const double hy = -yx / nrm;
        const double rx = cx - px;
        const double ry = cy - py;
        const double rz = -pz;
        const double wx = ox - spin * yx;
        const double wy = oy - spin * yy;
        const double wz = oz - spin * yz;
        const double vcx = vx0 + wy * rz - wz * ry;
        const double vcy = vy0 + wz * rx - wx * rz;
        const double vx = vcx * hx + vcy * hy;
        const double vy = vcy * hx - vcx * hy;
        double den = vx < 0.0 ? -vx : vx;
        if (den < SLIP_V_MIN_MPS) den = SLIP_V_MIN_MPS;
        const double kappa = (spin * r_e - vx) / den;
        double ta = -vy / den;
        if (ta > tam || ta < -tam) ta = ta > 0.0 ? tam : -tam;
        /* 4. kernel._tyre_forces_scalar */
        const double fzs = f > 0.0 ? f : 0.0;
        const double *kc = kca + i * 16;
        const double iv = kc[0], mu_a = kc[1], mu_b = kc[2], mu_min = kc[3];
        const double kx_a = kc[4], kx_b = kc[5], kx_min = kc[6], ky_a = kc[7], ky_b = kc[8], ky_min = kc[9];
        const double xpx = kc[10], xpy = kc[11], Cx = kc[12], Cy = kc[13], Ex = kc[14], Ey = kc[15];
        const double rr = fzs * iv;
        double mu = mu_a - mu_b * rr;
        if (mu < mu_min) mu = mu_min;
        const double kx = kx_a - kx_b * rr;
        const double ky = ky_a - ky_b * rr;
        const double bx = (kx > kx_min ? kx : kx_min) / (Cx * mu);
        const double by = (ky > ky_min ? ky : ky_min) / (Cy * mu);
        const double d = mu * fzs;
        const double tap = tan(xpy / by);
        const double rho = py_hypot(kappa * (bx / xpx), ta / tap);
        const double xs = rho * xpx;
        double sx, sy;
        if (xs > 1e-8)
            sx = c_sin(Cx * atan(Ex == 0.0 ? xs : xs - Ex * (xs - atan(xs)))) / xs;
        else
            sx = Cx;
        const double fx = kappa * d * bx * sx;
        const double qq = rho * tap;
        const double aeq = atan(qq);
        const double sec = qq > 1e-8 ? aeq / qq : 1.0;
        const double xa = by * aeq;
        if (xa > 1e-8)
            sy = c_sin(Cy * atan(Ey == 0.0 ? xa : xa - Ey * (xa - atan(xa)))) / xa;
        else
            sy = Cy;
        const double fy = ta * d * by * sy * sec;
        OUT(OUT_FX, i) = fx;
        OUT(OUT_FY, i) = fy;
        if (f > 0.0) {
            OUT(OUT_FX_W, i) = fx * hx - fy * hy;
            OUT(OUT_FY_W, i) = fx * hy + fy * hx;
            OUT(OUT_FZ_W, i) = spring ? f : 0.0;
            OUT(OUT_CX, i) = cx;
            OUT(OUT_CY, i) = cy;
            OUT(OUT_APPLY, i) = 1.0;
        }
        /* 5. rolling resistance, drive torque, -(r_e - r_loaded) F_x; the housing reactions */
        double t = -f_r_a[i] * fzs * r_e * tanh(spin / spin_smooth);
        if (driven[i]) {
            t += q_drive;
            react[0] -= q_drive * yx;
            react[1] -= q_drive * yy;
            react[2] -= q_drive * yz;
        }
        t -= (r_e - pz) * fx;
        torques[i] = t;
        double *row = react + 3 * row_a[i];
        row[0] += t * yx;
        row[1] += t * yy;
        row[2] += t * yz;
    }
#undef OUT
    /* 6. roll springs: -K phi - C phi' (testbed.vehicle.suspension.roll_spring_torque_nm) */
    for (Py_ssize_t a = 0; a < na; a++) torques[n + a] = -roll_k[a] * jpos[n + a] - roll_c[a] * jvel[n + a];
    return chk;
}

/* steps 2-6 for every wheel on checked constants (wheel_kernel's and WheelStep.step's maths); the sum of
 * the state values read in *chk_out; -1 with an exception on a bad ls / js */
static int wheel_compute(const WConsts *K, PyObject *ls, PyObject *js, int spring, int tyre_on, const double *fz_b,
                         const double *mxa, const double *mya, double dt, double q_drive, double spin_smooth,
                         double tam, double *chk_out)
{
    const Py_ssize_t n = K->n, na = K->na;
    double *mem = NULL;
    /* the PyBullet tuples, read once */
    Py_ssize_t nls = seq_size(ls, "ls", -1, -1), njs = seq_size(js, "js", -1, -1);
    if (nls < 0 || njs < 0) goto fail;
    if (nls != n + 1) {
        too_short("ls", -1, -1, nls, n + 1, 1);
        goto fail;
    }
    if (njs != n + na + 1) {
        too_short("js", -1, -1, njs, n + na + 1, 1);
        goto fail;
    }
    mem = PyMem_Malloc(sizeof(Link) * (size_t)(n + 1) + sizeof(double) * 2 * (size_t)njs);
    if (mem == NULL) {
        PyErr_NoMemory();
        goto fail;
    }
    Link *L = (Link *)mem;
    double *jpos = (double *)(L + n + 1), *jvel = jpos + njs;
    for (Py_ssize_t i = 0; i <= n; i++)
        if (read_link(seq_get(ls, i), &L[i], 1, "ls", i) < 0) goto fail;
    if (read_joints(js, njs, jpos, jvel, "js") < 0) goto fail;

    *chk_out = wheel_math(K, L, jpos, jvel, spring, tyre_on, fz_b, mxa, mya, dt, q_drive, spin_smooth, tam);
    PyMem_Free(mem);
    return 0;
fail:
    PyMem_Free(mem);
    return -1;
}

/* the WConsts of checked buffers B[W_SPH .. W_RCT] */
static WConsts consts_of(const Py_buffer *B, Py_ssize_t n, Py_ssize_t na)
{
    WConsts K = {n, na, B[W_SPH].shape[1], B[W_SPH].buf, B[W_RE].buf, B[W_FR].buf, B[W_KC].buf, B[W_RK].buf,
                 B[W_RC].buf, B[W_NSPH].buf, B[W_ROW].buf, B[W_DRV].buf, B[W_OUT].buf, B[W_TQ].buf, B[W_RCT].buf};
    return K;
}

/* The 12 constant and output arrays of kernel_arrays.pack_wheels and the Simulator's buffers, in
 * wheel_kernel's order (sph, n_sph, r_e_a, f_r_a, kc, driven, row_a, roll_k, roll_c, out, torques,
 * react: its args[11..22], wheel_step's args[0..11]), checked and acquired into B; *K points into them.
 * -1 with an exception (the caller releases B). */
static int bind_wheel_consts(PyObject *const *a, Py_buffer *B, WConsts *K)
{
    /* sizes from r_e_a (n wheels) and roll_k (na axles) */
    if (get_array(a[2], "r_e_a", K_F64, 0, 1, -1, -1, -1, &B[W_RE]) < 0 ||
        get_array(a[7], "roll_k", K_F64, 0, 1, -1, -1, -1, &B[W_RK]) < 0)
        return -1;
    const Py_ssize_t n = B[W_RE].shape[0], na = B[W_RK].shape[0];
    if (get_array(a[0], "sph", K_F64, 0, 3, n, -1, 4, &B[W_SPH]) < 0 ||
        get_array(a[1], "n_sph", K_I64, 0, 1, n, -1, -1, &B[W_NSPH]) < 0 ||
        get_array(a[3], "f_r_a", K_F64, 0, 1, n, -1, -1, &B[W_FR]) < 0 ||
        get_array(a[4], "kc", K_F64, 0, 2, n, 16, -1, &B[W_KC]) < 0 ||
        get_array(a[5], "driven", K_BOOL, 0, 1, n, -1, -1, &B[W_DRV]) < 0 ||
        get_array(a[6], "row_a", K_I64, 0, 1, n, -1, -1, &B[W_ROW]) < 0 ||
        get_array(a[8], "roll_c", K_F64, 0, 1, na, -1, -1, &B[W_RC]) < 0 ||
        get_array(a[9], "out", K_F64, 1, 2, OUT_ROWS, n, -1, &B[W_OUT]) < 0 ||
        get_array(a[10], "torques", K_F64, 1, 1, n + na, -1, -1, &B[W_TQ]) < 0 ||
        get_array(a[11], "react", K_F64, 1, 2, 3, 3, -1, &B[W_RCT]) < 0)
        return -1;
    *K = consts_of(B, n, na);
    if (index_range(K->n_sph, n, 0, K->m + 1, "n_sph") < 0 || index_range(K->row_a, n, 0, 3, "row_a") < 0)
        return -1;
    return 0;
}

static PyObject *wheel_kernel(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 23) {
        PyErr_Format(PyExc_TypeError, "wheel_kernel takes 23 positional arguments, got %zd", nargs);
        return NULL;
    }
    Py_buffer B[W_NB];
    memset(B, 0, sizeof B);
    PyObject *res = NULL;
    int spring, tyre_on;
    double dt, q_drive, spin_smooth, tam;
    if (arg_bool(args[2], "spring", &spring) < 0 || arg_bool(args[3], "tyre_on", &tyre_on) < 0 ||
        arg_double(args[7], "dt", &dt) < 0 || arg_double(args[8], "q_drive", &q_drive) < 0 ||
        arg_double(args[9], "spin_smooth", &spin_smooth) < 0 || arg_double(args[10], "tan_alpha_max", &tam) < 0)
        return NULL;
    WConsts K;
    if (bind_wheel_consts(args + 11, B, &K) < 0) goto done;
    if (get_array(args[4], "fz_b", K_F64, 0, 1, K.n, -1, -1, &B[W_FZB]) < 0 ||
        get_array(args[5], "mx", K_F64, 0, 1, K.n, -1, -1, &B[W_MX]) < 0 ||
        get_array(args[6], "my", K_F64, 0, 1, K.n, -1, -1, &B[W_MY]) < 0)
        goto done;
    double chk;
    if (wheel_compute(&K, args[0], args[1], spring, tyre_on, B[W_FZB].buf, B[W_MX].buf, B[W_MY].buf, dt, q_drive,
                      spin_smooth, tam, &chk) < 0)
        goto done;
    res = PyFloat_FromDouble(chk);
done:
    release_all(B, W_NB);
    return res;
}

/* ---------------------------------------------------------------------------------------------- */
/* WheelStep: wheel_kernel with its constants bound once, and the PyBullet calls of steps 4-5 made here */

/* the constant arguments of wheel_step (after the 12 arrays of wheel_kernel's args[11..22]) */
enum { WS_SPRING = 12, WS_DT, WS_SMOOTH, WS_TAM, WS_FORCE, WS_TORQUE, WS_BODY, WS_WLINKS, WS_RLINKS, WS_WORLD,
       WS_CLIENT, WS_NARGS };

typedef struct {
    PyObject_HEAD
    WConsts K;
    Py_buffer B[W_NB]; /* held for the object's life (B[W_FZB .. W_MY] unused) */
    int spring;
    double dt, spin_smooth, tam;
    PyObject *apply_force, *apply_torque, *body, *world, *client;
    PyObject *wheel_links, *reaction_links; /* tuples of ints: n, 3 */
    double *scratch;                        /* the contact sums, 3 n */
} WheelStep;

static void WheelStep_dealloc(WheelStep *self)
{
    release_all(self->B, W_NB);
    Py_XDECREF(self->apply_force);
    Py_XDECREF(self->apply_torque);
    Py_XDECREF(self->body);
    Py_XDECREF(self->world);
    Py_XDECREF(self->client);
    Py_XDECREF(self->wheel_links);
    Py_XDECREF(self->reaction_links);
    PyMem_Free(self->scratch);
    PyObject_Free(self);
}

/* an int (a Python int, not a bool-like or float) */
static int arg_int(PyObject *o, const char *name)
{
    if (!PyLong_Check(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be an int, got %.100s", name, Py_TYPE(o)->tp_name);
        return -1;
    }
    return 0;
}

/* a tuple of exactly n ints (a new tuple, from a tuple or list) or NULL with an exception */
static PyObject *int_tuple(PyObject *s, Py_ssize_t n, const char *name)
{
    Py_ssize_t len = seq_size(s, name, -1, -1);
    if (len < 0) return NULL;
    if (len != n) {
        too_short(name, -1, -1, len, n, 1);
        return NULL;
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *o = seq_get(s, k);
        if (!PyLong_Check(o)) {
            PyErr_Format(PyExc_TypeError, "%s[%zd] must be an int, got %.100s", name, k, Py_TYPE(o)->tp_name);
            return NULL;
        }
    }
    return PyTuple_Check(s) ? Py_NewRef(s) : PyList_AsTuple(s);
}

/* n doubles as a new list of floats */
static PyObject *float_list(const double *x, Py_ssize_t n)
{
    PyObject *l = PyList_New(n);
    if (l == NULL) return NULL;
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *f = PyFloat_FromDouble(x[k]);
        if (f == NULL) {
            Py_DECREF(l);
            return NULL;
        }
        PyList_SET_ITEM(l, k, f);
    }
    return l;
}

/* (x[0], ..., x[n-1]) as a new tuple of floats */
static PyObject *float_tuple(const double *x, int n)
{
    PyObject *t = PyTuple_New(n);
    if (t == NULL) return NULL;
    for (int k = 0; k < n; k++) {
        PyObject *f = PyFloat_FromDouble(x[k]);
        if (f == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, k, f);
    }
    return t;
}

/* (x[0], x[1], x[2]) as a new tuple of floats */
static PyObject *tuple3(const double *x) { return float_tuple(x, 3); }

/* fn(body, link, (a, b, c), [(d, e, f),] world, client); 0, or -1 with fn's exception */
static int call_bullet(PyObject *fn, PyObject *body, PyObject *link, const double *v, const double *pt,
                       PyObject *world, PyObject *client)
{
    PyObject *vt = tuple3(v);
    PyObject *pp = (vt != NULL && pt != NULL) ? tuple3(pt) : NULL;
    if (vt == NULL || (pt != NULL && pp == NULL)) {
        Py_XDECREF(vt);
        return -1;
    }
    PyObject *r;
    if (pt != NULL) {
        PyObject *a[6] = {body, link, vt, pp, world, client};
        r = PyObject_Vectorcall(fn, a, 6, NULL);
    }
    else {
        PyObject *a[5] = {body, link, vt, world, client};
        r = PyObject_Vectorcall(fn, a, 5, NULL);
    }
    Py_DECREF(vt);
    Py_XDECREF(pp);
    if (r == NULL) return -1;
    Py_DECREF(r);
    return 0;
}

PyDoc_STRVAR(WheelStep_step_doc,
"step(ls, js, tyre_on, q_drive, fz_b, mx, my) -> (chk, torques, fz, fx, fy)\n\n"
"wheel_kernel on the bound constants (``fz_b``, ``mx``, ``my``: None with the spring contact, else tuples or lists\n"
"of n floats), then, if ``chk`` is finite and ``tyre_on``: apply_force(body, link, (F_x, F_y, F_z), (x, y, 0.0),\n"
"world, client) for every wheel in contact, in wheel order, and apply_torque(body, link, (T_x, T_y, T_z), world,\n"
"client) for the 3 reaction links (Simulator._forces_compiled's calls). Returns the sum of the state values\n"
"read, the torques (n + na floats: a new list) and new lists of F_z, F_x, F_y per wheel. An exception from\n"
"apply_force or apply_torque propagates (the calls after it are not made).");

static PyObject *WheelStep_step(WheelStep *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 7) {
        PyErr_Format(PyExc_TypeError, "step takes 7 positional arguments, got %zd", nargs);
        return NULL;
    }
    const WConsts *K = &self->K;
    const Py_ssize_t n = K->n;
    int tyre_on;
    double q_drive;
    if (arg_bool(args[2], "tyre_on", &tyre_on) < 0 || arg_double(args[3], "q_drive", &q_drive) < 0) return NULL;
    double *fz_b = self->scratch, *mxa = fz_b + n, *mya = mxa + n;
    static const char *const cnames[3] = {"fz_b", "mx", "my"};
    for (int k = 0; k < 3; k++) {
        PyObject *o = args[4 + k];
        if (self->spring) {
            if (o != Py_None) {
                PyErr_Format(PyExc_TypeError, "%s must be None with the spring contact, got %.100s", cnames[k],
                             Py_TYPE(o)->tp_name);
                return NULL;
            }
        }
        else if (read_vec(o, n, fz_b + k * n, cnames[k], -1, -1) < 0)
            return NULL;
    }
    double chk;
    if (wheel_compute(K, args[0], args[1], self->spring, tyre_on, fz_b, mxa, mya, self->dt, q_drive,
                      self->spin_smooth, self->tam, &chk) < 0)
        return NULL;
    const double *out = K->out;
    PyObject *tq = float_list(K->torques, n + K->na);
    PyObject *fz = tq ? float_list(out + OUT_FZ * n, n) : NULL;
    PyObject *fx = fz ? float_list(out + OUT_FX * n, n) : NULL;
    PyObject *fy = fx ? float_list(out + OUT_FY * n, n) : NULL;
    if (fy == NULL) goto fail;
    if (tyre_on && isfinite(chk)) {
        for (Py_ssize_t i = 0; i < n; i++) {
            if (out[OUT_APPLY * n + i] == 0.0) continue;
            const double v[3] = {out[OUT_FX_W * n + i], out[OUT_FY_W * n + i], out[OUT_FZ_W * n + i]};
            const double pt[3] = {out[OUT_CX * n + i], out[OUT_CY * n + i], 0.0};
            if (call_bullet(self->apply_force, self->body, PyTuple_GET_ITEM(self->wheel_links, i), v, pt, self->world,
                            self->client) < 0)
                goto fail;
        }
        for (int r = 0; r < 3; r++) {
            double t3[3] = {K->react[3 * r], K->react[3 * r + 1], K->react[3 * r + 2]};
            if (call_bullet(self->apply_torque, self->body, PyTuple_GET_ITEM(self->reaction_links, r), t3, NULL,
                            self->world, self->client) < 0)
                goto fail;
        }
    }
    PyObject *c = PyFloat_FromDouble(chk);
    if (c == NULL) goto fail;
    PyObject *res = PyTuple_New(5);
    if (res == NULL) {
        Py_DECREF(c);
        goto fail;
    }
    PyTuple_SET_ITEM(res, 0, c);
    PyTuple_SET_ITEM(res, 1, tq);
    PyTuple_SET_ITEM(res, 2, fz);
    PyTuple_SET_ITEM(res, 3, fx);
    PyTuple_SET_ITEM(res, 4, fy);
    return res;
fail:
    Py_XDECREF(tq);
    Py_XDECREF(fz);
    Py_XDECREF(fx);
    Py_XDECREF(fy);
    return NULL;
}

static PyMethodDef WheelStep_methods[] = {
    {"step", (PyCFunction)(void (*)(void))WheelStep_step, METH_FASTCALL, WheelStep_step_doc},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject WheelStepType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "testbed.sim._kernels.WheelStep",
    .tp_basicsize = sizeof(WheelStep),
    .tp_dealloc = (destructor)WheelStep_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "wheel_kernel with its constants bound (made by wheel_step); its step() also makes the PyBullet calls.",
    .tp_methods = WheelStep_methods,
};

PyDoc_STRVAR(wheel_step_doc,
"wheel_step(sph, n_sph, r_e_a, f_r_a, kc, driven, row_a, roll_k, roll_c, out, torques, react, spring, dt,\n"
"           spin_smooth, tan_alpha_max, apply_force, apply_torque, body, wheel_links, reaction_links,\n"
"           world_frame, client) -> WheelStep\n\n"
"wheel_kernel's constant arguments (the same checks; the arrays are held, not copied: ``out``, ``torques``,\n"
"``react`` are written by every step()), with the PyBullet functions ``apply_force`` (applyExternalForce) and\n"
"``apply_torque`` (applyExternalTorque, both callables) and their int arguments: ``body``, ``wheel_links`` (n ints),\n"
"``reaction_links`` (3 ints, by reaction row), ``world_frame``, ``client``.");

static PyObject *wheel_step(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != WS_NARGS) {
        PyErr_Format(PyExc_TypeError, "wheel_step takes %d positional arguments, got %zd", (int)WS_NARGS, nargs);
        return NULL;
    }
    int spring;
    double dt, spin_smooth, tam;
    if (arg_bool(args[WS_SPRING], "spring", &spring) < 0 || arg_double(args[WS_DT], "dt", &dt) < 0 ||
        arg_double(args[WS_SMOOTH], "spin_smooth", &spin_smooth) < 0 ||
        arg_double(args[WS_TAM], "tan_alpha_max", &tam) < 0)
        return NULL;
    if (!PyCallable_Check(args[WS_FORCE]) || !PyCallable_Check(args[WS_TORQUE])) {
        PyErr_Format(PyExc_TypeError, "%s must be callable", PyCallable_Check(args[WS_FORCE]) ? "apply_torque" : "apply_force");
        return NULL;
    }
    if (arg_int(args[WS_BODY], "body") < 0 || arg_int(args[WS_WORLD], "world_frame") < 0 ||
        arg_int(args[WS_CLIENT], "client") < 0)
        return NULL;
    WheelStep *self = PyObject_New(WheelStep, &WheelStepType);
    if (self == NULL) return NULL;
    memset(self->B, 0, sizeof self->B);
    self->apply_force = self->apply_torque = self->body = self->world = self->client = NULL;
    self->wheel_links = self->reaction_links = NULL;
    self->scratch = NULL;
    /* args[0..11] = wheel_kernel's args[11..22] */
    if (bind_wheel_consts(args, self->B, &self->K) < 0) goto fail;
    const Py_ssize_t n = self->K.n;
    self->wheel_links = int_tuple(args[WS_WLINKS], n, "wheel_links");
    if (self->wheel_links == NULL) goto fail;
    self->reaction_links = int_tuple(args[WS_RLINKS], 3, "reaction_links");
    if (self->reaction_links == NULL) goto fail;
    self->scratch = PyMem_Malloc(sizeof(double) * (size_t)(3 * (n > 0 ? n : 1)));
    if (self->scratch == NULL) {
        PyErr_NoMemory();
        goto fail;
    }
    self->spring = spring;
    self->dt = dt;
    self->spin_smooth = spin_smooth;
    self->tam = tam;
    self->apply_force = Py_NewRef(args[WS_FORCE]);
    self->apply_torque = Py_NewRef(args[WS_TORQUE]);
    self->body = Py_NewRef(args[WS_BODY]);
    self->world = Py_NewRef(args[WS_WORLD]);
    self->client = Py_NewRef(args[WS_CLIENT]);
    return (PyObject *)self;
fail:
    Py_DECREF(self);
    return NULL;
}

/* ---------------------------------------------------------------------------------------------- */
/* snapshot_kernel */

/* state._rows3 flattened: R (body -> world) of the quaternion (x, y, z, w), row by row */
static void rows3(const double *q, double *R)
{
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    R[0] = 1 - 2 * (y * y + z * z);
    R[1] = 2 * (x * y - w * z);
    R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z);
    R[4] = 1 - 2 * (x * x + z * z);
    R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y);
    R[7] = 2 * (y * z + w * x);
    R[8] = 1 - 2 * (x * x + y * y);
}

static void mv(const double *R, const double *v, double *o) /* R v */
{
    o[0] = R[0] * v[0] + R[1] * v[1] + R[2] * v[2];
    o[1] = R[3] * v[0] + R[4] * v[1] + R[5] * v[2];
    o[2] = R[6] * v[0] + R[7] * v[1] + R[8] * v[2];
}

static void mtv(const double *R, const double *v, double *o) /* R^T v */
{
    o[0] = R[0] * v[0] + R[3] * v[1] + R[6] * v[2];
    o[1] = R[1] * v[0] + R[4] * v[1] + R[7] * v[2];
    o[2] = R[2] * v[0] + R[5] * v[1] + R[8] * v[2];
}

static void add_cross(const double *u, const double *w, const double *r, double *o) /* u + w x r */
{
    o[0] = u[0] + (w[1] * r[2] - w[2] * r[1]);
    o[1] = u[1] + (w[2] * r[0] - w[0] * r[2]);
    o[2] = u[2] + (w[0] * r[1] - w[1] * r[0]);
}

static void euler_zyx(const double *q, double *o) /* state.euler_zyx: roll, pitch, yaw */
{
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    o[0] = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
    double s = 2 * (w * y - z * x);
    s = s < 1.0 ? s : 1.0;  /* Python's min(1.0, s) */
    s = s > -1.0 ? s : -1.0; /* max(-1.0, ...) */
    o[1] = asin(s);
    o[2] = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

/* testbed.vehicle.truth.tip_margin_m with the lines (left A, left B, right A, right B) as (x, y)
 * pairs: margin and side code (1 left, 2 right, 0 none; -1 for coincident points) */
static void tip_margin(double gx, double gy, const double lines[4][2], double *margin, double *side)
{
    double best = INFINITY, sd = 0.0;
    for (int k = 0; k < 2; k++) {
        const double *a = lines[2 * k], *b = lines[2 * k + 1];
        const double dx = b[0] - a[0], dy = b[1] - a[1];
        const double n = py_hypot(dx, dy);
        if (!(n > 0)) {
            *margin = NAN;
            *side = -1.0;
            return;
        }
        const double cross = (dx * (gy - a[1]) - dy * (gx - a[0])) / n;
        const double m = k == 1 ? cross : -cross;
        if (m < best) {
            best = m;
            sd = (double)(k + 1);
        }
    }
    *margin = best;
    *side = sd;
}

/* state.tip_margins's mean: the mean contact point of one row of wheels */
static void mean_xy(const double *contact, const int64_t *slots, const int64_t *n_slots, Py_ssize_t width,
                    int row, double *o)
{
    double sx = 0.0, sy = 0.0;
    const int64_t n = n_slots[row];
    for (int64_t k = 0; k < n; k++) {
        const int64_t s = slots[row * width + k];
        sx += contact[2 * s];
        sy += contact[2 * s + 1];
    }
    o[0] = sx / (double)n;
    o[1] = sy / (double)n;
}

PyDoc_STRVAR(snapshot_kernel_doc,
"snapshot_kernel(pb, qb, vb, wb, tl, prev, has_prev, js, ws, fz, fx, fy, n_buf, dt, kingpin_load_n, points,\n"
"                tractor_weight_n, outer_off, tip_slots, tip_n, llt_slots, n_axles, steer_l_row,\n"
"                steer_r_row) -> (buf, sc)\n\n"
"testbed.sim.state.snapshot in one call: the\n"
"buffer of every array field of a SimState in state.state_slices order (n_buf = 4 nw + 56 + 2 n_axles)\n"
"and the scalar fields by SC_* (both new float64 arrays). ``tl``/``prev`` the trailer's link state now\n"
"and before the last step (``prev`` read only if ``has_prev``), ``js`` the joint states of\n"
"SimModel.state_joints, ``ws`` the wheels' link states, ``fz``, ``fx``, ``fy`` (nw,), ``points`` (6, 3),\n"
"``outer_off`` (nw,), ``tip_slots`` (6, k) int64, ``tip_n`` (6,) int64 in [1, k], ``llt_slots`` (4, 2)\n"
"int64 (kernel_arrays.pack_snapshot).");

enum { S_FZ, S_FX, S_FY, S_PTS, S_OFF, S_TIPS, S_TIPN, S_LLT, S_BUF, S_SC, S_NB };

static PyObject *snapshot_kernel(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 24) {
        PyErr_Format(PyExc_TypeError, "snapshot_kernel takes 24 positional arguments, got %zd", nargs);
        return NULL;
    }
    Py_buffer B[S_NB];
    memset(B, 0, sizeof B);
    PyObject *res = NULL, *buf_o = NULL, *sc_o = NULL;
    double *mem = NULL;
    int has_prev;
    double dt, kingpin_load_n, tractor_weight_n;
    Py_ssize_t n_buf, n_axles, steer_l_row, steer_r_row;
    if (arg_bool(args[6], "has_prev", &has_prev) < 0 || arg_double(args[13], "dt", &dt) < 0 ||
        arg_double(args[14], "kingpin_load_n", &kingpin_load_n) < 0 ||
        arg_double(args[16], "tractor_weight_n", &tractor_weight_n) < 0 ||
        arg_index(args[21], "n_axles", 0, PY_SSIZE_T_MAX / 4, &n_axles) < 0)
        return NULL;
    if (get_array(args[9], "fz", K_F64, 0, 1, -1, -1, -1, &B[S_FZ]) < 0) goto done;
    const Py_ssize_t nw = B[S_FZ].shape[0];
    if (nw < 2) { /* the finite check sums two spin rates */
        PyErr_Format(PyExc_ValueError, "fz must have at least 2 wheels, got %zd", nw);
        goto done;
    }
    if (get_array(args[10], "fx", K_F64, 0, 1, nw, -1, -1, &B[S_FX]) < 0 ||
        get_array(args[11], "fy", K_F64, 0, 1, nw, -1, -1, &B[S_FY]) < 0 ||
        get_array(args[15], "points", K_F64, 0, 2, 6, 3, -1, &B[S_PTS]) < 0 ||
        get_array(args[17], "outer_off", K_F64, 0, 1, nw, -1, -1, &B[S_OFF]) < 0 ||
        get_array(args[18], "tip_slots", K_I64, 0, 2, 6, -1, -1, &B[S_TIPS]) < 0 ||
        get_array(args[19], "tip_n", K_I64, 0, 1, 6, -1, -1, &B[S_TIPN]) < 0 ||
        get_array(args[20], "llt_slots", K_I64, 0, 2, 4, 2, -1, &B[S_LLT]) < 0)
        goto done;
    const Py_ssize_t want_buf = 4 * nw + 56 + 2 * n_axles, tw = B[S_TIPS].shape[1];
    if (arg_index(args[12], "n_buf", want_buf, want_buf + 1, &n_buf) < 0) goto done;
    const double *fz = B[S_FZ].buf, *fxa = B[S_FX].buf, *fya = B[S_FY].buf, *pts = B[S_PTS].buf;
    const double *outer_off = B[S_OFF].buf;
    const int64_t *tip_slots = B[S_TIPS].buf, *tip_n = B[S_TIPN].buf, *llt = B[S_LLT].buf;
    if (index_range(tip_n, 6, 1, tw + 1, "tip_n") < 0) goto done;
    for (int r = 0; r < 6; r++)
        if (index_range(tip_slots + r * tw, tip_n[r], 0, nw, "tip_slots row") < 0) goto done;
    if (index_range(llt, 8, 0, nw, "llt_slots (flat)") < 0) goto done;
    /* the PyBullet tuples, read once */
    double pb[3], qb[4], vb[3], wb[3];
    if (read_vec(args[0], 3, pb, "pb", -1, -1) < 0 || read_vec(args[1], 4, qb, "qb", -1, -1) < 0 ||
        read_vec(args[2], 3, vb, "vb", -1, -1) < 0 || read_vec(args[3], 3, wb, "wb", -1, -1) < 0)
        goto done;
    Link tl, prev;
    if (read_link(args[4], &tl, 1, "tl", -1) < 0) goto done;
    if (has_prev && read_link(args[5], &prev, 1, "prev", -1) < 0) goto done;
    PyObject *js = args[7], *ws = args[8];
    Py_ssize_t njs = seq_size(js, "js", -1, -1), nws = seq_size(ws, "ws", -1, -1);
    if (njs < 0 || nws < 0) goto done;
    if (njs < nw + n_axles + 1) {
        too_short("js", -1, -1, njs, nw + n_axles + 1, 0);
        goto done;
    }
    if (nws != nw) {
        too_short("ws", -1, -1, nws, nw, 1);
        goto done;
    }
    if (arg_index(args[22], "steer_l_row", 0, njs, &steer_l_row) < 0 ||
        arg_index(args[23], "steer_r_row", 0, njs, &steer_r_row) < 0)
        goto done;
    mem = PyMem_Malloc(sizeof(double) * (size_t)(2 * njs + 2 * nw) + sizeof(Link) * (size_t)nw);
    if (mem == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *jpos = mem, *jvel = jpos + njs, *contact = jvel + njs;
    Link *W = (Link *)(contact + 2 * nw);
    if (read_joints(js, njs, jpos, jvel, "js") < 0) goto done;
    for (Py_ssize_t k = 0; k < nw; k++)
        if (read_link(seq_get(ws, k), &W[k], 0, "ws", k) < 0) goto done;
    /* the results */
    buf_o = PyObject_CallFunction(np_empty, "n", n_buf);
    sc_o = buf_o ? PyObject_CallFunction(np_empty, "n", (Py_ssize_t)SC_N) : NULL;
    if (sc_o == NULL) goto done;
    if (get_array(buf_o, "buf", K_F64, 1, 1, n_buf, -1, -1, &B[S_BUF]) < 0 ||
        get_array(sc_o, "sc", K_F64, 1, 1, SC_N, -1, -1, &B[S_SC]) < 0)
        goto done;
    double *buf = B[S_BUF].buf, *sc = B[S_SC].buf;

    /* the computation (testbed.sim.state.snapshot, line by line) */
    double R_tr[9], R_tl[9], r_cg[3], v_cg[3], r_fa[3], r_imu[3], p_imu[3], v_imu[3], a_tl[3], a_imu[3];
    rows3(qb, R_tr);
    rows3(tl.q, R_tl);
    mv(R_tr, pts + 0, r_cg);
    v_cg[0] = vb[0] + (wb[1] * r_cg[2] - wb[2] * r_cg[1]);
    v_cg[1] = vb[1] + (wb[2] * r_cg[0] - wb[0] * r_cg[2]);
    v_cg[2] = vb[2] + (wb[0] * r_cg[1] - wb[1] * r_cg[0]);
    const double speed = v_cg[0] * R_tr[0] + v_cg[1] * R_tr[3] + v_cg[2] * R_tr[6];
    mv(R_tr, pts + 3, r_fa);
    /* state._trailer_imu */
    mv(R_tl, pts + 6, r_imu);
    for (int k = 0; k < 3; k++) p_imu[k] = tl.p[k] + r_imu[k];
    add_cross(tl.v, tl.w, r_imu, v_imu);
    if (has_prev) {
        double R_pv[9], r_pv[3], v_imu_prev[3];
        for (int k = 0; k < 3; k++) a_tl[k] = (tl.v[k] - prev.v[k]) / dt;
        rows3(prev.q, R_pv);
        mv(R_pv, pts + 6, r_pv);
        add_cross(prev.v, prev.w, r_pv, v_imu_prev);
        for (int k = 0; k < 3; k++) a_imu[k] = (v_imu[k] - v_imu_prev[k]) / dt;
    }
    else {
        for (int k = 0; k < 3; k++) a_tl[k] = a_imu[k] = 0.0;
    }
    double ea[3], eb[3];
    euler_zyx(qb, ea);
    euler_zyx(tl.q, eb);
    const double ch = c_cos(eb[2]), sh = c_sin(eb[2]);
    const double ax = a_tl[0], ay = a_tl[1];
    for (int u = 0; u < 2; u++) { /* state._llt_ab */
        const double r = fz[llt[4 * u + 0]] + fz[llt[4 * u + 1]];
        const double lft = fz[llt[4 * u + 2]] + fz[llt[4 * u + 3]];
        const double tot = r + lft;
        sc[SC_LLT_A + u] = tot > 0 ? (r - lft) / tot : NAN;
    }
    /* the buffer, in state.state_slices order */
    Py_ssize_t i = 0;
    for (Py_ssize_t k = 0; k < nw; k++) buf[i++] = fz[k];
    for (Py_ssize_t k = 0; k < nw; k++) buf[i++] = fxa[k];
    for (Py_ssize_t k = 0; k < nw; k++) buf[i++] = fya[k];
    for (int k = 0; k < 3; k++) buf[i++] = pb[k];
    for (int k = 0; k < 4; k++) buf[i++] = qb[k];
    for (int k = 0; k < 3; k++) buf[i++] = vb[k];
    for (int k = 0; k < 3; k++) buf[i++] = wb[k];
    for (int k = 0; k < 3; k++) buf[i++] = tl.p[k];
    for (int k = 0; k < 4; k++) buf[i++] = tl.q[k];
    for (int k = 0; k < 3; k++) buf[i++] = tl.v[k];
    for (int k = 0; k < 3; k++) buf[i++] = tl.w[k];
    for (Py_ssize_t k = 0; k < nw; k++) buf[i++] = jvel[k];
    for (int k = 0; k < 3; k++) buf[i++] = a_tl[k];
    mtv(R_tr, wb, buf + i);
    i += 3;
    mtv(R_tl, tl.w, buf + i);
    i += 3;
    for (int k = 0; k < 9; k++) buf[i++] = R_tl[k];
    for (int k = 0; k < 3; k++) buf[i++] = p_imu[k];
    for (int k = 0; k < 3; k++) buf[i++] = v_imu[k];
    for (int k = 0; k < 3; k++) buf[i++] = a_imu[k];
    buf[i] = pb[0] + r_fa[0];
    buf[i + 1] = pb[1] + r_fa[1];
    buf[i + 2] = 0.0;
    i += 3;
    for (Py_ssize_t a = 0; a < n_axles; a++) buf[i++] = jpos[nw + a];
    for (Py_ssize_t a = 0; a < n_axles; a++) buf[i++] = jvel[nw + a];
    /* state.tip_margins */
    for (Py_ssize_t k = 0; k < nw; k++) {
        const double px = W[k].p[0], py = W[k].p[1];
        const double qx = W[k].q[0], qy = W[k].q[1], qz = W[k].q[2], qw = W[k].q[3];
        const double off = outer_off[k];
        contact[2 * k] = px + off * 2.0 * (qx * qy - qw * qz);
        contact[2 * k + 1] = py + off * (1.0 - 2.0 * (qx * qx + qz * qz));
    }
    double d[3], lines[4][2], m_tl, s_tl, m_tr, s_tr;
    mean_xy(contact, tip_slots, tip_n, tw, 0, lines[0]);
    mv(R_tr, pts + 12, d); /* fifth wheel, left edge */
    lines[1][0] = pb[0] + d[0];
    lines[1][1] = pb[1] + d[1];
    mean_xy(contact, tip_slots, tip_n, tw, 1, lines[2]);
    mv(R_tr, pts + 15, d); /* right edge */
    lines[3][0] = pb[0] + d[0];
    lines[3][1] = pb[1] + d[1];
    tip_margin(tl.p[0], tl.p[1], (const double(*)[2])lines, &m_tl, &s_tl);
    const double fk = kingpin_load_n > 0.0 ? kingpin_load_n : 0.0;
    const double wt = tractor_weight_n;
    mv(R_tr, pts + 9, d); /* fifth wheel, centre */
    const double kp0 = pb[0] + d[0], kp1 = pb[1] + d[1];
    const double gx = (wt * pb[0] + fk * kp0) / (wt + fk), gy = (wt * pb[1] + fk * kp1) / (wt + fk);
    mean_xy(contact, tip_slots, tip_n, tw, 2, lines[0]);
    mean_xy(contact, tip_slots, tip_n, tw, 4, lines[1]);
    mean_xy(contact, tip_slots, tip_n, tw, 3, lines[2]);
    mean_xy(contact, tip_slots, tip_n, tw, 5, lines[3]);
    tip_margin(gx, gy, (const double(*)[2])lines, &m_tr, &s_tr);
    sc[SC_ROLL_A] = ea[0];
    sc[SC_PITCH_A] = ea[1];
    sc[SC_YAW_A] = ea[2];
    sc[SC_ROLL_B] = eb[0];
    sc[SC_PITCH_B] = eb[1];
    sc[SC_YAW_B] = eb[2];
    sc[SC_ARTICULATION] = py_mod(ea[2] - eb[2] + Py_MATH_PI, 2.0 * Py_MATH_PI) - Py_MATH_PI;
    sc[SC_SPEED] = speed;
    sc[SC_AX_TRAILER] = ax * ch + ay * sh;
    sc[SC_AY_TRAILER] = -ax * sh + ay * ch;
    sc[SC_STEER_L] = jpos[steer_l_row];
    sc[SC_STEER_R] = jpos[steer_r_row];
    sc[SC_FIFTH_WHEEL] = jpos[nw + n_axles];
    sc[SC_TIP_TRAILER] = m_tl;
    sc[SC_TIP_SIDE_TRAILER] = s_tl;
    sc[SC_TIP_TRACTOR] = m_tr;
    sc[SC_TIP_SIDE_TRACTOR] = s_tr;
    /* the sum of the two bodies' states (non-finite if any value is), as Simulator.state checked it */
    double chk = 0.0;
    for (Py_ssize_t k = 3 * nw; k < 3 * nw + 28; k++) chk += buf[k];
    sc[SC_CHK] = chk;
    res = PyTuple_Pack(2, buf_o, sc_o);
done:
    PyMem_Free(mem);
    release_all(B, S_NB);
    Py_XDECREF(buf_o);
    Py_XDECREF(sc_o);
    return res;
}

/* ---------------------------------------------------------------------------------------------- */

PyDoc_STRVAR(py_hypot_doc,
"py_hypot(x, y) -> float\n\n"
"The kernels' hypot: CPython 3.11's math.hypot algorithm for two arguments (exported for its test).");

static PyObject *py_hypot_py(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    double x, y;
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "py_hypot takes 2 positional arguments, got %zd", nargs);
        return NULL;
    }
    if (arg_double(args[0], "x", &x) < 0 || arg_double(args[1], "y", &y) < 0) return NULL;
    return PyFloat_FromDouble(py_hypot(x, y));
}

/* ---------------------------------------------------------------------------------------------- */
/* Stepper, bind_bullet and the plugin's entry points (a second source file of this translation unit) */
#include "_advance.c"
#include "_rollover.c"

static PyMethodDef methods[] = {
    {"bind_bullet", (PyCFunction)(void (*)(void))bind_bullet, METH_FASTCALL, bind_bullet_doc},
    {"plugin_client", (PyCFunction)(void (*)(void))plugin_client, METH_FASTCALL, plugin_client_doc},
    {"plugin_token", (PyCFunction)(void (*)(void))plugin_token, METH_FASTCALL, plugin_token_doc},
    {"plugin_count", (PyCFunction)(void (*)(void))plugin_count, METH_FASTCALL, plugin_count_doc},
    {"stepper", (PyCFunction)(void (*)(void))stepper_new, METH_FASTCALL, stepper_doc},
    {"rollover_kernel", (PyCFunction)(void (*)(void))rollover_kernel, METH_FASTCALL, rollover_kernel_doc},
    {"wheel_kernel", (PyCFunction)(void (*)(void))wheel_kernel, METH_FASTCALL, wheel_kernel_doc},
    {"wheel_step", (PyCFunction)(void (*)(void))wheel_step, METH_FASTCALL, wheel_step_doc},
    {"snapshot_kernel", (PyCFunction)(void (*)(void))snapshot_kernel, METH_FASTCALL, snapshot_kernel_doc},
    {"py_hypot", (PyCFunction)(void (*)(void))py_hypot_py, METH_FASTCALL, py_hypot_doc},
    {NULL, NULL, 0, NULL},
};

PyDoc_STRVAR(module_doc,
"The simulator's per-step kernels in C: ``wheel_kernel`` (steps 2-6 of ``Simulator.step`` for every\n"
"wheel; ``wheel_step`` binds its constants and the PyBullet calls of steps 4-5 into a ``WheelStep``) and ``snapshot_kernel`` (``testbed.sim.state.snapshot``), on the constant arrays of\n"
"``testbed.sim.kernel_arrays``.\n"
"\n"
"Why C: measured against the numba build it replaced, ~130 MiB and 0.7-8 s of start-up less, and PyBullet's result\n"
"tuples read directly instead of unboxed (wheel_kernel ~4 us a call instead of ~20 us). Built by\n"
"``pip install`` from ``testbed/sim/_kernels.c`` (``setup.py``; ``-O2 -ffp-contract=off\n"
"-fno-fast-math``: no FMA contraction). The results are bit for bit those of the scalar Python\n"
"(``testbed.sim.kernel``, ``testbed.sim.state``): the same operations in the same order, libm's\n"
"functions as CPython's ``math`` calls them, CPython's hypot algorithm and float ``%``; pinned by\n"
"``tests/sim/test_ckernels.py`` and ``tests/sim/test_reference_run.py``. Every argument is checked\n"
"first: a bad call raises TypeError or ValueError.");

static struct PyModuleDef moddef = {
    PyModuleDef_HEAD_INIT, "testbed.sim._kernels", module_doc, -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernels(void)
{
    PyObject *np = PyImport_ImportModule("numpy");
    if (np == NULL) return NULL;
    np_empty = PyObject_GetAttrString(np, "empty");
    Py_DECREF(np);
    if (np_empty == NULL) return NULL;
    if (PyType_Ready(&WheelStepType) < 0) return NULL;
    if (PyType_Ready(&StepperType) < 0) return NULL;
    PyObject *m = PyModule_Create(&moddef);
    if (m == NULL) return NULL;
    if (PyModule_AddObjectRef(m, "WheelStep", (PyObject *)&WheelStepType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    /* the layout and the constant the Simulator checks against its Python side (kernel_arrays, kernel) */
    PyObject *slip = PyFloat_FromDouble(SLIP_V_MIN_MPS);
    if (slip == NULL || PyModule_AddIntConstant(m, "OUT_ROWS", OUT_ROWS) < 0 ||
        PyModule_AddIntConstant(m, "SC_N", SC_N) < 0 || PyModule_AddIntConstant(m, "ADV_NONFINITE", ADV_NONFINITE) < 0 ||
        PyModule_AddIntConstant(m, "ADV_CONTACT", ADV_CONTACT) < 0 || PyModule_AddIntConstant(m, "ADV_BULLET", ADV_BULLET) < 0 ||
        PyModule_AddObjectRef(m, "SLIP_V_MIN_MPS", slip) < 0) {
        Py_XDECREF(slip);
        Py_DECREF(m);
        return NULL;
    }
    Py_DECREF(slip);
    return m;
}
