/*
 * Compiled per-sample recursion of plpipe's FAST RLS engine (information form, paper Eq. 34).
 *
 * The recursion is sequential in the samples, so it cannot be a whole-column numpy
 * expression. Per sample n, with S and b carried from sample n - 1:
 *
 *     S_n = lambda S_{n-1} + H_n^T H_n          b_n = lambda b_{n-1} + H_n^T z_n
 *     A_n = S_n + w_n P_0^-1 = L L^T            Theta_n = A_n^-1 b_n
 *
 * and at the probe samples diag(P_n) = diag(A_n^-1) from L^-1. Samples are taken in
 * blocks of BLOCK_SAMPLES: first the running sums of the block, then the factorisations
 * and solves of all its samples with the sample index innermost (independent samples,
 * so the compiler vectorises them). Validation, the prior's weights and the diagnostics
 * are in plpipe/core/rls.py; this file only sees float64 / int64 buffers: H, z and Theta with any
 * strides between their rows (views into the caller's arrays, never copied) and the samples
 * adjacent, the others contiguous.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define BLOCK_SAMPLES 512 /* samples per block: the work arrays and the block of H stay in a 512 KB L2 cache (for p = 9) */
#define PITCH (BLOCK_SAMPLES + 8) /* doubles between rows of a work array: rows a power of two apart would share cache sets */
#define NO_FAILURE (-1)
#define INLINE static inline __attribute__((always_inline)) /* into both compilations of run() (see there) */
#define SUM_GROUP 8 /* rows of the work array whose scaled sums run interleaved (rows padded to a multiple of it, even) */
#define MAX_UNKNOWNS 64 /* p at most (information_recursion checks it) */
#define REDUCE_TERMS 4 /* products subtracted from a row of the factorisation in one pass, in a register */
#define PRODUCT_ROWS 4 /* rows of H whose products are summed in a register (more are added in memory, in order) */

typedef double four_samples __attribute__((vector_size(4 * sizeof(double)), aligned(sizeof(double)))); /* 4 doubles, unaligned */
typedef double two_samples __attribute__((vector_size(2 * sizeof(double)), aligned(sizeof(double)))); /* 2 doubles, unaligned */
typedef long long two_lanes __attribute__((vector_size(2 * sizeof(long long)))); /* lane indices of a shuffle */

/* Position of entry (i, j), j <= i, in the packed lower triangle (row-major). */
static inline Py_ssize_t packed_index(Py_ssize_t i, Py_ssize_t j) { return i * (i + 1) / 2 + j; }

typedef struct {
    Py_ssize_t m, q, p, stretch, rows; /* rows: of the work array A, p (p + 1) / 2 + p padded to a multiple of SUM_GROUP */
    const char *H, *z; /* H (q, p, m) and z (q, m): samples last and adjacent, rows any number of bytes apart */
    Py_ssize_t H_stride[2], z_stride; /* bytes between rows: H's k and i, z's k */
    const double *prior_information, *weights;
    char *theta; /* written: Theta (p, m), samples adjacent, rows theta_stride bytes apart */
    Py_ssize_t theta_stride;
    double *A, *rhs, *inverse_pivot; /* work: (rows, B) with rhs its rows pp ... pp + p - 1, (p, B); pp = p (p + 1) / 2 */
    four_samples *V, *gathered; /* (p, p) and (pp + p): L^-1 and L at four probes */
    const double *power, *inverse_power; /* lambda^s and lambda^-s for s < min(m, stretch): the caller's table */
    double *carry, *base, *running; /* (rows) each: S_n (packed) and b_n so far, and their stretch sums */
    Py_ssize_t *left, *right; /* (pp + p): entry c is (H^T H)_{left, right}, or (H^T z)_left for c >= pp */
    char *used; /* (pp + p, q): row k contributes to entry c (neither factor is zero throughout); then (q, p + 1) work */
} Recursion;

/* Row i of Theta (all samples). */
static inline double *theta_row(const Recursion *r, Py_ssize_t i) { return (double *)(r->theta + i * r->theta_stride); }

/* Row k of H's column i (all samples), or row k of z for i = p. */
static inline const double *data_row(const Recursion *r, Py_ssize_t k, Py_ssize_t i) {
    return (const double *)(i < r->p ? r->H + k * r->H_stride[0] + i * r->H_stride[1] : r->z + k * r->z_stride);
}

