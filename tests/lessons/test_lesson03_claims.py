"""The claims lesson 3 (EKF-SLAM) makes, read from the lesson's own run: the numbers a student sees.

Each test names the sentence it backs. The run is the student's (one mode, 50 Monte Carlo runs)."""
import re
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "03_ekf.py"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    assert not errors(notebook), errors(notebook)
    return notebook


def sightings(run):
    """{step: (landmarks seen, position sd)} from the per-step table."""
    rows = re.findall(r"step\s+(\d+): landmarks seen \[([\d, ]*)\]\s+position sd ([\d.]+) m", printed(run))
    return {int(t): ([int(j) for j in seen.split(",") if j.strip()], float(sd)) for t, seen, sd in rows}


def test_the_textbook_ekf_gives_the_fast_filters_numbers(run):
    """'se.EKFSLAM ... computes the same numbers ... agree to 1e-9': on the lesson's own seed run."""
    assert number(run, r"textbook EKF vs se.EKFSLAM on the seed run: largest difference ([\d.e+-]+)") < 1e-9
    text = printed(run)
    for name in ("def predict(", "def update(", "def add_landmark(", "I_KH @ P @ I_KH.T + K @ R @ K.T"):
        assert name in text, name                      # the Joseph form is what the lesson shows
    assert '"""' not in text.split("matched model:")[0]  # the sources are shown without their docstrings


def test_the_sensor_is_1_cm_and_a_hundredth_of_a_radian_and_the_motion_a_tenth(run):
    text = printed(run)
    assert re.search(r"motion sd \(x, y, heading\) \[0\.1 0\.1 0\.1\]", text)
    assert re.search(r"sensor sd \(range, bearing\) \[0\.01 0\.01\]", text)


def test_the_seed_run_sightings_and_the_loop_closure(run):
    """'a circle of about sixteen steps. Landmark 1 is seen at steps 0 and 1, landmark 3 at steps 2 to 5,
    then landmarks 0 and 2 ... grows past 3 m. At step 14 ... sees landmark 1 again ... cuts the position
    uncertainty roughly in half, and landmark 3 at step 17 brings it below 0.5 m.'"""
    assert number(run, r"turned a full circle by step (\d+)") == 16
    steps = sightings(run)
    assert sorted(steps) == list(range(18))
    assert [t for t in steps if 1 in steps[t][0]] == [0, 1, 14, 15, 16, 17]
    assert [t for t in steps if 3 in steps[t][0]] == [2, 3, 4, 5, 17]
    assert {j for t in range(6, 14) for j in steps[t][0]} == {0, 2}   # then landmarks 0 and 2 only
    assert max(steps[t][1] for t in range(14)) > 3.0
    assert 0.35 < number(run, r"step 14 / step 13: ([\d.]+)") < 0.6
    assert steps[17][1] < 0.5 < min(steps[t][1] for t in range(1, 17))   # below 0.5 m first at step 17
    assert steps[0][1] < 0.5 and steps[13][1] > 3.0    # summary: "from above 3 m to below 0.5 m"


def test_on_the_circuit_the_loop_closure_cuts_the_pose_sd_more_than_five_fold_and_the_map_tightens(run):
    assert number(run, r"five steps later at most [\d.]+ m \(factor ([\d.]+)\)") > 5
    before = number(run, r"seen by step \d+: ([\d.]+) m before")
    after = number(run, r"m before the loop closes, ([\d.]+) m at the end")
    assert after < before


def test_the_first_landmark_is_correlated_with_the_heading_above_0_9(run):
    found = re.search(r"correlation of landmark 1 \(x, y\) with the heading: \[\s*([-\d.]+)\s+([-\d.]+)\]", printed(run))
    assert found and min(abs(float(found.group(1))), abs(float(found.group(2)))) > 0.9


def test_the_circuits_landmarks_are_correlated_about_one_half_up_to_70_m_apart(run):
    assert 0.4 <= number(run, r"landmark x coordinates after the loop: ([\d.]+)") <= 0.6
    assert number(run, r"farthest two of these landmarks are (\d+) m apart") == 70


def test_the_filter_is_about_five_times_closer_than_dead_reckoning(run):
    assert 4.5 <= number(run, r"dead reckoning [\d.]+ m \(factor ([\d.]+)\)") < 6


def test_the_nees_verdicts(run):
    """'more than fifty times the top of the band at every step'; 'within half a metre while it is off by
    more than 3 m'; 'leaves the band at step 5, passes 10 at step 11, and averages 46.6 over steps 10 to
    39'; 'consistent for the first five steps'; 'all 40 steps'; 'at least 90% of the steps (39 of 40)'."""
    assert number(run, r"smallest NEES \d+, (\d+) times the band's top") > 50
    assert number(run, r"position sd at most ([\d.]+) m") < 0.5
    assert number(run, r"position error up to ([\d.]+) m") > 3
    assert number(run, r"first step outside the band (\d+)") == 5
    assert number(run, r"first NEES above 10 at step (\d+)") == 11
    assert number(run, r"mean NEES over steps 10 to 39 ([\d.]+)") == 46.6

    def in_band(label):
        return re.search(re.escape(label) + r"\s+mean NEES\s+[\d.]+\s+steps in band\s+(\d+)/40\s+first 5 in band: (\w+)",
                         printed(run)).groups()
    assert in_band("seed model (motion sd 0.01 assumed, 0.1 true)") == ("0", "False")
    assert in_band("matched model") == ("5", "True")
    assert in_band("matched, all noise ÷10") == ("40", "True")
    assert int(in_band("matched, motion noise ÷10")[0]) == 39


def test_the_heading_sd_reaches_0_18_rad_in_the_first_lap(run):
    assert number(run, r"heading sd of the first run: at most ([\d.]+) rad") == 0.18


def test_the_capstone_runs_on_the_world_the_text_describes(run):
    """'a small world (25 steps, 8 landmarks, a sensor that sees all round)'; its checker ran."""
    assert re.search(r"the capstone's world: .*T=25 steps, M=8 landmarks", printed(run))
    assert "[EKF-SLAM end to end] not yet: not implemented yet" in printed(run)
