"""The claims lesson 6 (filtering versus smoothing) makes, read from the lesson's own run: the numbers a
student sees. Each test names the sentence it checks."""
import re
from pathlib import Path

import numpy as np
import pytest

import slamedu as se

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "06_filtering_vs_smoothing.py"
FILTERS = ("EKF-SLAM", "FastSLAM 1.0 (N=200)")
SMOOTHERS = ("mean-field VI", "structured VI", "Gauss-Newton (Laplace)")
FLOAT = r"(-?[\d.]+(?:e[+-]?\d+)?)"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    assert not errors(notebook), errors(notebook)
    return notebook


def _row(run, label, title):
    """The numbers of the row ``label`` in the printed table that starts with ``title``."""
    text = printed(run)
    table = text[text.index(title):]
    line = next(line for line in table.splitlines()[1:] if line.startswith(label))
    return [float(v.rstrip("%")) for v in re.findall(r"-?[\d.]+(?:e[+-]?\d+)?%?", line[len(label):])]


def _summary(run, label):
    """pose, ATE, heading, map, NEES of ``label`` in the first table (dead reckoning: pose, ATE, heading)."""
    return _row(run, label, "method                      kind")


def test_smoothers_beat_filters_and_everyone_beats_dead_reckoning(run):
    """'Every method beats dead reckoning by a wide margin, and every smoother's path is closer to the truth
    than either filter's, by pose error and by ATE'; 'Mean-field VI has the same ATE [...] but a larger pose
    error'; 'Its map is no better than FastSLAM's'."""
    dead = _summary(run, "dead reckoning")
    rows = {m: _summary(run, m) for m in FILTERS + SMOOTHERS}
    for values in rows.values():
        assert values[0] < dead[0] / 4 and values[1] < dead[1] / 4
    for column in (0, 1):  # pose error, ATE
        assert max(rows[m][column] for m in SMOOTHERS) < min(rows[m][column] for m in FILTERS)
    assert rows["mean-field VI"][1] == rows["Gauss-Newton (Laplace)"][1] == rows["structured VI"][1]
    assert rows["mean-field VI"][0] > rows["Gauss-Newton (Laplace)"][0]
    assert rows["mean-field VI"][3] >= rows["FastSLAM 1.0 (N=200)"][3]
    assert number(run, r"largest gap between structured VI's and Gauss-Newton's position errors: ([\d.]+) m") <= 0.01


def test_the_maps(run):
    """'the EKF's landmarks sit furthest from the stars (its map error in the first table is more than twice
    that of Gauss-Newton and structured VI)'."""
    maps = {m: _summary(run, m)[3] for m in FILTERS + SMOOTHERS}
    assert maps["EKF-SLAM"] == max(maps.values())
    assert maps["EKF-SLAM"] > 2 * maps["Gauss-Newton (Laplace)"] and maps["EKF-SLAM"] > 2 * maps["structured VI"]


def test_error_over_time(run):
    """'below EKF-SLAM at most steps and below FastSLAM at about seven steps in ten'; 'their mean error is below
    both filters' in every quarter'; 'Mean-field VI [...] in the first quarter it is no better than the EKF'."""
    for smoother in ("structured VI", "Gauss-Newton (Laplace)"):
        below_ekf = number(run, rf"{re.escape(smoother)} below EKF-SLAM at (\d+)%") / 100
        below_fast = number(run, rf"{re.escape(smoother)} below EKF-SLAM at \d+% of the steps, below FastSLAM at (\d+)%") / 100
        assert below_ekf > 0.5 and 0.65 <= below_fast <= 0.75
        quarters = _row(run, smoother, "mean position error [m]")
        for filt in FILTERS:
            assert all(s < f for s, f in zip(quarters, _row(run, filt, "mean position error [m]")))
    mean_field = _row(run, "mean-field VI", "mean position error [m]")
    assert mean_field[0] >= _row(run, "EKF-SLAM", "mean position error [m]")[0]


