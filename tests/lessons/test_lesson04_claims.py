"""Every claim lesson 4 ("Particles") makes in its text, read from the lesson's own run: the numbers
a student sees (``lesson_runs.executed``). One formula the lesson uses is checked independently."""
import ast
import re
from pathlib import Path

import numpy as np
import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "04_particles.py"
FLOAT = r"([\d.]+(?:e[+-]?\d+)?)"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    assert not errors(notebook)
    return notebook


def table_value(run, method: str, column: int, nth: int = 0) -> float:
    """Column ``column`` (0: pose, 1: ATE, 2: heading, 3: map, 4: NEES) of ``method``'s row in the
    ``nth`` summary table the lesson printed (dead reckoning has no kind column)."""
    rows = re.findall(rf"^{re.escape(method)}\s+(?:filter\s+)?(.*)$", printed(run), flags=re.M)
    assert len(rows) > nth, f"the lesson printed no row {nth} of {method!r}"
    return float(rows[nth].split()[column])


def printed_dict(run, pattern: str) -> dict:
    """The ``{...}`` the lesson printed after ``pattern``."""
    found = re.search(pattern + r"\s*(\{[^}]*\})", printed(run))
    assert found, pattern
    return ast.literal_eval(found.group(1))


# --------------------------------------------------------------------------- one run on the circuit


def test_both_filters_beat_dead_reckoning_by_a_wide_margin(run):
    dead = table_value(run, "dead reckoning", 0)
    assert table_value(run, "FastSLAM 1.0 (N=200)", 0) < 0.3 * dead
    assert table_value(run, "EKF-SLAM", 0) < 0.3 * dead


def test_the_cloud_width_changes_a_lot_and_the_truth_lies_well_outside_at_step_120(run):
    assert number(run, r"widest / narrowest: (\d+) times") > 5
    assert number(run, r"step 120: the truth is \d+ cm from the estimate, ([\d.]+) cloud widths") > 4


def test_weights_span_orders_of_magnitude_a_minority_above_1_over_n_and_resampling_at_most_steps(run):
    assert number(run, r"heaviest / lightest weight " + FLOAT) > 1e4
    assert number(run, r"(\d+)% of the particles weigh more than 1/N") < 50
    assert number(run, r"resampled at \d+ of 150 steps \((\d+)%\)") > 50


def test_path_degeneracy_a_handful_a_few_steps_back_then_one_ancestor(run):
    assert number(run, r"final step: (\d+) distinct particles") > 50
    assert number(run, r"step 139: (\d+)") <= 20
    assert number(run, r"steps 0\.\.(\d+): a single ancestor") >= 100


# --------------------------------------------------------------------------- the long run


def test_long_run_same_errors_but_fastslam_far_more_certain(run):
    """'The errors of the two filters are of the same size (pose and map columns)', the NEES
    'hundreds or thousands of times the EKF's', the EKF's 'near the honest value'."""
    for column in (0, 3):
        ratio = table_value(run, "FastSLAM 1.0 (N=100)", column) / table_value(run, "EKF-SLAM", column, nth=1)
        assert 0.5 < ratio < 2, column
    assert number(run, r"FastSLAM's map NEES is (\d+) times the EKF's") >= 100
    assert 1.0 < number(run, r"EKF-SLAM\s+landmark NEES\s+([\d.]+)") < 4.0


def test_long_run_fastslam2_resamples_less_and_is_less_overconfident_but_far_from_honest(run):
    one = r"FastSLAM 1.0 \(N=100\)\s+resampled at (\d+)% of the steps, landmark NEES ([\d.]+)"
    two = r"FastSLAM 2.0 \(N=100\)\s+resampled at (\d+)% of the steps, landmark NEES ([\d.]+)"
    assert number(run, two) < number(run, one)
    assert number(run, two, 2) < number(run, one, 2)
    assert number(run, two, 2) > 20


# --------------------------------------------------------------------------- how many particles


def test_ten_particles_clearly_worse_flat_beyond_a_few_tens_and_above_the_ekf(run):
    median = printed_dict(run, r"median pose RMSE \[m\] by N:")
    ekf = number(run, r"by N: \{[^}]*\} \| EKF-SLAM: ([\d.]+)")
    assert median[10] > 1.5 * median[1000]
    beyond = [v for n, v in median.items() if n >= 30]
    assert max(beyond) < 1.3 * min(beyond)
    assert min(beyond) > ekf


# --------------------------------------------------------------------------- large heading noise


