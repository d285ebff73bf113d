"""The co-simulation error of the three-joint controller shrinks with the communication step."""

from __future__ import annotations

import pytest

from cpgblocks.cosim.error_study import error_table, markdown, orders_of_convergence, table_rows


@pytest.fixture(scope="module")
def rows(arm, cosim_out):
    diagram, _ = arm
    return error_table((0.02, 0.01, 0.005), t_end=2.0, orderings=("gauss-seidel", "jacobi"),
                       diagram=diagram, out_dir=cosim_out)


def test_error_decreases_monotonically_with_the_step(rows):
    for ordering in ("gauss-seidel", "jacobi"):
        errs = [r.max_error for r in rows if r.ordering == ordering]
        assert len(errs) == 3
        assert errs[0] > errs[1] > errs[2] > 0, (ordering, errs)
        rms = [r.rms_error for r in rows if r.ordering == ordering]
        assert rms[0] > rms[1] > rms[2] > 0


def test_error_is_first_order_and_gauss_seidel_beats_jacobi(rows):
    for ordering in ("gauss-seidel", "jacobi"):
        for p in orders_of_convergence(rows, ordering):
            assert 0.8 < p < 1.2, (ordering, p)
    by = {(r.step, r.ordering): r.max_error for r in rows}
    for h in (0.02, 0.01, 0.005):
        assert by[(h, "gauss-seidel")] < 0.3 * by[(h, "jacobi")]
    # at 5 ms the joints stay within 5 mrad of the monolithic run (Gauss-Seidel)
    assert by[(0.005, "gauss-seidel")] < 5e-3


def test_table_rows_for_the_report(rows):
    t = table_rows(rows)
    assert t[0][0] == "H (ms)" and len(t) == 4
    assert [r[0] for r in t[1:]] == ["20", "10", "5"]
    assert markdown(rows).count("\n") == 5


def test_recorded_table_is_the_one_in_the_docs_and_shrinks_with_the_step():
    from pathlib import Path

    from cpgblocks.cosim.error_study import recorded_rows

    doc = (Path(__file__).parents[2] / "docs" / "cosim.md").read_text()
    assert markdown() in doc
    rec = recorded_rows()
    assert len(rec) == 15
    for ordering in ("gauss-seidel", "jacobi", "single-fmu"):
        errs = [r.max_error for r in rec if r.ordering == ordering]
        assert all(a > b for a, b in zip(errs, errs[1:], strict=False))
    assert table_rows()[1][:3] == ["20", "1.314e-02", "4.132e-03"]