def test_the_smoothers_lead_grows_and_is_largest_at_the_end(run):
    """'the smoother's lead over the EKF does not shrink as the run goes on, it grows, and it is largest at the
    end' with the ratios 1.47 (first half), 1.82 (second half), 1.96 (last quarter); the last step 2.21 m
    against 0.88 m, 'more than twice'."""
    ratios = _row(run, "EKF / Gauss-Newton", "mean position error [m]")
    assert all(np.diff(ratios) > 0)
    first = number(run, r"first half \(steps 0-\d+\) ([\d.]+)")
    second = number(run, r"second half \(steps \d+-\d+\) ([\d.]+)")
    last = number(run, r"last quarter \(steps \d+-\d+\) ([\d.]+)")
    assert 1 < first < second < last
    ekf, gn = number(run, r"last step: EKF-SLAM ([\d.]+) m"), number(run, r"last step: EKF-SLAM [\d.]+ m, Gauss-Newton ([\d.]+) m")
    assert ekf > 2 * gn


def test_relinearising_and_the_future_each_help_on_average(run):
    """'relinearising alone lowers the EKF's error, and the data that came after lower it again (not at every
    step: at a few steps the relinearising filter is no better than the EKF)'; 'At the last step the two
    Gauss-Newton columns are the same estimate'."""
    ekf = number(run, r"mean over the \d+ steps: EKF-SLAM ([\d.]+) m")
    to_t = number(run, r"GN on the data to t ([\d.]+) m")
    all_data = number(run, r"GN on all the data ([\d.]+) m")
    assert all_data < to_t < ekf
    text = printed(run)
    table = text[text.index("step t  EKF-SLAM"):text.index("mean over the")]
    rows = [[float(v) for v in line.split()] for line in table.splitlines()[1:] if line.strip()]
    no_better = [r for r in rows if r[2] >= r[1]]
    assert 1 <= len(no_better) <= len(rows) // 3
    assert rows[-1][2] == rows[-1][3]


def test_loop_closure(run):
    """'One measurement of a known landmark pulls the end of the loop onto it [...] The uncertainty of the pose
    just before the closure collapses'; the past poses move and get closer to the truth."""
    assert number(run, r"moves past poses by up to ([\d.]+) m") > 1.0
    before = number(run, r"position sd of pose \d+: ([\d.]+) m before")
    after = number(run, r"position sd of pose \d+: [\d.]+ m before, ([\d.]+) m after")
    assert after < before / 2.5
    assert number(run, r"mean error of poses 0..\d+: [\d.]+ m before, ([\d.]+) m after") < \
        number(run, r"mean error of poses 0..\d+: ([\d.]+) m before")


def test_the_structured_fit_climbs_in_two_iterations(run):
    """'the first iteration leaves the ELBO far below its end, the second brings it within a few nats of it'."""
    elbo = [float(v) for v in re.search(r"ELBO after each iteration \[nats\]: \[([^\]]*)\]", printed(run)).group(1).split(",")]
    assert elbo[0] < elbo[-1] - 100
    assert 0 <= elbo[-1] - elbo[1] <= 5


def test_gauss_newton_from_dead_reckoning_stalls(run):
    """'Started from the filter, the smoother converges in a handful of iterations to a much better answer'."""
    dead = number(run, r"Gauss-Newton from dead reckoning: pose RMSE ([\d.]+) m")
    good = number(run, r"Gauss-Newton from the EKF: +pose RMSE ([\d.]+) m")
    assert dead > 3 * good
    assert number(run, r"Gauss-Newton from the EKF: +pose RMSE [\d.]+ m after (\d+) iterations") <= 10


def _consistency(run):
    lo, hi = number(run, r"band for the mean of \d+ runs: \[([\d.]+),"), number(run, r"band for the mean of \d+ runs: \[[\d.]+, ([\d.]+)\]")
    title = "average NEES"
    return lo, hi, {m: _row(run, m, title) for m in FILTERS + SMOOTHERS}


