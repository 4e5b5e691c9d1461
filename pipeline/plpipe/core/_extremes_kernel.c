/*
 * Compiled bucket extremes of plpipe's report envelopes (plpipe/report/decimate.py), one pass over the samples.
 *
 * For every bucket b, the samples starts[b] ... starts[b + 1] - 1 (the last bucket runs to the end): the
 * index of the first sample equal to the bucket's smallest value and of the first equal to its largest,
 * NaN ignored; n (the number of samples) for a bucket of NaN only. decimate._first_extreme_index is the
 * specification (numpy's fmin / fmax reduced over the bucket, then the first sample == that value), and
 * this file does the same: the extremes, then the first sample equal to each (-0.0 and 0.0 compare
 * equal, so which zero a minimum keeps does not matter). Only comparisons: no rounding, so the indices
 * are the same whatever the compiler's floating-point flags.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

/* The first index in [start, end) holding `value` (end if none); == compares, so -0.0 finds 0.0 and NaN finds nothing. */
static Py_ssize_t first_equal(const double *y, Py_ssize_t start, Py_ssize_t end, double value) {
    for (Py_ssize_t i = start; i < end; i++)
        if (y[i] == value) return i;
    return end;
}

/*
 * low[b], high[b]: first indices of the bucket's minimum and maximum (n if it holds NaN only). First the
 * bucket's extremes, where a comparison with NaN is false, so NaN never replaces one (without branches:
 * (v < lowest) ? v : lowest is exactly the x86 minsd instruction), then the first sample equal to each. A bucket of NaN only keeps +inf and -inf, which no NaN equals; a bucket whose smallest value is
 * +inf finds its first +inf.
 */
static void fill_first_extremes(const double *y, Py_ssize_t n, const int64_t *starts, Py_ssize_t m, int64_t *low, int64_t *high) {
    for (Py_ssize_t b = 0; b < m; b++) {
        const Py_ssize_t start = (Py_ssize_t)starts[b], end = b + 1 < m ? (Py_ssize_t)starts[b + 1] : n;
        double lowest = INFINITY, highest = -INFINITY;
        for (Py_ssize_t i = start; i < end; i++) {
            lowest = y[i] < lowest ? y[i] : lowest;
            highest = y[i] > highest ? y[i] : highest;
        }
        const Py_ssize_t first_low = first_equal(y, start, end, lowest), first_high = first_equal(y, start, end, highest);
        low[b] = first_low < end ? first_low : n;
        high[b] = first_high < end ? first_high : n;
    }
}

static int check_items(const Py_buffer *buffer, Py_ssize_t items, Py_ssize_t size, const char *name) {
    if (buffer->len != items * size) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes, got %zd bytes", name, items, size, buffer->len);
        return 0;
    }
    return 1;
}

/* The bucket starts must index the samples, strictly increasing: the loops above trust them. */
static int check_starts(const int64_t *starts, Py_ssize_t m, Py_ssize_t n) {
    for (Py_ssize_t b = 0; b < m; b++) {
        if (starts[b] < 0 || starts[b] >= n || (b > 0 && starts[b] <= starts[b - 1])) {
            PyErr_Format(PyExc_ValueError, "starts: need strictly increasing indices in [0, %zd), got %lld at %zd", n, (long long)starts[b], b);
            return 0;
        }
    }
    return 1;
}

PyDoc_STRVAR(first_extremes_doc,
    "first_extremes(y, starts, low, high, n, m) -> None\n\n"
    "C-contiguous buffers: y (n,) float64, starts (m,) int64, strictly increasing in [0, n); written,\n"
    "(m,) int64 each: low[b] and high[b], the index of the first sample of bucket b equal to its\n"
    "minimum and to its maximum, NaN ignored (n for a bucket of NaN only). The same indices as\n"
    "decimate._first_extreme_index with numpy.fmin and numpy.fmax.");

static PyObject *first_extremes(PyObject *self, PyObject *args) {
    Py_buffer y, starts, low, high;
    Py_ssize_t n, m;
    if (!PyArg_ParseTuple(args, "y*y*w*w*nn", &y, &starts, &low, &high, &n, &m)) return NULL;
    PyObject *result = NULL;
    if (n >= 0 && m >= 0 && check_items(&y, n, sizeof(double), "y") && check_items(&starts, m, sizeof(int64_t), "starts") &&
        check_items(&low, m, sizeof(int64_t), "low") && check_items(&high, m, sizeof(int64_t), "high") && check_starts(starts.buf, m, n)) {
        Py_BEGIN_ALLOW_THREADS
        fill_first_extremes(y.buf, n, starts.buf, m, low.buf, high.buf);
        Py_END_ALLOW_THREADS
        result = Py_None;
        Py_INCREF(result);
    } else if (!PyErr_Occurred()) {
        PyErr_SetString(PyExc_ValueError, "need n >= 0 samples and m >= 0 buckets");
    }
    Py_buffer *all[] = {&y, &starts, &low, &high};
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"first_extremes", first_extremes, METH_VARARGS, first_extremes_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_extremes_kernel", "Compiled first extremes of buckets (the report's envelopes).", -1, methods};

PyMODINIT_FUNC PyInit__extremes_kernel(void) { return PyModule_Create(&module); }