def after_return(run, method: str, field: str) -> float:
    return number(run, rf"{re.escape(method)}\s+after the return, median RMSE: position\s+([\d.]+) m, "
                       rf"heading ([\d.]+) rad", 1 if field == "position" else 2)


def test_particles_win_under_large_heading_noise(run):
    """After the return 'the EKF's error is several times FastSLAM 2.0's', the EKF 'leaves the
    landmarks with a worse heading', FastSLAM 1.0 'ends up worse than FastSLAM 2.0'."""
    ekf, one, two = (after_return(run, m, "position") for m in ("EKF-SLAM", "FastSLAM 1.0 (N=1000)",
                                                               "FastSLAM 2.0 (N=1000)"))
    assert ekf > 2 * two and one > two
    assert number(run, r"the EKF's position error is ([\d.]+) times FastSLAM 2.0's") > 2
    assert after_return(run, "EKF-SLAM", "heading") > after_return(run, "FastSLAM 2.0 (N=1000)", "heading")


def test_at_step_60_the_clouds_span_tens_of_metres_and_are_of_similar_width(run):
    spread = printed_dict(run, r"step 60, particle spread \(largest sd of x and y\) \[m\]:")
    one, two = spread["FastSLAM 1.0 (N=1000)"], spread["FastSLAM 2.0 (N=1000)"]
    assert two > 5 and one > 5  # 2 sd either side: tens of metres
    assert 0.5 < one / two < 2


# --------------------------------------------------------------------------- the seed world


def check(run, model: str, key: str) -> float:
    return number(run, rf"{re.escape(model)}\s.*{re.escape(key)} ([\d.]+)")


def test_fastslam_1_collapses_on_the_seed_world_and_2_does_not(run):
    """With the seed's model 1.0 is 'no better than dead reckoning', one particle carries the weight;
    2.0 'keeps many particles alive' with 'a fraction of' dead reckoning's error."""
    dead = number(run, r"dead reckoning:\s+pose RMSE ([\d.]+) m")
    one = number(run, r"FastSLAM 1\.0 \(N=100\): pose RMSE ([\d.]+) m, median ESS ([\d.]+)")
    assert one > 0.95 * dead
    assert number(run, r"FastSLAM 1\.0 \(N=100\): pose RMSE [\d.]+ m, median ESS ([\d.]+)") < 1.5
    assert number(run, r"FastSLAM 2\.0 \(N=100\): pose RMSE ([\d.]+) m") < 0.5 * dead
    assert number(run, r"FastSLAM 2\.0 \(N=100\): pose RMSE [\d.]+ m, median ESS ([\d.]+)") > 5


def test_with_the_seeds_model_the_cause_is_the_mismatch(run):
    """True steps 'several model standard deviations long', an NIS 'far above 2', a one-step
    ESS fraction that 'is not small'."""
    assert check(run, "seed's model", "step error [model sd]") > 3
    assert check(run, "seed's model", "EKF median NIS") > 10
    assert check(run, "seed's model", "one-step ESS fraction") > 0.5


def test_with_the_matched_model_the_proposal_is_wider_than_the_likelihood(run):
    """'the one-step fraction is a few per cent', 1.0's ESS 'about one or two of 100', 2.0 keeps many
    alive, but its path is 'less accurate than 1.0's'; no mismatch (NIS near 2)."""
    assert check(run, "matched model", "one-step ESS fraction") < 0.05
    assert check(run, "matched model", "EKF median NIS") < 3
    assert check(run, "matched model", "median ESS 1.0") < 3
    assert check(run, "matched model", "median ESS 2.0") > 50
    assert check(run, "matched model", "pose RMSE 2.0 [m]") > check(run, "matched model", "pose RMSE 1.0 [m]")


def test_one_step_ess_formula_matches_importance_sampling():
    """The Gaussian formula the lesson uses, against a Monte Carlo importance sampler."""
    rng = np.random.default_rng(0)
    q = np.diag([0.3, 0.5, 0.2]) ** 2
    information = np.diag([20.0, 5.0, 50.0])
    qa = q @ information
    formula = np.sqrt(np.linalg.det(np.eye(3) + 2 * qa)) / np.linalg.det(np.eye(3) + qa)
    draws = rng.multivariate_normal(np.zeros(3), q, size=400_000)
    weights = np.exp(-0.5 * np.einsum("ni,ij,nj->n", draws, information, draws))
    monte_carlo = weights.mean() ** 2 / (weights**2).mean()
    assert abs(monte_carlo - formula) < 0.02 * formula, (monte_carlo, formula)


