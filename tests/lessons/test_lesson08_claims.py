"""The claims lesson 8 (real data) makes, read from the lesson's own run: the numbers a student sees."""
import re
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "08_real_data.py"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    return notebook


def _robot(run, robot: int, pattern: str) -> float:
    """A number of the loading cell's paragraph about ``robot``."""
    block = printed(run).split(f"RecordedRun(MR.CLAM 6 robot {robot}: ")[1].split("RecordedRun(")[0]
    found = re.search(pattern, block)
    assert found, pattern
    return float(found.group(1).replace(",", ""))


def test_the_lesson_runs_without_errors(run):
    assert not errors(run)


def test_loading_reports_gaps_of_up_to_a_second_and_the_longest_blind_stretch(run):
    """'holes of up to a second'; the Vicon motion over the gaps agrees with the held command; robot 3 drives
    up to 55 s without seeing a landmark."""
    for robot in (2, 3):
        assert 0.9 < _robot(run, robot, r"longest ([\d.]+) s,") < 1.1
        assert 0.85 < _robot(run, robot, r"held command over them: ([\d.]+)") < 1.15
    assert _robot(run, 3, r"without a landmark: (\d+) s") == 55


def test_dead_reckoning_is_metres_off(run):
    """'Dead reckoning is metres off (ATE 2.08 m for robot 2, 3.17 m for robot 3)'."""
    assert number(run, r"robot 2, dead reckoning: ATE ([\d.]+) m") > 2
    assert number(run, r"robot 3, dead reckoning: ATE ([\d.]+) m") > 2


def test_plain_spread_is_pulled_out_by_the_tails_the_centre_close_to_gaussian(run):
    """The heading's plain sd is several times the core's; 63 % within one robust sd (a Gaussian: 68 %)."""
    plain, robust = number(run, r"heading residual: plain sd ([\d.]+)"), number(run, r"heading residual: .*robust ([\d.]+) rad")
    assert plain > 2.5 * robust
    assert 55 <= number(run, r"within one robust sd of the median: (\d+)%") <= 75


def test_the_noise_is_not_white(run):
    """Over 100 steps the position drifts as if the per-step noise were about five times the one-step spread;
    five sightings average out far less than five independent ones (the 5-sighting sd well above the one)."""
    horizon = re.search(r"100-step horizon\): \[([\d.]+)", printed(run)).group(1)
    one = re.search(r"one-step: \[([\d.]+)", printed(run)).group(1)
    assert 4 < float(horizon) / float(one) < 6.5
    five = re.search(r"\(5 sightings\): \[([\d.]+) ([\d.]+)\]", printed(run))
    single = re.search(r"one sighting: \[([\d.]+) ([\d.]+)\]", printed(run))
    for a, b in zip(five.groups(), single.groups()):
        assert float(a) > 1.5 * float(b)


def test_huber_fits_robot_2_and_cauchy_robot_3(run):
    for robot, loss in ((2, "huber"), (3, "cauchy")):
        line = re.search(rf"robot {robot}: gate 0.999, loss '(\w+)'.*gaussian ([-\d.]+), huber ([-\d.]+), cauchy ([-\d.]+)",
                         printed(run))
        assert line.group(1) == loss
        scores = {"gaussian": float(line.group(2)), "huber": float(line.group(3)), "cauchy": float(line.group(4))}
        assert max(scores, key=scores.get) == loss


def test_both_filters_keep_robot_2_at_about_two_decimetres(run):
    """'Both filters keep robot 2's ATE at about two decimetres (0.213 m and 0.224 m, against 2.08 m)'."""
    ekf, fast = number(run, r"EKF-SLAM: ATE ([\d.]+) m"), number(run, r"FastSLAM 1.0 \(N=100\): ATE ([\d.]+) m")
    assert 0.15 < ekf < 0.25 and 0.15 < fast < 0.25
    assert max(ekf, fast) < number(run, r"robot 2, dead reckoning: ATE ([\d.]+) m") / 5