/* Samples per stretch of the scaled cumulative sums: lambda^-stretch <= 2 (all samples for lambda = 1). */
static Py_ssize_t stretch_length(double forgetting_factor, Py_ssize_t m) {
    if (forgetting_factor == 1.0) return m > 0 ? m : 1;
    const double length = floor(log(2.0) / -log(forgetting_factor));
    return length < 1.0 ? 1 : (length > (double)m ? (m > 0 ? m : 1) : (Py_ssize_t)length);
}

/* Whether row k of H column i (or of z, for i = p) is not zero somewhere in the samples: nonzero[k * (p + 1) + i]. */
static void rows_used(const Recursion *r, char *nonzero) {
    for (Py_ssize_t k = 0; k < r->q; k++)
        for (Py_ssize_t i = 0; i <= r->p; i++) {
            const double *row = data_row(r, k, i);
            char used = 0;
            for (Py_ssize_t n = 0; n < r->m && !used; n++) used = row[n] != 0.0; /* also NaN: it must reach the sums */
            nonzero[k * (r->p + 1) + i] = used;
        }
}

/* The entries (pairs of columns) and, for each, the rows that can contribute to it. */
static void plan_entries(Recursion *r, const double *S, const double *b) {
    const Py_ssize_t q = r->q, p = r->p, packed = p * (p + 1) / 2;
    for (Py_ssize_t i = 0, c = 0; i < p; i++)
        for (Py_ssize_t j = 0; j <= i; j++, c++) {
            r->left[c] = i;
            r->right[c] = j;
            r->carry[c] = S[i * p + j];
        }
    for (Py_ssize_t i = 0; i < p; i++) {
        r->left[packed + i] = i;
        r->right[packed + i] = -1; /* z */
        r->carry[packed + i] = b[i];
    }
    char *nonzero = r->used + (packed + p) * q; /* (q, p + 1) after the entries' flags */
    rows_used(r, nonzero);
    for (Py_ssize_t c = 0; c < packed + p; c++) {
        r->base[c] = r->running[c] = 0.0;
        const Py_ssize_t right = r->right[c] < 0 ? p : r->right[c]; /* column p of nonzero is z */
        for (Py_ssize_t k = 0; k < q; k++) r->used[c * q + k] = nonzero[k * (p + 1) + r->left[c]] && nonzero[k * (p + 1) + right];
    }
}

/* S (symmetric) and b after the last sample, from the carried entries. */
static void store_carry(const Recursion *r, double *S, double *b) {
    const Py_ssize_t p = r->p, packed = p * (p + 1) / 2;
    for (Py_ssize_t c = 0; c < packed; c++) S[r->left[c] * p + r->right[c]] = S[r->right[c] * p + r->left[c]] = r->carry[c];
    for (Py_ssize_t i = 0; i < p; i++) b[i] = r->carry[packed + i];
}

/* x_n = 0.0 + l_0 r_0 + l_1 r_1 + ... over the first `rows` (<= PRODUCT_ROWS) row pairs, left to right, summed in a
 * register (one store per sample); 0.0 first so that a product -0.0 gives +0.0. */
INLINE void first_products(const double *const *left, const double *const *right, Py_ssize_t rows, Py_ssize_t count, double *restrict x) {
    const double *restrict l0 = left[0], *restrict l1 = left[1], *restrict l2 = left[2], *restrict l3 = left[3];
    const double *restrict r0 = right[0], *restrict r1 = right[1], *restrict r2 = right[2], *restrict r3 = right[3];
    switch (rows) {
    case 0:
        for (Py_ssize_t n = 0; n < count; n++) x[n] = 0.0;
        break;
    case 1:
        for (Py_ssize_t n = 0; n < count; n++) x[n] = 0.0 + l0[n] * r0[n];
        break;
    case 2:
        for (Py_ssize_t n = 0; n < count; n++) x[n] = 0.0 + l0[n] * r0[n] + l1[n] * r1[n];
        break;
    case 3:
        for (Py_ssize_t n = 0; n < count; n++) x[n] = 0.0 + l0[n] * r0[n] + l1[n] * r1[n] + l2[n] * r2[n];
        break;
    default:
        for (Py_ssize_t n = 0; n < count; n++) x[n] = 0.0 + l0[n] * r0[n] + l1[n] * r1[n] + l2[n] * r2[n] + l3[n] * r3[n];
    }
}

