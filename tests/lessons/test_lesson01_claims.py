"""The claims lesson 1 (the line) makes, read from the lesson's own run: the numbers a student sees."""
import re
from pathlib import Path

import pytest

from lesson_runs import executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "01_line.py"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    return notebook


def test_the_grid_and_the_formulas_agree(run):
    """The grid's prediction is the formula's; the grid's posterior is the Kalman update's."""
    assert number(run, r"predicted on the grid: mean ([\d.]+)") == number(run, r"\(formula: ([\d.]+),")
    assert number(run, r"predicted on the grid: mean [\d.]+, variance ([\d.]+)") == \
        number(run, r"\(formula: [\d.]+, ([\d.]+)\)")
    for field in ("mean", "variance"):
        kalman = number(run, rf"Kalman update: .*?{field} ([\d.]+)")
        assert kalman == number(run, rf"grid posterior: .*?{field} ([\d.]+)")


def test_the_filter_beats_the_fixes_and_the_smoother_beats_the_filter(run):
    """In the open the filter is closer than the fixes it reads; the smoother is closer than the filter
    in the tunnel and in the open, and wins most in the tunnel."""
    fixes = number(run, r"the fixes alone ([\d.]+) m")
    filtered = number(run, r"where there are fixes: the fixes alone [\d.]+ m, the filter ([\d.]+) m")
    assert filtered < fixes
    tunnel_f = number(run, r"in the tunnel: filter ([\d.]+) m")
    tunnel_s = number(run, r"in the tunnel: filter [\d.]+ m, smoother ([\d.]+) m")
    open_f = number(run, r"where there are fixes: filter ([\d.]+) m")
    open_s = number(run, r"where there are fixes: filter [\d.]+ m, smoother ([\d.]+) m")
    assert tunnel_s < tunnel_f and open_s < open_f
    assert tunnel_f - tunnel_s > open_f - open_s


def test_the_filters_band_widens_in_the_tunnel_and_the_smoothers_bulges(run):
    enter = number(run, r"filter's position sd: ([\d.]+) m entering")
    exit_ = number(run, r"filter's position sd: [\d.]+ m entering the tunnel, ([\d.]+) m at its end")
    assert exit_ > 5 * enter
    assert number(run, r"filter sd ([\d.]+) m, smoother sd") > number(run, r"smoother sd ([\d.]+) m")
    assert number(run, r"velocity sd: [\d.]+ m/s at the start, ([\d.]+)") < number(run, r"velocity sd: ([\d.]+)")


def test_the_smoothers_sd_is_never_above_the_filters_and_equal_at_the_end(run):
    assert number(run, r"smoother sd / filter sd: at most ([\d.]+)") <= 1.0
    assert number(run, r"smoother sd / filter sd: at most [\d.]+ over all steps, ([\d.]+) at the last") == 1.0


def test_least_squares_filterpy_and_the_lesson_agree(run):
    """One least-squares solve is the RTS smoother; filterpy is the lesson's filter and smoother."""
    text = printed(run)
    assert number(run, r"Λ is (\d+) ×") == 120
    assert number(run, r"non-zeros \(([\d.]+) %\)") < 10  # banded: a few per cent
    for line in ("least squares vs RTS", "filterpy vs the lesson's filter", "filterpy vs the lesson's smoother"):
        found = re.search(re.escape(line) + r":\s+largest difference ([\d.e+-]+) \(?.*?, ([\d.e+-]+)", text)
        assert found, line
        assert float(found.group(1)) < 1e-9 and float(found.group(2)) < 1e-9, line


def test_the_nees_sits_in_its_band_at_both_noise_levels(run):
    """About 95 % of steps inside, the average about 2 (the degrees of freedom), at either noise level."""
    lo = number(run, r"band of the average over \d+ runs: \[([\d.]+),")
    hi = number(run, r"band of the average over \d+ runs: \[[\d.]+, ([\d.]+)\]")
    for level in ("noise as above", r"every variance × 100"):
        for method in ("filter", "smoother"):
            inside = number(run, rf"{level} .*?{method}: (\d+)% (?:of steps )?inside")
            mean = number(run, rf"{level} .*?{method}: \d+% (?:of steps )?inside, mean ([\d.]+)")
            assert inside >= 85, (level, method, inside)
            assert lo < mean < hi and abs(mean - 2) < 0.1, (level, method, mean)


def test_the_chain_is_linear_in_t_and_the_dense_solve_is_not(run):
    """Exponents near 1 for the filter, the RTS pass and the sparse solve; near 3 for the dense one;
    at a million steps the dense solve takes years and the others a minute or less."""
    linear = [number(run, rf"{name} +T = .*time ~ T\^([\d.]+)")
              for name in ("Kalman filter", "RTS smoother", "least squares, sparse")]
    dense = number(run, r"least squares, dense +T = .*time ~ T\^([\d.]+)")
    assert max(linear) < 1.6 and dense > 2.4, (linear, dense)
    assert number(run, r"least squares, dense about ([\d.e+]+) days") > 365
    for name in ("Kalman filter", "RTS smoother", "least squares, sparse"):
        assert number(run, rf"{name} about ([\d.]+) s") < 120, name


def test_the_package_on_the_linear_world(run):
    """One Gauss-Newton iteration, converged; the smoother's sd never above the filter's, equal to the
    fourth digit at the last step; the smoother's errors below the filter's."""
    assert re.search(r"Gauss-Newton: 1 iteration, converged: True", printed(run))
    assert number(run, r"smoother sd / filter sd of x: at most ([\d.]+)") <= 1.0
    assert number(run, r"steps, ([\d.]+) at the last") > 0.999
    filtered = number(run, r"EKF-SLAM +\(filter\): pose RMSE ([\d.]+) m")
    smoothed = number(run, r"Gauss-Newton \(Laplace\) +\(smoother\): pose RMSE ([\d.]+) m")
    assert smoothed < filtered
