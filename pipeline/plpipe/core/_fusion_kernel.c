/*
 * Compiled maximum-likelihood fusion of plpipe (paper Section II-B, Eq. 11-12), one pass per sample.
 *
 * For N systems with positions (x_i, y_i), resolution covariances Sigma_i and weights n_i, per sample:
 *
 *     d_i = sxx_i syy_i - sxy_i^2                                  (det Sigma_i)
 *     I_i = n_i Sigma_i^-1 = n_i [syy_i, -sxy_i; -sxy_i, sxx_i] / d_i
 *     b = sum_i I_i (x_i, y_i)^T,  Sigma = (sum_i I_i)^-1,  xbar = Sigma b      (Eq. 11-12)
 *
 * plpipe/core/fusion.py (_fuse_tile) is the specification: this file does the same floating-point
 * operations in the same order (every sum in system order, starting from system 0's term, as
 * functools.reduce(numpy.add, ...) adds), so its results are the same bits. That needs the build flags
 * of setup.py (-ffp-contract=off: no fused multiply-add; no -ffast-math: no reassociation).
 *
 * The input checks of fusion.py are left to it: the pass stops at the first sample with a non-finite
 * entry or a Sigma_i that is not clearly regular (sxx_i > 0 and d_i - rtol trace_i^2 > 0, as
 * fusion._clearly_regular tests them) and returns False; the caller then runs the numpy code, which
 * raises the error naming the system and the sample.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>

enum { X, Y, SXX, SXY, SYY, QUANTITIES }; /* the five columns of a position estimate, in argument order */

typedef struct {
    Py_ssize_t n, systems; /* samples, systems N */
    const double **column; /* column[q * systems + s]: quantity q of system s, n values [m] or [m^2] */
    const double *weight; /* n_i (N) [1] */
    double rtol; /* fusion.SINGULAR_RTOL [1] */
} Estimates;

#define BLOCK_SAMPLES 256 /* samples per block: its five running sums stay in the L1 cache */

/*
 * Whether every entry of samples start ... start + count - 1 of system s is finite and its Sigma_s
 * clearly regular (fusion._clearly_regular), without branches: (v - v) == 0 exactly when v is finite.
 */
static int block_checks_out(const Estimates *in, Py_ssize_t s, Py_ssize_t start, Py_ssize_t count) {
    const Py_ssize_t systems = in->systems;
    const double *x = in->column[X * systems + s] + start, *y = in->column[Y * systems + s] + start;
    const double *sxx = in->column[SXX * systems + s] + start, *sxy = in->column[SXY * systems + s] + start;
    const double *syy = in->column[SYY * systems + s] + start;
    int good = 1;
    for (Py_ssize_t i = 0; i < count; i++) {
        const double det = sxx[i] * syy[i] - sxy[i] * sxy[i], trace = sxx[i] + syy[i];
        const int finite = (x[i] - x[i] == 0.0) & (y[i] - y[i] == 0.0) & (sxx[i] - sxx[i] == 0.0) & (sxy[i] - sxy[i] == 0.0) &
                           (syy[i] - syy[i] == 0.0);
        good &= finite & (sxx[i] > 0.0) & (det - in->rtol * trace * trace > 0.0);
    }
    return good;
}

/*
 * Add system s's terms n_s Sigma_s^-1 and n_s Sigma_s^-1 x_s of samples start ... start + count - 1
 * to the block's sums (system 0's are the sums' first values, as reduce(numpy.add, ...) starts).
 */
static void add_information(const Estimates *in, Py_ssize_t s, Py_ssize_t start, Py_ssize_t count, double (*sums)[BLOCK_SAMPLES]) {
    const Py_ssize_t systems = in->systems;
    const double *x = in->column[X * systems + s] + start, *y = in->column[Y * systems + s] + start;
    const double *sxx = in->column[SXX * systems + s] + start, *sxy = in->column[SXY * systems + s] + start;
    const double *syy = in->column[SYY * systems + s] + start;
    const double w = in->weight[s];
    double *sum_xx = sums[SXX], *sum_xy = sums[SXY], *sum_yy = sums[SYY], *bx = sums[X], *by = sums[Y];
    if (s == 0) { /* the first terms as they are: 0.0 + (-0.0) would be 0.0 */
        for (Py_ssize_t i = 0; i < count; i++) {
            const double det = sxx[i] * syy[i] - sxy[i] * sxy[i]; /* d_s = sxx syy - sxy^2 */
            const double ixx = syy[i] / det * w, ixy = -sxy[i] / det * w, iyy = sxx[i] / det * w; /* n_s Sigma_s^-1 */
            sum_xx[i] = ixx, sum_xy[i] = ixy, sum_yy[i] = iyy;
            bx[i] = ixx * x[i] + ixy * y[i], by[i] = ixy * x[i] + iyy * y[i]; /* n_s Sigma_s^-1 x_s */
        }
        return;
    }
    for (Py_ssize_t i = 0; i < count; i++) {
        const double det = sxx[i] * syy[i] - sxy[i] * sxy[i];
        const double ixx = syy[i] / det * w, ixy = -sxy[i] / det * w, iyy = sxx[i] / det * w;
        sum_xx[i] += ixx, sum_xy[i] += ixy, sum_yy[i] += iyy;
        bx[i] += ixx * x[i] + ixy * y[i], by[i] += ixy * x[i] + iyy * y[i];
    }
}