/* y_n = power_n (base + running_n), running_n = running_{n-1} + x_n inverse_power_n over the samples [0, to) of
 * SUM_GROUP rows of the work array from x (x_n replaced by y_n). The rows' sums are independent: two rows' sums share
 * a vector register (their 2 x 2 blocks of samples transposed in and out; 128 bits, native in both compilations of
 * run()) and the pairs are interleaved, so they overlap in the CPU instead of each waiting on its own previous
 * sample. Every sum sees the same operations in the same order as one computed alone. */
INLINE void scaled_sums(double *restrict x, const double *restrict power, const double *restrict inverse_power,
                        const double *restrict base, double *restrict running, Py_ssize_t to) {
    two_samples sum[SUM_GROUP / 2], offset[SUM_GROUP / 2];
    for (int h = 0; h < SUM_GROUP / 2; h++) sum[h] = *(const two_samples *)(running + 2 * h), offset[h] = *(const two_samples *)(base + 2 * h);
    Py_ssize_t n = 0;
    for (; n + 2 <= to; n += 2)
        for (int h = 0; h < SUM_GROUP / 2; h++) {
            double *restrict first = x + 2 * h * PITCH + n, *restrict second = first + PITCH; /* the pair's rows */
            const two_samples a = *(const two_samples *)first, b = *(const two_samples *)second;
            two_samples now = __builtin_shuffle(a, b, (two_lanes){0, 2}), next = __builtin_shuffle(a, b, (two_lanes){1, 3}); /* by sample */
            sum[h] += now * inverse_power[n];
            now = power[n] * (offset[h] + sum[h]); /* S_n or b_n */
            sum[h] += next * inverse_power[n + 1];
            next = power[n + 1] * (offset[h] + sum[h]);
            *(two_samples *)first = __builtin_shuffle(now, next, (two_lanes){0, 2});
            *(two_samples *)second = __builtin_shuffle(now, next, (two_lanes){1, 3});
        }
    if (n < to) /* an odd last sample */
        for (int h = 0; h < SUM_GROUP / 2; h++) {
            double *restrict first = x + 2 * h * PITCH + n, *restrict second = first + PITCH;
            two_samples now = {*first, *second};
            sum[h] += now * inverse_power[n];
            now = power[n] * (offset[h] + sum[h]);
            *first = now[0], *second = now[1];
        }
    for (int h = 0; h < SUM_GROUP / 2; h++) *(two_samples *)(running + 2 * h) = sum[h];
}

/* Running sums of samples [start, start + count): A[c][n] = S_n[i][j] (packed), rhs[i][n] = b_n[i].
 *
 * First the products (H_n^T H_n)_ij = sum_k H_ki H_kj (summed over the rows k that are not zero
 * throughout, see rows_used) for every sample, vectorised over the samples and summed in a register; then per entry
 * y_n = lambda y_{n-1} + x_n as a scaled cumulative sum: within a stretch of samples s = 0, 1, ...
 * starting from y_prev, y_s = lambda^s (lambda y_prev + sum_{t<=s} x_t lambda^-t), the stretch short
 * enough that lambda^-s <= 2. The accumulator is only added to, never rescaled per sample, which
 * keeps weakly excited directions of S accurate under wind-up (the plain recursion loses about two
 * digits more there). */
