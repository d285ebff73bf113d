#include "sampled.h"

#include <math.h>
#include <stdio.h>

void hold_init(double *state, int n, double y0) {
    for (int i = 0; i < n; i++) state[i] = y0;
}

void hold_update(double *state, int n, const double *u) {
    for (int i = 0; i < n; i++) state[i] = u[i];
}

/* 0 if every x[i] is finite, else a message naming the first that is not (what [i] = x). */
static int check_finite(const double *x, int n, const char *path, const char *what, char *msg,
                        size_t size) {
    for (int i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            snprintf(msg, size, "%s: %s [%d] = %g is not finite", path, what, i, x[i]);
            return 1;
        }
    }
    return 0;
}

int hold_check(const double *state, int n, const char *path, char *msg, size_t size) {
    return check_finite(state, n, path, "held value", msg, size);
}

void window_range_init(double *buf, int n, int *count, int *head) {
    for (int i = 0; i < n; i++) buf[i] = 0.0;
    *count = 0;
    *head = 0;
}

void window_range_update(double *buf, int n, int *count, int *head, double u) {
    buf[*head] = u;
    *head = (*head + 1) % n;
    if (*count < n) (*count)++;
}

/* Four running maxima and minima, merged at the end: one chain is bound by the latency of
 * max/min (4 cycles a sample), four run at once. A NaN never enters, as in one chain; only a
 * tie of +0 and -0 may resolve otherwise, which the Python path (numpy's max/min) leaves open
 * too. */
static void span_max_min(const double *x, int n, double *hi, double *lo) {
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

void window_range_output(const double *buf, int n, int count, int head, double *range,
                         double *max, double *min) {
    double hi, lo;
    if (count <= 0 || n <= 0) {
        *range = *max = *min = 0.0;
        return;
    }
    if (count > n) count = n;
    head = ((head % n) + n) % n;
    /* the last `count` samples end at head - 1 (mod n): at most two contiguous spans */
    hi = lo = buf[head > 0 ? head - 1 : n - 1];
    if (count <= head) {
        span_max_min(buf + head - count, count, &hi, &lo);
    } else {
        span_max_min(buf, head, &hi, &lo);
        span_max_min(buf + n - (count - head), count - head, &hi, &lo);
    }
    *max = hi;
    *min = lo;
    *range = hi - lo;
}

int window_range_check(const double *buf, int n, int count, int head, const char *path,
                       char *msg, size_t size) {
    if (head < 0 || head >= n) {
        snprintf(msg, size, "%s: ring-buffer head = %d outside [0, %d)", path, head,
                 n);
        return 1;
    }
    if (count < 0 || count > n) {
        snprintf(msg, size, "%s: sample count = %d outside [0, %d]", path, count, n);
        return 1;
    }
    if (count < n && head != count) {
        snprintf(msg, size,
                 "%s: head = %d but count = %d; until the buffer of %d is full "
                 "the head equals the count",
                 path, head, count, n);
        return 1;
    }
    return check_finite(buf, n, path, "sample", msg, size);
}
