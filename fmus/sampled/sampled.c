#include "sampled.h"

void hold_init(double *state, int n, double y0) {
    for (int i = 0; i < n; i++) state[i] = y0;
}

void hold_update(double *state, int n, const double *u) {
    for (int i = 0; i < n; i++) state[i] = u[i];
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

static void span_max_min(const double *x, int n, double *hi, double *lo) {
    for (int k = 0; k < n; k++) {
        if (x[k] > *hi) *hi = x[k];
        if (x[k] < *lo) *lo = x[k];
    }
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