INLINE void block_sums(Recursion *r, double forgetting_factor, Py_ssize_t start, Py_ssize_t count) {
    const Py_ssize_t q = r->q, p = r->p, packed = p * (p + 1) / 2;
    double *restrict A = r->A;
    const double *left[PRODUCT_ROWS] = {NULL}, *right[PRODUCT_ROWS] = {NULL};
    for (Py_ssize_t c = 0; c < packed + p; c++) {
        Py_ssize_t rows = 0, k = 0;
        for (; k < q && rows < PRODUCT_ROWS; k++) {
            if (!r->used[c * q + k]) continue;
            left[rows] = data_row(r, k, r->left[c]) + start; /* H_ki, samples adjacent */
            right[rows++] = data_row(r, k, c < packed ? r->right[c] : p) + start; /* H_kj or z_k */
        }
        double *restrict x = A + c * PITCH; /* the packed S entries, then b (rhs follows A) */
        first_products(left, right, rows, count, x);
        for (; k < q; k++) /* rows beyond the first PRODUCT_ROWS used ones, in order */
            if (r->used[c * q + k]) {
                const double *restrict l = data_row(r, k, r->left[c]) + start, *restrict rt = data_row(r, k, c < packed ? r->right[c] : p) + start;
                for (Py_ssize_t n = 0; n < count; n++) x[n] += l[n] * rt[n];
            }
    }
    /* The scaled sums, stretch by stretch; the values after the block's last sample are carried to the next. */
    Py_ssize_t restart = (r->stretch - start % r->stretch) % r->stretch; /* first n with (start + n) % stretch == 0 */
    for (Py_ssize_t from = 0, to; from < count; from = to) {
        if (from == restart) { /* a new stretch from y_prev, the sum after the previous sample */
            for (Py_ssize_t c = 0; c < r->rows; c++) {
                r->base[c] = forgetting_factor * (from > 0 ? A[c * PITCH + from - 1] : r->carry[c]);
                r->running[c] = 0.0;
            }
            restart += r->stretch;
        }
        to = restart < count ? restart : count;
        const Py_ssize_t s = (start + from) % r->stretch; /* lambda^s at sample from: s ... s + to - from - 1 < min(m, stretch) */
        for (Py_ssize_t c = 0; c < r->rows; c += SUM_GROUP)
            scaled_sums(A + c * PITCH + from, r->power + s, r->inverse_power + s, r->base + c, r->running + c, to - from);
    }
    for (Py_ssize_t c = 0; c < r->rows; c++) r->carry[c] = A[c * PITCH + count - 1];
}

/* out_n = (in_n - l_0 r_0 - l_1 r_1 - ...) for `terms` <= REDUCE_TERMS row pairs, subtracted in order in a
 * register, times factor_n unless factor is NULL. out may be in. */
INLINE void subtract_products(double *out, const double *in, const double *const *left, const double *const *right, Py_ssize_t terms,
                              const double *restrict factor, Py_ssize_t count) {
    const double *restrict l0 = left[0], *restrict l1 = left[1], *restrict l2 = left[2], *restrict l3 = left[3];
    const double *restrict r0 = right[0], *restrict r1 = right[1], *restrict r2 = right[2], *restrict r3 = right[3];
    switch (terms) {
    case 0:
        for (Py_ssize_t n = 0; n < count; n++) out[n] = factor ? in[n] * factor[n] : in[n];
        break;
    case 1:
        for (Py_ssize_t n = 0; n < count; n++) {
            const double t = in[n] - l0[n] * r0[n];
            out[n] = factor ? t * factor[n] : t;
        }
        break;
    case 2:
        for (Py_ssize_t n = 0; n < count; n++) {
            const double t = in[n] - l0[n] * r0[n] - l1[n] * r1[n];
            out[n] = factor ? t * factor[n] : t;
        }
        break;
    case 3:
        for (Py_ssize_t n = 0; n < count; n++) {
            const double t = in[n] - l0[n] * r0[n] - l1[n] * r1[n] - l2[n] * r2[n];
            out[n] = factor ? t * factor[n] : t;
        }
        break;
    default:
        for (Py_ssize_t n = 0; n < count; n++) {
            const double t = in[n] - l0[n] * r0[n] - l1[n] * r1[n] - l2[n] * r2[n] - l3[n] * r3[n];
            out[n] = factor ? t * factor[n] : t;
        }
    }
}

/* out_n = (in_n - sum_k l_k r_k) factor_n (factor NULL: 1) over any number of row pairs, k in order:
 * REDUCE_TERMS at a time through subtract_products. */
INLINE void reduce_rows(double *out, const double *in, const double **left, const double **right, Py_ssize_t terms,
                        const double *factor, Py_ssize_t count) {
    Py_ssize_t k = 0;
    for (; terms - k > REDUCE_TERMS; k += REDUCE_TERMS, in = out) subtract_products(out, in, left + k, right + k, REDUCE_TERMS, NULL, count);
    subtract_products(out, in, left + k, right + k, terms - k, factor, count);
}

