/* Hand-written C twins of the project's sampled blocks (cpgblocks.blocks.conditioning,
 * cpgblocks.robot.servo). Each mirrors its Python twin exactly; tests compare the two. */
#ifndef CPG_SAMPLED_H
#define CPG_SAMPLED_H

/* SampleHold / CommandHold: zero-order hold of n values, y0 before the first hit. */
void hold_init(double *state, int n, double y0);
void hold_update(double *state, int n, const double *u);

/* WindowRange, eq. (10): max - min over the last n samples (a ring buffer). Before the first
 * hit every output is 0; until the buffer is full, the extremes of the samples seen so far. */
void window_range_init(double *buf, int n, int *count, int *head);
void window_range_update(double *buf, int n, int *count, int *head, double u);
void window_range_output(const double *buf, int n, int count, int head, double *range,
                         double *max, double *min);

#endif