def test_the_error_is_largest_in_the_first_two_minutes_while_the_landmarks_are_met(run):
    """'largest in the first two minutes ... (all 15 have been seen by 120 s) ... at most 0.86 m and 0.92 m
    after that'."""
    for method in ("EKF-SLAM", r"FastSLAM 1.0 \(N=100\)"):
        largest = number(run, rf"{method}: largest position error ([\d.]+) m")
        assert number(run, rf"{method}: largest position error [\d.]+ m, at (\d+) s") < 120
        assert number(run, rf"{method}: largest .*after 120 s at most ([\d.]+) m") < largest
    assert re.search(r"landmarks first seen by 120 s: 15 of 15", printed(run))


def test_ekf_overconfident_fastslam_collapsed(run):
    """EKF: NEES 7.69, 2.6 times the honest 3 (1.6 in sd), 73 % in the band; FastSLAM astronomical, one ancestor."""
    nees = number(run, r"EKF-SLAM: mean NEES ([\d.]+)")
    assert nees == pytest.approx(3 * number(run, r"EKF-SLAM: mean NEES [\d.]+, ([\d.]+) times"), abs=0.15)
    assert 5 < nees < 11
    assert 60 < number(run, r"EKF-SLAM: (\d+)% of steps inside the band") < 90
    assert number(run, r"ancestors of the final particles at step 0: (\d+)") == 1
    assert number(run, r"FastSLAM 1.0 \(N=100\)\s+filter\s+[\d.]+\s+[\d.]+\s+[\d.]+\s+[\d.]+\s+([\d.e+]+)") > 1e4


def test_the_gate_changes_little_on_robot_2(run):
    """'On robot 2 it rejects 35 of its 3,239 measurements and changes little (0.213 m with it, 0.209 m without)'."""
    assert number(run, r"EKF-SLAM: ATE [\d.]+ m, gated (\d+) of") < 0.02 * number(run, r"EKF-SLAM: .*gated \d+ of (\d+)")
    with_gate = number(run, r"robot 2, EKF-SLAM: ATE ([\d.]+) m with the gate")
    assert abs(with_gate - number(run, r"with the gate, ([\d.]+) m without")) < 0.02


def test_robot_3_needs_the_gate_and_fastslam_is_hardly_moved(run):
    """Without the gate four misread bearings keep the EKF more than a metre off for most of the rest of the run;
    the gated EKF and FastSLAM with or without the gate stay near two decimetres."""
    gated = number(run, r"robot 3, EKF-SLAM, gate 0.999\s*: ATE ([\d.]+)")
    open_ = number(run, r"robot 3, EKF-SLAM, no gate\s*: ATE ([\d.]+)")
    assert gated < 0.3 and open_ > 1.0
    for name in ("FastSLAM 1.0, gate 0.999", "FastSLAM 1.0, no gate"):
        assert number(run, rf"robot 3, {name}\s*: ATE ([\d.]+)") < 0.3
    off, after = number(run, r"above 1 m for (\d+) s"), number(run, r"above 1 m for \d+ s of the (\d+) s")
    assert off > after / 2  # "most of the next ten minutes"
    assert 9 * 60 < after < 11 * 60


def test_the_misread_bearings(run):
    """Four readings of landmark 14 (MR.CLAM subject 20), within one second (steps 1274 to 1278), 0.4 rad to the right, about 3.5 m
    away, about 3 rad off; NIS about 5,300, all gated."""
    lines = re.findall(r"step (\d+) \((\d+) s\), landmark subject (\d+) \(number (\d+) in the maps\): range ([\d.]+) m, bearing ([-+\d.]+) rad, "
                       r"off by ([-+\d.]+) rad; NIS ([\d,]+), gated: (\w+)", printed(run))
    assert len(lines) == 4
    steps = [int(line[0]) for line in lines]
    assert steps[0] == 1274 and steps[-1] == 1278
    for _, seconds, subject, index, rng, bearing, off, nis, gated in lines:
        assert subject == "20" and index == "14" and int(seconds) in (255, 256)
        assert abs(float(rng) - 3.5) < 0.1 and -0.45 < float(bearing) < -0.35
        assert abs(abs(float(off)) - 3.0) < 0.1
        assert abs(float(nis.replace(",", "")) - 5300) < 150 and gated == "True"
    assert number(run, r"the gate: NIS above ([\d.]+)") == 13.8