/* A_n = L_n L_n^T for every sample of the block, L over A; the first failing sample or NO_FAILURE. */
INLINE Py_ssize_t block_cholesky(Recursion *r, Py_ssize_t count) {
    const Py_ssize_t p = r->p;
    const double *left[MAX_UNKNOWNS + REDUCE_TERMS] = {NULL}, *right[MAX_UNKNOWNS + REDUCE_TERMS] = {NULL}; /* + unread tail of a pass */
    for (Py_ssize_t i = 0; i < p; i++) {
        for (Py_ssize_t j = 0; j <= i; j++) {
            double *restrict a = r->A + packed_index(i, j) * PITCH;
            for (Py_ssize_t k = 0; k < j; k++) left[k] = r->A + packed_index(i, k) * PITCH, right[k] = r->A + packed_index(j, k) * PITCH;
            double *restrict pivot = r->inverse_pivot + j * PITCH;
            if (i == j) {
                reduce_rows(a, a, left, right, j, NULL, count); /* A_ii - sum_k L_ik^2 */
                for (Py_ssize_t n = 0; n < count; n++)
                    if (!(a[n] > 0.0)) return n; /* not positive definite, or NaN */
                for (Py_ssize_t n = 0; n < count; n++) {
                    a[n] = sqrt(a[n]); /* L_ii */
                    pivot[n] = 1.0 / a[n];
                }
            } else {
                reduce_rows(a, a, left, right, j, pivot, count); /* L_ij = (A_ij - sum_k L_ik L_jk) / L_jj */
            }
        }
    }
    return NO_FAILURE;
}

/* Theta_n = A_n^-1 b_n for every sample: forward L y = b over rhs, then backward L^T Theta = y into theta. */
INLINE void block_solve(Recursion *r, Py_ssize_t start, Py_ssize_t count) {
    const Py_ssize_t p = r->p;
    const double *left[MAX_UNKNOWNS + REDUCE_TERMS] = {NULL}, *right[MAX_UNKNOWNS + REDUCE_TERMS] = {NULL};
    for (Py_ssize_t i = 0; i < p; i++) {
        double *restrict x = r->rhs + i * PITCH;
        for (Py_ssize_t k = 0; k < i; k++) left[k] = r->A + packed_index(i, k) * PITCH, right[k] = r->rhs + k * PITCH;
        reduce_rows(x, x, left, right, i, r->inverse_pivot + i * PITCH, count); /* y_i = (b_i - sum_k L_ik y_k) / L_ii */
    }
    for (Py_ssize_t i = p - 1; i >= 0; i--) {
        for (Py_ssize_t k = i + 1; k < p; k++)
            left[k - i - 1] = r->A + packed_index(k, i) * PITCH, right[k - i - 1] = theta_row(r, k) + start;
        /* Theta_i = (y_i - sum_k L_ki Theta_k) / L_ii, straight into the caller's array */
        reduce_rows(theta_row(r, i) + start, r->rhs + i * PITCH, left, right, p - 1 - i, r->inverse_pivot + i * PITCH, count);
    }
}

/* diag(A_n^-1)_j = sum_i (L^-1)_ij^2 at the block's probes [probe, ...), four at a time (one vector lane each, the last
 * group padded with its last probe), V = L^-1 column by column; returns the first probe after the block. */
