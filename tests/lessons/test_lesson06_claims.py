"""The claims lesson 6 (filtering versus smoothing) makes, read from the lesson's own run: the numbers a
student sees. Each test names the sentence it checks."""
import re
from pathlib import Path

import numpy as np
import pytest

import slamedu as se

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "06_filtering_vs_smoothing.py"
FASTSLAM = "FastSLAM 2.0 (N=200)"  # the default version, the label the lesson prints
FILTERS = ("EKF-SLAM", FASTSLAM)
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
    """'Every method beats dead reckoning, by at least a factor of three in pose error, and every smoother's
    path is closer to the truth than either filter's, by pose error and by ATE'; 'Mean-field VI has the same
    ATE [...] but a larger pose error'; 'Its map error, 0.959 m, is above the other two smoothers' and below
    both filters''; 'Of the two filters, FastSLAM has the larger errors here: pose 2.203 m against the EKF's
    1.113 m, map 2.717 m against 1.706 m'."""
    dead = _summary(run, "dead reckoning")
    rows = {m: _summary(run, m) for m in FILTERS + SMOOTHERS}
    for values in rows.values():
        assert values[0] < dead[0] / 3 and values[1] < dead[1] / 3
    for column in (0, 1):  # pose error, ATE
        assert max(rows[m][column] for m in SMOOTHERS) < min(rows[m][column] for m in FILTERS)
    assert rows["mean-field VI"][1] == rows["Gauss-Newton (Laplace)"][1] == rows["structured VI"][1]
    assert rows["mean-field VI"][0] > rows["Gauss-Newton (Laplace)"][0]
    mean_field_map = rows["mean-field VI"][3]
    assert all(rows[m][3] < mean_field_map for m in ("structured VI", "Gauss-Newton (Laplace)"))
    assert all(mean_field_map < rows[m][3] for m in FILTERS)
    assert rows[FASTSLAM][0] > rows["EKF-SLAM"][0] and rows[FASTSLAM][3] > rows["EKF-SLAM"][3]
    assert number(run, r"largest gap between structured VI's and Gauss-Newton's position errors: ([\d.]+) m") <= 0.01


def test_one_fastslam_run_is_one_draw_of_its_particles(run):
    """'Seed 0 is FastSLAM 2.0's worst of the eight: with other seeds its error on these data falls to 0.70 m.
    FastSLAM 1.0's spread is wider, 0.87 to 2.89 m'."""
    spread = {}
    for version in (1, 2):
        prefix = rf"FastSLAM {version}\.0 \(N=200\), particle seeds 0-7: pose RMSE "
        low, high = number(run, prefix + r"([\d.]+) to"), number(run, prefix + r"[\d.]+ to ([\d.]+) m")
        seed0 = number(run, prefix + r".*; seed 0 ([\d.]+) m")
        spread[version] = (low, high, seed0, number(run, prefix + r".*, above (\d+) of the other 7"))
    low, high, seed0, above = spread[2]
    assert above == 7 and seed0 == high and abs(seed0 - _summary(run, FASTSLAM)[0]) < 0.01
    assert spread[1][1] - spread[1][0] > high - low


def test_the_benchmark_puts_fastslam_2_ahead_on_this_circuit():
    """'`benchmarks/fastslam_versions.py` over 20 noise draws of this circuit, where FastSLAM 2.0 is ahead (its
    table is in `docs/theory/fastslam.md`)': the recorded table's row for this lesson's circuit."""
    table = (Path(__file__).parents[2] / "docs" / "theory" / "fastslam.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| lesson 6's circuit"))
    ekf, fast1, fast2, wins = row.strip("|").split("|")[1:]
    assert float(fast2.split()[0]) < float(fast1.split()[0])
    assert wins.split() == ["15", "of", "20"] and int(wins.split()[0]) > 10


def test_the_maps(run):
    """'The filters' laps fan out around the true path, FastSLAM's most, and FastSLAM's landmarks sit furthest
    from the stars (its map error in the first table is more than three times that of Gauss-Newton and
    structured VI, the EKF's more than twice)'."""
    rows = {m: _summary(run, m) for m in FILTERS + SMOOTHERS}
    maps = {m: values[3] for m, values in rows.items()}
    assert maps[FASTSLAM] == max(maps.values())
    assert rows[FASTSLAM][1] == max(values[1] for values in rows.values())  # ATE: the laps' spread
    for smoother in ("Gauss-Newton (Laplace)", "structured VI"):
        assert maps[FASTSLAM] > 3 * maps[smoother] and maps["EKF-SLAM"] > 2 * maps[smoother]


def test_error_over_time(run):
    """'below EKF-SLAM at most steps and below FastSLAM at nearly nine steps in ten (87%)'; 'their mean error is below
    both filters' in every quarter'; 'Mean-field VI [...] in the first quarter it is no better than the EKF'."""
    for smoother in ("structured VI", "Gauss-Newton (Laplace)"):
        below_ekf = number(run, rf"{re.escape(smoother)} below EKF-SLAM at (\d+)%") / 100
        below_fast = number(run, rf"{re.escape(smoother)} below EKF-SLAM at \d+% of the steps, below FastSLAM at (\d+)%") / 100
        assert below_ekf > 0.5 and 0.82 <= below_fast < 0.9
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
    magnitude (530.8 and 2.146e+09 on average [...]; in the median world 297.4 and 757.4, against the 3 of a
    consistent estimate)'."""
    lo, hi, rows = _consistency(run)
    assert number(run, r"band for the mean of (\d+) runs") == 100
    # columns: average NEES, median step, % inside, % above, % below
    for values in rows.values():
        assert values[4] == 0
    gn = rows["Gauss-Newton (Laplace)"]
    assert gn[2] >= 95 and lo < gn[0] < hi
    structured = rows["structured VI"]
    assert structured[3] >= 80 and hi < structured[0] < 1.5 * hi
    text = printed(run)
    per_world = text[text.index("median world"):]
    for method in ("mean-field VI", FASTSLAM):
        median_world = float(re.findall(FLOAT, next(line for line in per_world.splitlines()
                                                    if line.startswith(method))[len(method):])[0])
        assert rows[method][0] > 100 * hi and median_world > 30 * hi


def test_fastslam_goes_wrong_at_the_first_loop_closure(run):
    """'FastSLAM, like the EKF, changes at the first loop closure: before it its mean NEES stays within a factor
    of two of 3 (median 3.54, just above the band), after it the median step is 594'."""
    _, hi, _ = _consistency(run)
    prefix = re.escape(FASTSLAM) + r"'s mean NEES: within a factor of two of 3 at "
    assert number(run, prefix + r"(\d+)% of steps 0-") == 100
    before = number(run, prefix + r"\d+% of steps 0-\d+ \(median " + FLOAT + r"\)")
    after = number(run, prefix + r".*\), median " + FLOAT + r" over steps")
    assert hi < before < 2 * hi and after > 30 * hi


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
