"""The half-step input grid: many sampled columns interpolated at once, as np.interp does."""

import numpy as np
import pytest

from cpgblocks.core.run import interp_columns


@pytest.mark.parametrize("seed", range(6))
def test_columns_at_once_equal_np_interp_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    xp = np.unique(rng.uniform(-5.0, 5.0, int(rng.integers(2, 300))))
    fp = rng.normal(size=(xp.size, int(rng.integers(2, 40)))) * 10.0 ** rng.uniform(-3, 3)
    # between knots, on knots, before the first and past the last one
    x = np.concatenate([rng.uniform(-6.0, 6.0, 700), xp, [xp[0], xp[-1]]])
    want = np.stack([np.interp(x, xp, fp[:, c]) for c in range(fp.shape[1])], -1)
    np.testing.assert_array_equal(interp_columns(x, xp, fp), want)


def test_the_half_step_grid_of_a_step_grid():
    dt, n = 0.01, 3000
    t = np.arange(n + 2) * dt
    fp = np.sin(np.linspace(0.1, 3.0, 250)[None, :] * t[:, None])
    half = np.arange(2 * n + 1) * (0.5 * dt)
    got = interp_columns(half, t, fp)
    np.testing.assert_array_equal(got[::2], fp[: n + 1])  # the steps are knots
    np.testing.assert_array_equal(got[7], [np.interp(half[7], t, fp[:, c]) for c in range(250)])


def test_non_finite_values_follow_np_interp():
    xp = np.array([0.0, 1.0, 2.0, 3.0])
    fp = np.array([[0.0, 1.0], [np.inf, 2.0], [np.inf, np.nan], [1.0, 3.0]])
    x = np.array([0.5, 1.0, 1.5, 2.5, 3.0])
    want = np.stack([np.interp(x, xp, fp[:, c]) for c in range(2)], -1)
    np.testing.assert_array_equal(interp_columns(x, xp, fp), want)


def test_repeated_runs_share_a_read_only_half_step_grid():
    from cpgblocks.core.run import half_step_grid

    a, b = half_step_grid(2001, 1e-3), half_step_grid(2001, 1e-3)
    assert a is b and not a.flags.writeable
    np.testing.assert_array_equal(a, np.arange(2001) * 5e-4)  # j·dt/2
    assert half_step_grid(2001, 2e-3) is not a and half_step_grid(2001, 2e-3)[2] == 2e-3


def test_a_callable_that_writes_into_its_times_still_gets_every_instant(backend):
    from cpgblocks.controllers.reference import forced_rs_pair

    c = forced_rs_pair().compile()

    def in_place(t):
        t *= 2 * np.pi * 0.5  # writes into its argument: the read-only grid refuses,
        return np.sin(t)      # the run falls back to one call per instant

    r_ref = c.simulate(1.0, 1e-3, inputs={"F": lambda t: np.sin(2 * np.pi * 0.5 * t)},
                       backend=backend)
    r = c.simulate(1.0, 1e-3, inputs={"F": in_place}, backend=backend)
    np.testing.assert_allclose(r["E.V"], r_ref["E.V"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(c.simulate(1.0, 1e-3, inputs={"F": in_place},
                                             backend=backend).time, np.arange(1001) * 1e-3)