INLINE Py_ssize_t block_variances(Recursion *r, Py_ssize_t start, Py_ssize_t count, const int64_t *probes, Py_ssize_t probe,
                                  Py_ssize_t probe_count, double *variance) {
    const Py_ssize_t p = r->p, packed = p * (p + 1) / 2;
    four_samples *restrict L = r->gathered, *restrict V = r->V; /* L: the packed factor, then 1 / L_ii */
    while (probe < probe_count && probes[probe] < start + count) { /* ascending, from rls.py */
        Py_ssize_t n[4], lanes = 0;
        for (; lanes < 4 && probe + lanes < probe_count && probes[probe + lanes] < start + count; lanes++) n[lanes] = probes[probe + lanes] - start;
        for (Py_ssize_t lane = lanes; lane < 4; lane++) n[lane] = n[lanes - 1];
        for (Py_ssize_t e = 0; e < packed + p; e++) {
            const double *row = e < packed ? r->A + e * PITCH : r->inverse_pivot + (e - packed) * PITCH;
            L[e] = (four_samples){row[n[0]], row[n[1]], row[n[2]], row[n[3]]};
        }
        for (Py_ssize_t j = 0; j < p; j++) {
            V[j * p + j] = L[packed + j];
            for (Py_ssize_t i = j + 1; i < p; i++) {
                four_samples s = {0.0, 0.0, 0.0, 0.0};
                for (Py_ssize_t k = j; k < i; k++) s -= L[packed_index(i, k)] * V[k * p + j]; /* (L V)_ij = 0 */
                V[i * p + j] = s * L[packed + i];
            }
        }
        for (Py_ssize_t j = 0; j < p; j++) {
            four_samples s = {0.0, 0.0, 0.0, 0.0};
            for (Py_ssize_t i = j; i < p; i++) s += V[i * p + j] * V[i * p + j];
            for (Py_ssize_t lane = 0; lane < lanes; lane++) variance[(probe + lane) * p + j] = s[lane];
        }
        probe += lanes;
    }
    return probe;
}

/* The whole recursion; returns the first sample without a positive definite A_n, or NO_FAILURE.
 * Compiled twice (AVX2 + FMA and baseline x86-64), chosen at load time by the CPU. */
__attribute__((target_clones("arch=x86-64-v3", "default")))
static Py_ssize_t run(Recursion *r, double forgetting_factor, const int64_t *probes, Py_ssize_t probe_count, double *variance) {
    const Py_ssize_t p = r->p;
    Py_ssize_t probe = 0;
    for (Py_ssize_t start = 0; start < r->m; start += BLOCK_SAMPLES) {
        const Py_ssize_t count = r->m - start < BLOCK_SAMPLES ? r->m - start : BLOCK_SAMPLES;
        block_sums(r, forgetting_factor, start, count);
        for (Py_ssize_t i = 0; i < p; i++) {
            double *a = r->A + packed_index(i, i) * PITCH;
            for (Py_ssize_t n = 0; n < count; n++) a[n] += r->weights[start + n] * r->prior_information[i]; /* + w_n P_0^-1 */
        }
        const Py_ssize_t failed = block_cholesky(r, count);
        if (failed != NO_FAILURE) return start + failed;
        block_solve(r, start, count);
        probe = block_variances(r, start, count, probes, probe, probe_count, variance);
    }
    return NO_FAILURE;
}

static int check_size(const Py_buffer *buffer, Py_ssize_t items, Py_ssize_t item_size, const char *name) {
    if (buffer->len != items * item_size) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes, got %zd bytes", name, items, item_size, buffer->len);
        return 0;
    }
    return 1;
}

/* A float64 array of `ndim` dimensions (shape[d] < 0: any length, then set) whose last axis is adjacent in memory. */
static int get_rows(PyObject *object, Py_buffer *view, int writable, int ndim, Py_ssize_t *shape, const char *name) {
    if (PyObject_GetBuffer(object, view, PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) return 0;
    int ok = view->ndim == ndim && view->itemsize == 8 && view->format != NULL && strcmp(view->format, "d") == 0;
    for (int d = 0; ok && d < ndim; d++) {
        ok = shape[d] < 0 || view->shape[d] == shape[d];
        shape[d] = view->shape[d];
    }
    if (ok && view->shape[ndim - 1] > 1 && view->strides[ndim - 1] != 8) {
        PyErr_Format(PyExc_ValueError, "%s: the samples (last axis) must be adjacent in memory", name);
        PyBuffer_Release(view);
        return 0;
    }
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: expected a float64 array of %d dimensions with the shape of the others", name, ndim);
        PyBuffer_Release(view);
    }
    return ok;
}