def test_smoothers_beat_both_filters_on_both_robots_and_converge(run):
    table = re.findall(r"^\s+([23])  (.+?)\s+([\d.]+)\s+(True|False|-)\s+[\d.]+$", printed(run), flags=re.M)
    assert len(table) == 10
    for robot in "23":
        rows = [row for row in table if row[0] == robot]
        filters = [float(r[2]) for r in rows if r[3] == "-"]
        smoothers = [float(r[2]) for r in rows if r[3] != "-"]
        assert len(filters) == 2 and len(smoothers) == 3
        assert max(smoothers) < min(filters)
        assert all(r[3] == "True" for r in rows if r[3] != "-")
    assert {r[1].strip() for r in table} == {"EKF-SLAM", "FastSLAM 1.0 (N=100)", "mean-field VI", "structured VI",
                                             "Gauss-Newton (Laplace)"}


def test_one_batch_solve_ends_in_a_worse_local_optimum(run):
    """Heading more than 1 rad off at 3,257 of 4,436 steps; one batch solve: ATE 0.92 m at a higher cost."""
    assert number(run, r"heading more than 1 rad off at ([\d,]+) of") > number(run, r"1 rad off at [\d,]+ of ([\d,]+)") / 2
    batch = number(run, r"one batch solve\s*: ATE ([\d.]+) m")
    grown = number(run, r"built up in time\s*: ATE ([\d.]+) m")
    assert batch > 5 * grown
    assert number(run, r"one batch solve\s*: .*cost ([\d,]+)") > number(run, r"built up in time\s*: .*cost ([\d,]+)")
    assert re.search(r"one batch solve\s*: ATE [\d.]+ m, converged True", printed(run))


def test_the_gaussian_loss_converges_and_bends_the_path_to_the_misread_bearings(run):
    """The Gaussian fit converged (Levenberg-Marquardt), its misread bearings' residuals are zero to the printed
    precision, its ATE (0.78 m) is seven times the robust fit's (0.11 m); started from the Cauchy fit it converges
    too, at a higher cost, ATE 0.75 m; the Cauchy fit leaves them about 3 rad off."""
    text = printed(run)
    gaussian = re.search(r"Gaussian loss: ATE ([\d.]+) m, converged (\w+) \(levenberg-marquardt, \d+ iterations\); "
                         r"the misread bearings' residuals after the fit: \[([^\]]*)\]", text)
    assert gaussian and gaussian.group(2) == "True"
    assert all(abs(float(v)) < 0.005 for v in gaussian.group(3).split())
    cauchy = re.search(r"cauchy loss: ATE ([\d.]+) m, converged True .*after the fit: \[([^\]]*)\]", text)
    assert all(abs(float(v) - 3.0) < 0.15 for v in cauchy.group(2).split())
    assert 6.5 < float(gaussian.group(1)) / float(cauchy.group(1)) < 7.5
    cold = re.search(r"Gaussian loss from dead reckoning\s*: ATE ([\d.]+) m, converged (\w+), cost ([\d,]+)", text)
    warm = re.search(r"Gaussian loss from the cauchy fit\s*: ATE ([\d.]+) m, converged (\w+), cost ([\d,]+)", text)
    assert cold.group(2) == warm.group(2) == "True"
    assert float(warm.group(3).replace(",", "")) > float(cold.group(3).replace(",", ""))
    assert float(warm.group(1)) > 5 * float(cauchy.group(1))


def test_every_exercise_has_its_checker_in_the_lesson(run):
    text = printed(run)
    for exercise in ("robust standard deviation (MAD)", "rigid alignment (Horn / Umeyama)", "one-step calibration",
                     "a calibration that transfers"):
        assert f"[{exercise}] not yet: not implemented yet" in text
