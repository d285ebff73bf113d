/* The primitives that the generated C of declared sampled blocks calls (cpgblocks.core.discrete,
 * lowered by cpgblocks.lowering.discrete_c): no block-specific code. Every function is static
 * inline, so an FMU or a native library defines no external name here (no prefix needed when
 * source-code FMUs are linked into one program). */
#ifndef CPG_SAMPLED_H
#define CPG_SAMPLED_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>

/* An index into an array of n, clamped into [0, n): a generated read or store never leaves its
 * array, whatever the declaration computes (the Python path raises on such an index). */
static inline int cpg_index(int i, int n) { return i < 0 ? 0 : (i >= n ? n - 1 : i); }

/* Four running maxima and minima, merged at the end: one chain is bound by the latency of
 * max/min, four run at once. A NaN never enters, as in one chain; only a tie of +0 and -0 may
 * resolve otherwise, which the Python path (numpy's max/min) leaves open too. */
static inline void cpg_span_max_min(const double *x, int n, double *hi, double *lo) {
    double h0 = *hi, h1 = h0, h2 = h0, h3 = h0, l0 = *lo, l1 = l0, l2 = l0, l3 = l0;
    int k = 0;
    for (; k + 4 <= n; k += 4) {
        if (x[k] > h0) h0 = x[k];
        if (x[k] < l0) l0 = x[k];
        if (x[k + 1] > h1) h1 = x[k + 1];
        if (x[k + 1] < l1) l1 = x[k + 1];
        if (x[k + 2] > h2) h2 = x[k + 2];
        if (x[k + 2] < l2) l2 = x[k + 2];
        if (x[k + 3] > h3) h3 = x[k + 3];
        if (x[k + 3] < l3) l3 = x[k + 3];
    }
    for (; k < n; k++) {
        if (x[k] > h0) h0 = x[k];
        if (x[k] < l0) l0 = x[k];
    }
    if (h1 > h0) h0 = h1;
    if (h2 > h0) h0 = h2;
    if (h3 > h0) h0 = h3;
    if (l1 < l0) l0 = l1;
    if (l2 < l0) l0 = l2;
    if (l3 < l0) l0 = l3;
    *hi = h0;
    *lo = l0;
}

/* WindowMax / WindowMin (out[0], out[1]) of a ring buffer buf[n] whose next write is at head:
 * the extremes of its last count samples, 0 and 0 before the first. */
static inline void cpg_window_extremes(const double *buf, int n, int count, int head,
                                       double *out) {
    double hi, lo;
    if (count <= 0 || n <= 0) {
        out[0] = out[1] = 0.0;
        return;
    }
    if (count > n) count = n;
    head = ((head % n) + n) % n;
    /* the last `count` samples end at head - 1 (mod n): at most two contiguous spans */
    hi = lo = buf[head > 0 ? head - 1 : n - 1];
    if (count <= head) {
        cpg_span_max_min(buf + head - count, count, &hi, &lo);
    } else {
        cpg_span_max_min(buf, head, &hi, &lo);
        cpg_span_max_min(buf + n - (count - head), count - head, &hi, &lo);
    }
    out[0] = hi;
    out[1] = lo;
}

/* The checks derived from a declaration, for a state the runtime did not compute itself (a
 * deserialized FMU state): 0 if it holds, else a message naming the block (path), the field,
 * the element, its value and what is allowed, and nonzero. n = 0: a scalar field. */
static inline int cpg_check_finite(const double *x, int n, const char *path, const char *name,
                                   char *msg, size_t size) {
    for (int i = 0; i < (n ? n : 1); i++) {
        if (isfinite(x[i])) continue;
        if (n)
            snprintf(msg, size, "%s: %s[%d] = %g is not finite", path, name, i, x[i]);
        else
            snprintf(msg, size, "%s: %s = %g is not finite", path, name, x[i]);
        return 1;
    }
    return 0;
}

static inline int cpg_check_range(const int *x, int n, int lo, int hi, const char *path,
                                  const char *name, char *msg, size_t size) {
    for (int i = 0; i < (n ? n : 1); i++) {
        if (x[i] >= lo && x[i] <= hi) continue;
        if (n)
            snprintf(msg, size, "%s: %s[%d] = %d outside [%d, %d]", path, name, i, x[i], lo, hi);
        else
            snprintf(msg, size, "%s: %s = %d outside [%d, %d]", path, name, x[i], lo, hi);
        return 1;
    }
    return 0;
}

#endif