PyDoc_STRVAR(information_recursion_doc,
    "information_recursion(H, z, forgetting_factor, prior_information, weights, S, b, probes, theta, variance, powers) -> int\n\n"
    "Eq. 34 in information form over m samples. The data are samples last, the samples adjacent in\n"
    "memory and the rows at any strides (views are not copied): H (q, p, m), z (q, m) and, written,\n"
    "theta (p, m). C-contiguous: prior_information (p,) = 1 / diag(P_0), weights (m,) = w_n, S (p, p)\n"
    "and b (p,) carried and updated in place, probes (k,) int64 ascending, written: variance (k, p);\n"
    "powers (2, L) from stretch_powers, L >= stretch_samples(forgetting_factor, m) (kept by the caller\n"
    "for the next calls). Returns -1, or the first sample whose A_n is not positive definite.");

/* Work arrays of one call (see Recursion), in two allocations. */
static int allocate(Recursion *r) {
    const Py_ssize_t q = r->q, p = r->p, entries = p * (p + 1) / 2 + p, B = PITCH;
    const Py_ssize_t rows = r->rows = (entries + SUM_GROUP - 1) / SUM_GROUP * SUM_GROUP;
    double *work = calloc((size_t)((rows + p) * B + 4 * (p * p + entries) + 3 * rows), sizeof(double)); /* padding rows stay 0 */
    Py_ssize_t *index = malloc(sizeof(Py_ssize_t) * 2 * entries + (size_t)(entries * q + q * (p + 1)));
    if (work == NULL || index == NULL) {
        free(work);
        free(index);
        return 0;
    }
    r->A = work; /* rows x B: the packed S_n then b_n (rhs) of the block, then padding */
    r->rhs = work + (entries - p) * B;
    r->inverse_pivot = work + rows * B;
    r->V = (four_samples *)(r->inverse_pivot + p * B);
    r->gathered = r->V + p * p;
    r->carry = (double *)(r->gathered + entries);
    r->base = r->carry + rows;
    r->running = r->base + rows;
    r->left = index;
    r->right = index + entries;
    r->used = (char *)(index + 2 * entries);
    return 1;
}

/* The strided data (H, z, theta) of the call into r, with its sizes; 0 with an exception set on a mismatch. */
static int get_data(Recursion *r, PyObject *objects[3], Py_buffer views[3]) {
    Py_ssize_t H_shape[3] = {-1, -1, -1}, z_shape[2], theta_shape[2];
    if (!get_rows(objects[0], &views[0], 0, 3, H_shape, "H")) return 0;
    z_shape[0] = H_shape[0], z_shape[1] = H_shape[2], theta_shape[0] = H_shape[1], theta_shape[1] = H_shape[2];
    if (!get_rows(objects[1], &views[1], 0, 2, z_shape, "z")) {
        PyBuffer_Release(&views[0]);
        return 0;
    }
    if (!get_rows(objects[2], &views[2], 1, 2, theta_shape, "theta")) {
        PyBuffer_Release(&views[0]);
        PyBuffer_Release(&views[1]);
        return 0;
    }
    r->q = H_shape[0], r->p = H_shape[1], r->m = H_shape[2];
    r->H = views[0].buf, r->H_stride[0] = views[0].strides[0], r->H_stride[1] = views[0].strides[1];
    r->z = views[1].buf, r->z_stride = views[1].strides[0];
    r->theta = views[2].buf, r->theta_stride = views[2].strides[0];
    return 1;
}

PyDoc_STRVAR(stretch_powers_doc,
    "stretch_powers(forgetting_factor, table) -> None\n\n"
    "Fill table (2, L), C-contiguous float64, with lambda^s and lambda^-s for s = 0 ... L - 1: the table\n"
    "information_recursion takes, L at least stretch_samples(forgetting_factor, m).");

static PyObject *stretch_powers(PyObject *self, PyObject *args) {
    Py_buffer table;
    double forgetting_factor;
    if (!PyArg_ParseTuple(args, "dw*", &forgetting_factor, &table)) return NULL;
    const Py_ssize_t length = table.len / (Py_ssize_t)(2 * sizeof(double));
    if (table.len != length * (Py_ssize_t)(2 * sizeof(double))) {
        PyErr_SetString(PyExc_ValueError, "table: expected 2 rows of float64");
        PyBuffer_Release(&table);
        return NULL;
    }
    double *power = table.buf, *inverse_power = power + length;
    for (Py_ssize_t s = 0; s < length; s++) {
        power[s] = forgetting_factor == 1.0 ? 1.0 : pow(forgetting_factor, (double)s); /* lambda^s */
        inverse_power[s] = 1.0 / power[s];
    }
    PyBuffer_Release(&table);
    Py_RETURN_NONE;
}