# --------------------------------------------------------------------------- the regimes side by side

FILTERS = ("EKF-SLAM", "FastSLAM 1.0", "FastSLAM 2.0")
COLLAPSE = ("seed, seed's model", "seed, matched model", "accurate sensor")
TIE = "this lesson's circuit"


def regime_row(run, regime: str) -> dict:
    """The table row of ``regime``: per filter (median, p10, p90), the median ESS of 1.0 and 2.0, the
    wins of 2.0 over 1.0 and the coin's chance."""
    cell = r"\s+([\d.]+) \(([\d.]+)-([\d.]+)\)"
    found = re.search(rf"^{re.escape(regime)}{cell * 3}\s+([\d.]+)\s+([\d.]+)\s+(\d+)/(\d+)\s+([\d.]+)$",
                      printed(run), flags=re.M)
    assert found, regime
    values = [float(v) for v in found.groups()]
    return {"rmse": {name: values[3 * i:3 * i + 3] for i, name in enumerate(FILTERS)},
            "ess": {1: values[9], 2: values[10]}, "wins": int(values[11]), "worlds": int(values[12]),
            "coin": values[13]}


def test_the_study_has_20_worlds_per_regime(run):
    assert number(run, r"pose RMSE \[m\] over (\d+) worlds per regime") == 20
    for regime in COLLAPSE + (TIE,):
        assert regime_row(run, regime)["worlds"] == 20


def test_where_10s_ess_collapses_20_keeps_tens_alive_and_wins_most_worlds(run):
    """'FastSLAM 1.0's median ESS is near one particle (both seed rows and the accurate sensor),
    2.0 keeps more than ten times as many particles alive, its median error is well below 1.0's,
    and it has the smaller error in most of the 20 worlds'."""
    for regime in COLLAPSE:
        row = regime_row(run, regime)
        assert row["ess"][1] < 2, regime
        assert row["ess"][2] > 10 * row["ess"][1], regime
        assert row["rmse"]["FastSLAM 2.0"][0] < 0.8 * row["rmse"]["FastSLAM 1.0"][0], regime
        assert row["wins"] > row["worlds"] / 2, regime


def test_on_this_lessons_circuit_the_versions_tie(run):
    """'1.0 keeps tens of particles alive on its own, the two medians are within a tenth of each other
    and the win count is close to 10 of 20'; its coin chance is 'near a half'."""
    row = regime_row(run, TIE)
    assert row["ess"][1] >= 10
    one, two = row["rmse"]["FastSLAM 1.0"][0], row["rmse"]["FastSLAM 2.0"][0]
    assert abs(two - one) <= 0.1 * min(one, two)
    assert 7 <= row["wins"] <= 13
    assert 0.25 < row["coin"] < 0.75


def test_no_fastslam_median_below_the_ekfs_and_20_within_a_tenth_of_it_on_the_accurate_sensor(run):
    for regime in COLLAPSE + (TIE,):
        rmse = regime_row(run, regime)["rmse"]
        assert rmse["EKF-SLAM"][0] <= min(rmse["FastSLAM 1.0"][0], rmse["FastSLAM 2.0"][0]), regime
    rmse = regime_row(run, "accurate sensor")["rmse"]
    assert rmse["FastSLAM 2.0"][0] <= 1.1 * rmse["EKF-SLAM"][0]


def ranges_overlap(row) -> bool:
    (_, lo1, hi1), (_, lo2, hi2) = row["rmse"]["FastSLAM 1.0"], row["rmse"]["FastSLAM 2.0"]
    return lo1 < hi2 and lo2 < hi1


def test_the_versions_ranges_overlap_but_on_the_accurate_sensor_and_the_coin_separates_the_rows(run):
    """'The 10-90 % ranges of the two versions overlap in every row but the accurate sensor's'; the
    coin's chance is 'below 0.01 for the seed's model and the accurate sensor', 'a few in a hundred
    for the matched seed', 'near a half on this lesson's circuit' (the last in the tie's test)."""
    for regime in ("seed, seed's model", "seed, matched model", TIE):
        assert ranges_overlap(regime_row(run, regime)), regime
    assert not ranges_overlap(regime_row(run, "accurate sensor"))
    for regime in ("seed, seed's model", "accurate sensor"):
        assert regime_row(run, regime)["coin"] < 0.01, regime
    assert 0.01 < regime_row(run, "seed, matched model")["coin"] < 0.1
