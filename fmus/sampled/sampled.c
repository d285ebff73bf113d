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

void window_range_output(const double *buf, int n, int count, int head, double *range,
                         double *max, double *min) {
    double hi, lo;
    if (count <= 0) {
        *range = *max = *min = 0.0;
        return;
    }
    /* the last `count` samples, newest first: head-1, head-2, ... (mod n) */
    hi = lo = buf[((head - 1) % n + n) % n];
    for (int k = 1; k < count; k++) {
        const double x = buf[((head - 1 - k) % n + n) % n];
        if (x > hi) hi = x;
        if (x < lo) lo = x;
    }
    *max = hi;
    *min = lo;
    *range = hi - lo;
}