PyDoc_STRVAR(stretch_samples_doc,
    "stretch_samples(forgetting_factor, m) -> int\n\n"
    "Samples of the powers table that information_recursion needs for m samples: min(m, stretch), the\n"
    "stretch such that lambda^-stretch <= 2.");

static PyObject *stretch_samples(PyObject *self, PyObject *args) {
    double forgetting_factor;
    Py_ssize_t m;
    if (!PyArg_ParseTuple(args, "dn", &forgetting_factor, &m)) return NULL;
    return PyLong_FromSsize_t(m > 0 ? stretch_length(forgetting_factor, m) : 0);
}

static PyObject *information_recursion(PyObject *self, PyObject *args) {
    PyObject *data[3]; /* H, z, theta */
    Py_buffer strided[3], prior, weights, S, b, probes, variance, powers;
    double forgetting_factor;
    if (!PyArg_ParseTuple(args, "OOdy*y*w*w*y*Ow*y*", &data[0], &data[1], &forgetting_factor, &prior, &weights, &S, &b, &probes, &data[2],
                          &variance, &powers))
        return NULL;
    Py_buffer *all[] = {&prior, &weights, &S, &b, &probes, &variance, &powers};
    const Py_ssize_t probe_count = probes.len / (Py_ssize_t)sizeof(int64_t);
    PyObject *result = NULL;
    Recursion r = {0};
    if (get_data(&r, data, strided)) {
        const Py_ssize_t m = r.m, q = r.q, p = r.p;
        r.stretch = stretch_length(forgetting_factor, m);
        r.prior_information = prior.buf, r.weights = weights.buf;
        const Py_ssize_t table = powers.len / (Py_ssize_t)(2 * sizeof(double));
        r.power = powers.buf, r.inverse_power = r.power + table;
        if (q < 1 || p < 1 || p > MAX_UNKNOWNS) {
            PyErr_Format(PyExc_ValueError, "need q >= 1 rows and 1 <= p <= %d unknowns", MAX_UNKNOWNS);
        } else if (check_size(&prior, p, 8, "prior_information") && check_size(&weights, m, 8, "weights") && check_size(&S, p * p, 8, "S") &&
                   check_size(&b, p, 8, "b") && check_size(&probes, probe_count, 8, "probes") && check_size(&variance, probe_count * p, 8, "variance") &&
                   check_size(&powers, 2 * table, 8, "powers")) {
            if (table < (m > 0 ? r.stretch : 0)) {
                PyErr_Format(PyExc_ValueError, "powers: expected at least %zd samples, got %zd", r.stretch, table);
            } else if (!allocate(&r)) {
                PyErr_NoMemory();
            } else {
                Py_ssize_t failed;
                Py_BEGIN_ALLOW_THREADS
                plan_entries(&r, S.buf, b.buf);
                failed = run(&r, forgetting_factor, probes.buf, probe_count, variance.buf);
                store_carry(&r, S.buf, b.buf);
                Py_END_ALLOW_THREADS
                result = PyLong_FromSsize_t(failed);
                free(r.A);
                free(r.left);
            }
        }
        for (int i = 0; i < 3; i++) PyBuffer_Release(&strided[i]);
    }
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    return result;
}

static PyMethodDef methods[] = {
    {"information_recursion", information_recursion, METH_VARARGS, information_recursion_doc},
    {"stretch_powers", stretch_powers, METH_VARARGS, stretch_powers_doc},
    {"stretch_samples", stretch_samples, METH_VARARGS, stretch_samples_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rls_kernel", "Compiled RLS recursion (information form, Eq. 34).", -1, methods};

PyMODINIT_FUNC PyInit__rls_kernel(void) {
    PyObject *mod = PyModule_Create(&module);
    if (mod != NULL && (PyModule_AddIntConstant(mod, "NO_FAILURE", NO_FAILURE) < 0 || PyModule_AddIntConstant(mod, "BLOCK_SAMPLES", BLOCK_SAMPLES) < 0)) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
