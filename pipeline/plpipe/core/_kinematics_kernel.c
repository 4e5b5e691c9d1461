/*
 * Compiled planar serial-chain kinematics of plpipe (paper Section II-A, Eq. 1-5), one pass per sample.
 *
 * For a chain of k revolute joints and every sample, with s_1 = theta_1 and s_j = s_(j-1) + theta_j:
 *
 *     a_j = s_j + base_angle                          (absolute link angles; phi = a_k)
 *     dx/dtheta_j = sum_{m>=j} -l_m sin a_m          dy/dtheta_j = sum_{m>=j} l_m cos a_m   (Eq. 1-2)
 *     x = x_0 + dy/dtheta_1                           y = y_0 - dx/dtheta_1
 *     Sigma = J diag(r_j^2) J^T                       (Eq. 3-5)
 *
 * The numpy code in plpipe/core/kinematics.py is the specification: this file does the same
 * floating-point operations in the same order, so its results are the same bits. That needs
 * the build flags of setup.py (-ffp-contract=off: no fused multiply-add; no -ffast-math: no
 * reassociation) and the C library's sine and cosine, which numpy calls too. glibc's sincos
 * gives the same bits as its sin and cos and shares their argument reduction. Where numpy
 * works column by column over a tile of samples, this file walks the joints of one sample
 * at a time, with no temporaries in memory. Inputs are joint-major (k, n): each joint's
 * angles one contiguous column, as plpipe's Parquet columns and kinematics.py hold them.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>

/* sin and cos of one angle; glibc's sincos computes both with one argument reduction and the same bits. */
static inline void sine_cosine(double angle, double *sine, double *cosine) {
#if defined(__GLIBC__)
    sincos(angle, sine, cosine);
#else
    *sine = sin(angle);
    *cosine = cos(angle);
#endif
}

#define BLOCK_SAMPLES 256 /* samples per block: its 2 k work rows stay in the L1 cache */

typedef struct {
    Py_ssize_t n, k; /* samples, joints */
    const double *theta, *lengths; /* theta (k, n) joint-major [rad], l_j (k) [m] */
    double base_angle; /* [rad] */
} Chain;

/*
 * The Jacobian of samples start ... start + count - 1 into the rows dx and dy, row j of each
 * `pitch` doubles after row j - 1, and their posture angles into phi. As
 * kinematics._fill_jacobian_rows, joint row by joint row: the running sum of the joint angles
 * (the first one copied, not added to zero, which would turn -0.0 into 0.0), then the base
 * angle, l_m cos a_m and -l_m sin a_m per link, then the sums from the last link back. Each
 * step is a loop over the block's samples, so all but the sines and cosines are vectorised.
 */
static void block_jacobian(const Chain *c, Py_ssize_t start, Py_ssize_t count, double *dx, double *dy, Py_ssize_t pitch, double *phi) {
    const Py_ssize_t k = c->k;
    const double *theta = c->theta + start;
    for (Py_ssize_t i = 0; i < count; i++) dx[i] = theta[i]; /* s_1 = theta_1 (dx holds the angles until the sines) */
    for (Py_ssize_t j = 1; j < k; j++)
        for (Py_ssize_t i = 0; i < count; i++) dx[j * pitch + i] = dx[(j - 1) * pitch + i] + theta[j * c->n + i]; /* s_j */
    for (Py_ssize_t j = 0; j < k; j++)
        for (Py_ssize_t i = 0; i < count; i++) dx[j * pitch + i] += c->base_angle; /* a_j = s_j + base_angle */
    for (Py_ssize_t i = 0; i < count; i++) phi[i] = dx[(k - 1) * pitch + i]; /* phi = a_k */
    for (Py_ssize_t j = 0; j < k; j++) {
        const double length = c->lengths[j];
        double *sine = dx + j * pitch, *cosine = dy + j * pitch;
        for (Py_ssize_t i = 0; i < count; i++) sine_cosine(sine[i], sine + i, cosine + i);
        for (Py_ssize_t i = 0; i < count; i++) {
            cosine[i] *= length; /* l_j cos a_j */
            sine[i] *= -length; /* -l_j sin a_j */
        }
    }
    for (Py_ssize_t j = k - 2; j >= 0; j--)
        for (Py_ssize_t i = 0; i < count; i++) {
            dx[j * pitch + i] = dx[(j + 1) * pitch + i] + dx[j * pitch + i]; /* dx/dtheta_j = -sum_{m>=j} l_m sin a_m */
            dy[j * pitch + i] = dy[(j + 1) * pitch + i] + dy[j * pitch + i]; /* dy/dtheta_j = sum_{m>=j} l_m cos a_m */
        }
}