def test_the_consistency_verdict(run):
    """'With 100 runs the band is narrow, and no estimate is below it'; Gauss-Newton 'is consistent: its mean
    NEES is in the band at 99% of the steps (3.095 on average)'; structured VI 'a little overconfident: 4.126 on
    average, above the band at 92% of the steps'; mean-field VI and FastSLAM 'overconfident by orders of
    magnitude'."""
    lo, hi, rows = _consistency(run)
    assert number(run, r"band for the mean of (\d+) runs") == 100
    # columns: average NEES, median step, % inside, % above, % below
    for values in rows.values():
        assert values[4] == 0
    gn = rows["Gauss-Newton (Laplace)"]
    assert gn[2] >= 95 and lo < gn[0] < hi
    structured = rows["structured VI"]
    assert structured[3] >= 80 and hi < structured[0] < 1.5 * hi
    for method in ("mean-field VI", "FastSLAM 1.0 (N=200)"):
        assert rows[method][0] > 100 * hi and rows[method][3] >= 95


def test_a_verdict_from_25_runs_depends_on_the_draw(run):
    """'Split the same 100 worlds into four draws of 25 [...] Gauss-Newton is in the band at 31%, 100%, 89% and
    98% of the steps, structured VI at 1%, 67%, 97% and 75%. A verdict from 25 runs depends on which 25 worlds
    were drawn'."""
    text = printed(run)
    block = text[text.index("in each draw of 25 worlds:"):]
    draws = {label: [float(v) for v in re.findall(r"(\d+)%", next(line for line in block.splitlines()
                                                                  if line.startswith(label))[len(label):])]
             for label in ("Gauss-Newton (Laplace)", "structured VI")}
    for values in draws.values():
        assert len(values) == 4 and max(values) - min(values) >= 50


def test_the_ekf_goes_wrong_at_the_first_loop_closure_in_a_few_worlds(run):
    """'EKF-SLAM is in the band at 100% of the steps before the first loop closure (step 62 or 63 in every world)
    and at none after it. A few worlds do it: in 6 of the 100 its NEES averages above 10 over the run (the worst
    299.8, against 3.238 for the median world) [...] its largest position error before the closure has a median
    of 8.0 m there, 3.6 m in the others'."""
    assert number(run, r"EKF-SLAM's mean NEES in the band: (\d+)% of steps 0-") >= 95
    assert number(run, r"EKF-SLAM's mean NEES in the band: \d+% of steps 0-\d+, (\d+)% of steps") == 0
    first = number(run, r"first loop closure of the \d+ worlds: step (\d+) to")
    assert (first, number(run, r"first loop closure of the \d+ worlds: step \d+ to (\d+)")) == (62, 63)
    ekf = next(line for line in printed(run).splitlines() if line.startswith("EKF-SLAM") and " of 100" in line)
    median_world, worst_world, bad = (float(v) for v in re.findall(r"[\d.]+(?:e[+-]?\d+)?", ekf[len("EKF-SLAM"):])[:3])
    assert 1 <= bad <= 10 and worst_world > 10 * median_world
    _, hi, _ = _consistency(run)
    assert median_world < hi
    far = number(run, r"before step \d+: median ([\d.]+) m in the \d+ worlds averaging above 10")
    others = number(run, r"worlds averaging above 10, ([\d.]+) m in the others")
    assert number(run, r"median [\d.]+ m in the (\d+) worlds averaging above 10") == bad
    assert far > 1.5 * others


def test_a_wrong_model_makes_the_ekf_overconfident(run):
    """'with the seed's assumed motion noise [...] the EKF's NEES is far above even the wide band of a single
    run, while with the matched model it sits inside it'."""
    lo, hi = number(run, r"band for one run: \[([\d.]+),"), number(run, r"band for one run: \[[\d.]+, ([\d.]+)\]")
    assert number(run, r"seed model: average NEES ([\d.]+)") > 10 * hi
    assert lo < number(run, r"matched model: average NEES ([\d.]+)") < hi


def test_a_filter_never_revises_its_past():
    """'its estimate of step 30 was reported at step 30 and is never revisited' (structure, on the lesson's world)."""
    world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
    data = se.simulate(world, seed=2)
    full = se.EKFSLAM(world.model(), progress=False).run(data)
    early = se.EKFSLAM(world.model(), progress=False).run(data.truncate(100))
    np.testing.assert_allclose(early.poses, full.poses[:100], rtol=0, atol=1e-12)
    np.testing.assert_allclose(early.pose_covs, full.pose_covs[:100], rtol=0, atol=1e-12)
