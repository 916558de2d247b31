"""The claims lesson 9 (from filter to smoother) makes, read from the lesson's own run: the numbers a student sees."""
import re
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed
from slamedu.exercises import lesson09

LESSON = Path(__file__).parents[2] / "lessons" / "09_filter_to_smoother.py"
SHORT = [0, 1, 2, 5, 10, 20, 50]


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    return notebook


@pytest.fixture(scope="module")
def dial(run):
    """The lag table: {L: (online, lagged, mean NEES, in band %, ms, window, active)}."""
    rows = re.findall(r"^\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+(\d+)%\s+([\d.]+)\s+(\d+)\s+(\d+)$", printed(run), flags=re.M)
    table = {int(r[0]): tuple(float(v) for v in r[1:]) for r in rows}
    assert sorted(table) == SHORT + [300]
    return table


@pytest.fixture(scope="module")
def draws(run):
    """The 12 draws' table: {name: (mean, median)}."""
    block = printed(run).split("pose rmse over 12 draws")[1].split("L = 1 worse")[0]
    rows = re.findall(r"^\s+(.+?)\s+([\d.]+)\s+([\d.]+)$", block, flags=re.M)
    table = {name: (float(a), float(b)) for name, a, b in rows}
    assert set(table) == {"EKF-SLAM", "iterated EKF"} | {f"fixed-lag smoother (L={lag})" for lag in SHORT}
    return table


def test_the_lesson_runs_without_errors(run):
    assert not errors(run)


def test_the_prediction_cell_comes_before_the_table(run):
    """Exercise 2 asks for the prediction before the dial runs, and checks it after."""
    sources = [cell.source for cell in run.cells if cell.cell_type == "code"]
    predict = next(i for i, s in enumerate(sources) if s.startswith("my_prediction ="))
    table = next(i for i, s in enumerate(sources) if "LAGS = [" in s)
    check = next(i for i, s in enumerate(sources) if "check_flattening_prediction(my_prediction" in s)
    assert predict < table < check
    assert "[where the error curve flattens] not yet: no prediction yet" in printed(run)


def test_lag_one_is_worse_than_lag_zero_and_the_ekf_on_this_draw(run, dial):
    """'On this draw of the noise L = 1 is worse than L = 0 and than the EKF (the table's first two rows)'."""
    ekf = number(run, r"EKF-SLAM\s+pose rmse ([\d.]+) m")
    assert dial[1][1] > dial[0][1] > ekf and dial[1][0] > dial[0][0] > ekf


def test_the_dip_is_this_draws_the_mean_falls_with_every_lag(run, draws):
    """'over the 12 draws L = 1 is worse than L = 0 on only 3, and the mean lagged error falls with every lag ...
    fast over the first five lags (1.234 m to 0.985 m) ... slowly after that (0.848 m at L = 50)'."""
    assert number(run, r"L = 1 worse than L = 0 on (\d+) of 12") == 3
    means = [draws[f"fixed-lag smoother (L={lag})"][0] for lag in SHORT]
    assert all(a > b for a, b in zip(means, means[1:]))
    assert means[0] == 1.234 and means[3] == 0.985 and means[-1] == 0.848
    assert (means[0] - means[3]) / 5 > 5 * (means[3] - means[-1]) / 45  # per lag: fast, then slow


def test_a_landmark_stays_in_view_about_five_steps_the_bend_of_the_curve(run, draws):
    """The bend (the checker's, 20 %) is at L = 5, about the steps a landmark stays in view; the worked
    solution's prediction passes, L = 1 and L = 2 do not."""
    in_view = number(run, r"a landmark stays in view for (\d+) consecutive steps")
    assert 4 <= in_view <= 7
    means = [draws[f"fixed-lag smoother (L={lag})"][0] for lag in SHORT]
    assert lesson09.flattening_lag(SHORT, means, tolerance=0.2) == 5
    assert lesson09.check_flattening_prediction(5, SHORT, means, tolerance=0.2)
    for wrong in (0, 1, 2, 50):
        assert not lesson09.check_flattening_prediction(wrong, SHORT, means, tolerance=0.2)


def test_the_lagged_error_falls_again_past_a_lap(run, dial):
    """'On this draw the lagged error falls again when the window is longer than a lap (the row L = T)'."""
    assert number(run, r"one lap is about (\d+) steps") < 300
    assert dial[300][1] < min(dial[lag][1] for lag in SHORT)