/*
 * entry = sum_j r_j^2 u_j v_j over the rows u and v (k rows of count samples, `pitch` apart), as
 * kinematics._fill_covariance_rows adds it: r_1^2 factored out, each later term scaled by
 * scale_j = (r_j / r_1)^2 unless that is exactly 1, then times r_1^2.
 */
static void weighted_sum(const double *u, const double *v, Py_ssize_t pitch, Py_ssize_t count, const double *scale, Py_ssize_t k,
                         double first_r2, double *entry) {
    for (Py_ssize_t i = 0; i < count; i++) entry[i] = u[i] * v[i];
    for (Py_ssize_t j = 1; j < k; j++) {
        const double *uj = u + j * pitch, *vj = v + j * pitch;
        if (scale[j] != 1.0)
            for (Py_ssize_t i = 0; i < count; i++) entry[i] += (uj[i] * vj[i]) * scale[j];
        else
            for (Py_ssize_t i = 0; i < count; i++) entry[i] += uj[i] * vj[i];
    }
    for (Py_ssize_t i = 0; i < count; i++) entry[i] *= first_r2;
}

/* The Jacobian joint-major into rows (2, k, n): rows[0, j] = dx/dtheta_j, rows[1, j] = dy/dtheta_j; phi (n). */
static void fill_jacobian(const Chain *c, double *rows, double *phi) {
    for (Py_ssize_t start = 0; start < c->n; start += BLOCK_SAMPLES) {
        const Py_ssize_t count = c->n - start < BLOCK_SAMPLES ? c->n - start : BLOCK_SAMPLES;
        block_jacobian(c, start, count, rows + start, rows + c->k * c->n + start, c->n, phi + start);
    }
}

/* The six output columns of fill_pose_and_covariance, n samples each. */
typedef struct {
    double *x, *y, *phi, *sxx, *sxy, *syy; /* [m], [m], [rad], [m^2] x 3 */
} Pose;

/*
 * Pose and covariance into the columns of out. A block's Jacobian lives only in work
 * (2, k, BLOCK_SAMPLES). base is (x_0, y_0) [m]; scale and first_r2 as weighted_sum.
 */
static void fill_pose_and_covariance(const Chain *c, const double *base, const double *scale, double first_r2, double *work, const Pose *out) {
    const Py_ssize_t k = c->k, pitch = BLOCK_SAMPLES;
    double *dx = work, *dy = work + k * pitch;
    for (Py_ssize_t start = 0; start < c->n; start += BLOCK_SAMPLES) {
        const Py_ssize_t count = c->n - start < BLOCK_SAMPLES ? c->n - start : BLOCK_SAMPLES;
        double *x = out->x + start, *y = out->y + start;
        block_jacobian(c, start, count, dx, dy, pitch, out->phi + start);
        for (Py_ssize_t i = 0; i < count; i++) {
            x[i] = base[0] + dy[i]; /* x = x_0 + sum_j l_j cos a_j */
            y[i] = base[1] - dx[i]; /* y = y_0 + sum_j l_j sin a_j */
        }
        weighted_sum(dx, dx, pitch, count, scale, k, first_r2, out->sxx + start);
        weighted_sum(dx, dy, pitch, count, scale, k, first_r2, out->sxy + start);
        weighted_sum(dy, dy, pitch, count, scale, k, first_r2, out->syy + start);
    }
}

static int check_size(const Py_buffer *buffer, Py_ssize_t items, const char *name) {
    if (buffer->len != items * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd float64 items, got %zd bytes", name, items, buffer->len);
        return 0;
    }
    return 1;
}

/* Sizes and the chain's buffers, checked; 0 with an exception set when they do not fit n and k. */
static int chain_of(Chain *c, const Py_buffer *theta, const Py_buffer *lengths, double base_angle, Py_ssize_t n, Py_ssize_t k) {
    if (n < 0 || k < 1) {
        PyErr_SetString(PyExc_ValueError, "need n >= 0 samples and k >= 1 joints");
        return 0;
    }
    if (!check_size(theta, k * n, "theta") || !check_size(lengths, k, "lengths")) return 0;
    *c = (Chain){n, k, theta->buf, lengths->buf, base_angle};
    return 1;
}