/* Every sample into out[X] ... out[SYY]; 0 at the first block with a sample that fails the checks. */
static int fuse_all(const Estimates *in, double *const *out) {
    double sums[QUANTITIES][BLOCK_SAMPLES];
    for (Py_ssize_t start = 0; start < in->n; start += BLOCK_SAMPLES) {
        const Py_ssize_t count = in->n - start < BLOCK_SAMPLES ? in->n - start : BLOCK_SAMPLES;
        for (Py_ssize_t s = 0; s < in->systems; s++)
            if (!block_checks_out(in, s, start, count)) return 0;
        for (Py_ssize_t s = 0; s < in->systems; s++) add_information(in, s, start, count, sums);
        for (Py_ssize_t i = 0; i < count; i++) {
            const double det = sums[SXX][i] * sums[SYY][i] - sums[SXY][i] * sums[SXY][i];
            const double sxx = sums[SYY][i] / det, sxy = -sums[SXY][i] / det, syy = sums[SXX][i] / det; /* Sigma = (sum n Sigma^-1)^-1 */
            out[SXX][start + i] = sxx, out[SXY][start + i] = sxy, out[SYY][start + i] = syy;
            out[X][start + i] = sxx * sums[X][i] + sxy * sums[Y][i]; /* xbar = Sigma b */
            out[Y][start + i] = sxy * sums[X][i] + syy * sums[Y][i];
        }
    }
    return 1;
}

/* A C-contiguous buffer of `items` float64 (writable if asked); 0 with an exception set otherwise. */
static int float_buffer(PyObject *object, Py_buffer *view, Py_ssize_t items, int writable, Py_ssize_t position) {
    if (PyObject_GetBuffer(object, view, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) != 0) return 0;
    if (view->len != items * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "argument %zd: expected %zd float64 items, got %zd bytes", position, items, view->len);
        PyBuffer_Release(view);
        return 0;
    }
    return 1;
}

PyDoc_STRVAR(fuse_doc,
    "fuse(rtol, weights, x, y, sxx, sxy, syy, *estimates) -> bool\n\n"
    "Eq. 11-12 for n samples of N systems. C-contiguous float64 buffers: weights (N,) [1]; written,\n"
    "(n,) each: the fused x, y [m] and sxx, sxy, syy [m^2]; estimates: 5 N buffers (n,), every system's\n"
    "x, then every system's y, sxx, sxy, syy. False (the outputs partly written) at the first sample\n"
    "with a non-finite entry or a covariance that is not clearly regular by rtol: fusion.py's checks\n"
    "then name it. The same bits as fusion._fuse_tile.");

static PyObject *fuse(PyObject *self, PyObject *args) {
    const Py_ssize_t given = PyTuple_GET_SIZE(args), fixed = 2 + QUANTITIES;
    if (given < fixed) return PyErr_Format(PyExc_TypeError, "fuse: expected at least %zd arguments, got %zd", fixed, given);
    const double rtol = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 0));
    if (rtol == -1.0 && PyErr_Occurred()) return NULL;
    Py_buffer *views = calloc((size_t)given, sizeof(Py_buffer));
    const double **column = calloc((size_t)(given - fixed) + 1, sizeof(double *));
    double *out[QUANTITIES];
    Py_ssize_t held = 1; /* views[1 ... held - 1] are acquired */
    PyObject *result = NULL;
    if (views == NULL || column == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_buffer probe; /* n from the first output */
    if (PyObject_GetBuffer(PyTuple_GET_ITEM(args, 2), &probe, PyBUF_SIMPLE) != 0) goto done;
    const Py_ssize_t n = probe.len / (Py_ssize_t)sizeof(double);
    PyBuffer_Release(&probe);
    if (PyObject_GetBuffer(PyTuple_GET_ITEM(args, 1), &views[1], PyBUF_C_CONTIGUOUS) != 0) goto done;
    held = 2;
    const Py_ssize_t systems = views[1].len / (Py_ssize_t)sizeof(double);
    if (systems < 1 || views[1].len != systems * (Py_ssize_t)sizeof(double) || given - fixed != QUANTITIES * systems) {
        PyErr_Format(PyExc_ValueError, "fuse: need N >= 1 weights and 5 N estimate columns, got %zd bytes of weights and %zd columns",
                     views[1].len, given - fixed);
        goto done;
    }
    for (; held < given; held++) {
        const int writable = held < fixed;
        if (!float_buffer(PyTuple_GET_ITEM(args, held), &views[held], n, writable, held)) goto done;
        if (writable) out[held - 2] = views[held].buf;
        else column[held - fixed] = views[held].buf;
    }
    const Estimates in = {n, systems, column, views[1].buf, rtol};
    int fused;
    Py_BEGIN_ALLOW_THREADS
    fused = fuse_all(&in, out);
    Py_END_ALLOW_THREADS
    result = PyBool_FromLong(fused);
done:
    for (Py_ssize_t i = 1; views != NULL && i < held; i++) PyBuffer_Release(&views[i]);
    free(views);
    free(column);
    return result;
}

static PyMethodDef methods[] = {
    {"fuse", fuse, METH_VARARGS, fuse_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fusion_kernel", "Compiled maximum-likelihood fusion (Eq. 11-12).", -1, methods};

PyMODINIT_FUNC PyInit__fusion_kernel(void) { return PyModule_Create(&module); }