def test_the_far_end_is_the_batch_smoother(run, dial):
    """At L = T the smoothed path agrees with Gauss-Newton to the solver's tolerance."""
    assert number(run, r"largest difference in position ([\d.e+-]+) m") < 1e-3
    assert dial[300][1] == number(run, r"Gauss-Newton \(Laplace\) pose rmse ([\d.]+) m")


def test_the_online_estimate_is_near_95_percent_in_the_band_at_every_lag(run, dial):
    lo, hi = number(run, r"band \[([\d.]+),"), number(run, r"band \[[\d.]+, ([\d.]+)\]")
    assert (lo, hi) == (0.22, 9.35)
    assert all(row[3] >= 90 for row in dial.values())


def test_the_active_unknowns_grow_with_the_lag_and_the_window_holds_them(dial):
    """The active unknowns grow with the lag; at L = T the window is the whole problem (no timed assertion:
    the times per step are a measurement of the machine)."""
    lags = sorted(dial)
    assert all(dial[a][6] < dial[b][6] for a, b in zip(lags, lags[1:]))
    assert all(row[5] >= row[6] for row in dial.values())
    assert dial[300][5] == dial[300][6]  # the whole problem: every unknown active


def test_marginalisation_fills_the_landmark_block(run):
    assert number(run, r"landmark-landmark block non-zero: batch (\d+)%") < 10
    assert number(run, r"window after marginalisation (\d+)%") > 90


def test_first_estimate_jacobians_do_not_help_on_this_world(run):
    """FEJ's average NEES is higher than without it, at both lags, and it leaves the band at more steps."""
    rows = re.findall(r"L = (\d), fej=(True|False)\s*: average NEES ([\d.]+), steps in band (\d+)%", printed(run))
    table = {(int(lag), fej == "True"): (float(nees), int(band)) for lag, fej, nees, band in rows}
    assert len(table) == 4
    for lag in (0, 5):
        assert table[lag, True][0] > table[lag, False][0]
        assert table[lag, True][1] < table[lag, False][1]


def test_the_iterated_ekf_paragraph(run, draws):
    """On this draw the iterated EKF is a little behind the EKF and so is L = 0; no step halved; 49 % of the
    updates at the limit; 50 iterations, none at the limit, change the error little; over the 12 draws the
    iterated EKF is the better in mean and median."""
    ekf = number(run, r"EKF-SLAM\s+pose rmse ([\d.]+) m")
    five = number(run, r"iterated EKF, 5 iterations\s+pose rmse ([\d.]+) m")
    fifty = number(run, r"iterated EKF, 50 iterations pose rmse ([\d.]+) m")
    lag0 = number(run, r"fixed-lag smoother \(L=0\)\s+pose rmse ([\d.]+) m")
    assert ekf < five < 1.05 * ekf and ekf < lag0
    assert abs(fifty - five) < 0.01
    assert number(run, r"stopped at the iteration limit, (\d+) step halvings") == 0
    assert 45 <= number(run, r"updates, (\d+)% stopped at the iteration limit") <= 55
    assert number(run, r"with 50 iterations (\d+)% at the limit") == 0
    assert number(run, r"iterated EKF against the fixed-lag smoother at L = 0: ([\d.]+) m") < 0.15 * five
    assert draws["iterated EKF"][0] < draws["EKF-SLAM"][0] and draws["iterated EKF"][1] < draws["EKF-SLAM"][1]


def test_the_dial_on_the_recorded_run(run):
    """The lagged ATE falls with the lag; the online one changes little; mean NEES 10.0 to 13.0, in the band at
    41 % to 56 % of the steps, far from 95 %."""
    rows = re.findall(r"^(EKF-SLAM|fixed-lag smoother \(L=\d+\))\s+online ATE ([\d.]+) m, mean NEES ([\d.]+), "
                      r"NEES in band (\d+)%(?:, lagged ATE ([\d.]+) m)?$", printed(run), flags=re.M)
    table = {name: (float(ate), float(nees), int(band), float(lagged) if lagged else None)
             for name, ate, nees, band, lagged in rows}
    assert len(table) == 4
    lagged = [table[f"fixed-lag smoother (L={lag})"][3] for lag in (0, 10, 50)]
    assert lagged[0] > lagged[1] > lagged[2]
    online = [row[0] for row in table.values()]
    assert max(online) - min(online) < 0.05
    assert min(row[1] for row in table.values()) == 10.0 and max(row[1] for row in table.values()) == 13.0
    bands = {name: row[2] for name, row in table.items()}
    assert bands["EKF-SLAM"] == 56 and min(bands.values()) == 41
    assert max(v for k, v in bands.items() if k != "EKF-SLAM") == 45
