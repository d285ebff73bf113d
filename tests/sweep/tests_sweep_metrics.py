"""A metrics function for the sweep tests (imported by name in the workers)."""

import numpy as np


def peak_to_peak(result, points):
    return {"ptp": np.ptp(result["VE"], axis=0)}


def slow_peak_to_peak(result, points):
    import time

    time.sleep(0.25)  # gives the kill test time to stop the sweep midway
    return peak_to_peak(result, points)