PyDoc_STRVAR(jacobian_doc,
    "jacobian(theta, lengths, base_angle, rows, phi, n, k) -> None\n\n"
    "Eq. 1-2 for n samples of a k-joint chain. C-contiguous float64 buffers: theta (k, n) joint-major\n"
    "[rad], lengths (k,) [m]; written: rows (2, k, n), rows[0, j] = dx/dtheta_j and rows[1, j] =\n"
    "dy/dtheta_j [m/rad], and phi (n,) [rad]. The same bits as kinematics._fill_jacobian_rows.");

static PyObject *jacobian(PyObject *self, PyObject *args) {
    Py_buffer theta, lengths, rows, phi;
    double base_angle;
    Py_ssize_t n, k;
    if (!PyArg_ParseTuple(args, "y*y*dw*w*nn", &theta, &lengths, &base_angle, &rows, &phi, &n, &k)) return NULL;
    Chain c;
    PyObject *result = NULL;
    if (chain_of(&c, &theta, &lengths, base_angle, n, k) && check_size(&rows, 2 * k * n, "rows") && check_size(&phi, n, "phi")) {
        Py_BEGIN_ALLOW_THREADS
        fill_jacobian(&c, rows.buf, phi.buf);
        Py_END_ALLOW_THREADS
        result = Py_None;
        Py_INCREF(result);
    }
    Py_buffer *all[] = {&theta, &lengths, &rows, &phi};
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    return result;
}

PyDoc_STRVAR(pose_and_covariance_doc,
    "pose_and_covariance(theta, lengths, base_angle, base, scale, first_r2, x, y, phi, sxx, sxy, syy, n, k) -> None\n\n"
    "Eq. 1-5 for n samples of a k-joint chain. C-contiguous float64 buffers: theta (k, n) joint-major\n"
    "[rad], lengths (k,) [m], base (2,) = (x_0, y_0) [m], scale (k,) = (r_j / r_1)^2, first_r2 = r_1^2\n"
    "[rad^2]; written, (n,) each: x, y [m], phi [rad], sxx, sxy, syy [m^2]. The same bits as\n"
    "kinematics.pose_and_covariance's numpy code.");

static PyObject *pose_and_covariance(PyObject *self, PyObject *args) {
    Py_buffer theta, lengths, base, scale, columns[6];
    double base_angle, first_r2;
    Py_ssize_t n, k;
    if (!PyArg_ParseTuple(args, "y*y*dy*y*dw*w*w*w*w*w*nn", &theta, &lengths, &base_angle, &base, &scale, &first_r2, &columns[0],
                          &columns[1], &columns[2], &columns[3], &columns[4], &columns[5], &n, &k))
        return NULL;
    static const char *names[6] = {"x", "y", "phi", "sxx", "sxy", "syy"};
    Chain c;
    PyObject *result = NULL;
    int fits = chain_of(&c, &theta, &lengths, base_angle, n, k) && check_size(&base, 2, "base") && check_size(&scale, k, "scale");
    for (int i = 0; i < 6 && fits; i++) fits = check_size(&columns[i], n, names[i]);
    if (fits) {
        const Pose out = {columns[0].buf, columns[1].buf, columns[2].buf, columns[3].buf, columns[4].buf, columns[5].buf};
        double *work = malloc(sizeof(double) * 2 * k * BLOCK_SAMPLES);
        if (work == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            fill_pose_and_covariance(&c, base.buf, scale.buf, first_r2, work, &out);
            Py_END_ALLOW_THREADS
            free(work);
            result = Py_None;
            Py_INCREF(result);
        }
    }
    Py_buffer *all[] = {&theta, &lengths, &base, &scale};
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    for (int i = 0; i < 6; i++) PyBuffer_Release(&columns[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"jacobian", jacobian, METH_VARARGS, jacobian_doc},
    {"pose_and_covariance", pose_and_covariance, METH_VARARGS, pose_and_covariance_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kinematics_kernel", "Compiled planar kinematics and resolution covariance (Eq. 1-5).", -1, methods};

PyMODINIT_FUNC PyInit__kinematics_kernel(void) { return PyModule_Create(&module); }
