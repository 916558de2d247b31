"""The claims lesson 2 (the world) makes, read from the lesson's own run: the numbers a student sees."""
import re
from pathlib import Path

import numpy as np
import pytest

import slamedu as se
from lesson_runs import executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "02_world.py"
FLOAT = r"([-\d.e+]+)"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    return notebook


def test_the_car_drives_two_and_a_half_laps(run):
    """'one lap every 16.1 steps ... about two and a half laps (2.5)'; 'At 5 m per step'."""
    assert number(run, r"a full circle takes ([\d.]+) steps") == 16.1
    assert number(run, r"40 steps are ([\d.]+) laps") == 2.5
    assert number(run, r"first control \(speed m/s, steering rad\): \[([\d.]+)") == 5.0


def test_the_noise_and_the_sensors_reach(run):
    """'standard deviation 0.1 m, 0.1 m and 0.1 rad'; '0.01 m and 0.01 rad'; '1 m and 50 m', '±0.3π (±54°)';
    '3.2 - 2π = -3.08'."""
    found = re.search(r"simulated noise sd: pose \[([\d. ]+)\]\s+range/bearing \[([\d. ]+)\]", printed(run))
    assert found
    assert [float(v) for v in found.group(1).split()] == [0.1, 0.1, 0.1]
    assert [float(v) for v in found.group(2).split()] == [0.01, 0.01]
    sensor = se.scenarios.seed().sensor
    assert sensor.min_range == 1.0 and sensor.max_range == 50.0
    assert np.isclose(sensor.max_bearing, 0.3 * np.pi) and np.isclose(sensor.min_bearing, -0.3 * np.pi)
    assert round(np.degrees(0.3 * np.pi)) == 54
    assert round(se.wrap_angle(3.2), 2) == -3.08


def test_from_the_start_only_the_landmark_at_20_0_is_visible(run):
    text = printed(run)
    visible = re.findall(r"landmark (\d): range .*visible: (True|False)", text)
    assert visible == [("0", "False"), ("1", "True"), ("2", "False"), ("3", "False")]
    assert re.search(r"\[ 20\.\s+0\.\]", text)            # landmark 1 is at (20, 0)
    bearings = [float(b) for b in re.findall(r"bearing\s+([-\d.]+) deg, visible: False", text)]
    assert all(abs(b) > 54 for b in bearings)              # the others are outside the ±54° cone


def test_one_or_two_landmarks_at_a_time_and_none_at_step_6(run):
    assert number(run, r"at most (\d+) landmarks in one step") == 2
    assert re.search(r"no landmark at steps \[6\]", printed(run))


def test_dead_reckoning_on_the_seed_run(run):
    """'4.1 m from the truth' after ten steps (metres off within ten steps); 18.3 m after 26 steps, 3.5 m
    after 38."""
    assert number(run, r"dead reckoning is ([\d.]+) m off after 10 steps") == 4.1
    assert number(run, r"([\d.]+) m at worst \(after 26 steps\)") == 18.3
    assert number(run, r"back to ([\d.]+) m after 38 steps") == 3.5
    assert number(run, r"start: .*, ([\d.]+) m from the truth") == pytest.approx(4.1, abs=0.05)


def test_the_heading_error_is_a_random_walk(run):
    """'within 8 % of 0.1 sqrt(t) at every step (0.679 against 0.632 rad after forty steps)'; '0.3 rad (what
    dead reckoning has after about ten steps)'."""
    assert number(run, r"largest departure from 0.1 sqrt\(t\) over the 40 steps: (\d+)%") <= 8
    assert number(run, r"heading error RMS after 40 steps is ([\d.]+) rad") == 0.679
    assert number(run, r"0.1 \* sqrt\(40\) = ([\d.]+) rad") == 0.632
    assert number(run, r"heading error RMS after 10 steps: ([\d.]+) rad") == pytest.approx(0.3, abs=0.05)


def test_the_position_error_grows_faster_than_a_random_walk_and_in_stages(run):
    """'0.45 m after ten steps ... already 6.2 m'; '+0.03 m' and '−0.08 m' once a lap; '11.8 m after forty
    steps'; 'After the first lap it never falls below 7.1 m'."""
    alone = number(run, r"would leave sqrt\(2 \* 0.01 \* 10\) = ([\d.]+) m")
    rms10 = number(run, r"position error RMS after 10 steps: ([\d.]+) m")
    assert alone == 0.45 and rms10 == 6.2 and rms10 > 10 * alone
    first, second = (number(run, rf"changes by {FLOAT} m from 13 to 19"), number(run, rf"by {FLOAT} m from 29 to 35"))
    assert (first, second) == (0.03, -0.08)
    rms = re.search(r"after 10, 20, 30, 40 steps: \[([\d., ]+)\]", printed(run)).group(1)
    rms = [float(v) for v in rms.split(",")]
    assert rms[-1] == 11.8 and rms == sorted(rms)
    for change in (first, second):                         # barely moves, against the metres between stages
        assert abs(change) < 0.1 * (rms[-1] - rms[0])
    assert number(run, r"smallest value after the first lap \(16 steps\) is ([\d.]+) m") == 7.1


def test_the_landmark_is_wider_across_the_ray(run):
    """'0.155 m across the ray and 0.010 m along it, 15 times narrower'."""
    assert number(run, r"sd along the ray ([\d.]+) m") == 0.010
    assert number(run, r"across it ([\d.]+) m") == 0.155
    assert number(run, r"\((\d+) times wider across\)") == 15


def test_the_ellipse_misses_the_bend_of_the_banana(run):
    """'holds 68 % ... where a Gaussian's 2σ ellipse holds 86 %'; along the arc '0.96 of its own sd' (right);
    across it '2.11 times wider'; '97 %' of the outside samples on the car's side."""
    assert number(run, r"= (\d+)% of its samples") == 86
    assert number(run, r"this one holds (\d+)%") == 68
    along = number(run, r"([\d.]+) along its long axis")
    across = number(run, r"([\d.]+) across it; of the samples")
    assert along == 0.96 and abs(along - 1) < 0.1          # the spread along the arc is right
    assert across == 2.11 and across > 2                   # across the ellipse the bend shows
    assert number(run, r"(\d+)% lie on the car's side") == 97


def test_the_jacobian_check_passes_the_right_one_and_locates_the_slip(run):
    text = printed(run)
    right = re.search(rf"Jacobian agrees with finite differences: largest difference {FLOAT}", text)
    wrong = re.search(rf"Jacobian DIFFERS .*largest difference {FLOAT} at output (\d), input (\d) "
                      r"\(yours 1, numeric -1\)", text)
    assert right and float(right.group(1)) < 1e-6          # agrees to rounding
    assert wrong and float(wrong.group(1)) == 2.0 and wrong.group(3) == "2"   # d(bearing)/d(heading)


def test_gauss_newton_on_one_pose(run):
    """'falls from 158,195 to 1.445 after two steps and to 1.444 after three, and then stops changing'; the
    steps shrink from 3.9 to 0.19, 2.6e-4 and 1.9e-8, each about the square of the one before or smaller,
    until rounding stops it near 1e-12; 1.444 inside (0.57 to 5.54)."""
    text = printed(run)
    costs = [float(c.replace(",", "")) for c in re.findall(r"iteration \d: cost ½‖r‖² = +([\d,.]+)", text)]
    steps = [float(s) for s in re.findall(r"iteration \d: .*, step ([\d.e+-]+)", text)]
    assert round(costs[0]) == 158195 and round(costs[2], 3) == 1.445 and round(costs[3], 3) == 1.444
    assert all(abs(c - costs[3]) < 1e-3 for c in costs[3:])
    assert steps[:4] == [3.9, 0.19, 2.6e-4, 1.9e-8]
    for before, after in zip(steps[:3], steps[1:4]):
        assert after <= before ** 2                        # quadratic convergence
    assert 1e-13 < steps[-1] < 1e-11
    minimum = number(run, r"minimum: .*cost ([\d.]+),")
    low, high = number(run, r"between ([\d.]+) and"), number(run, r"between [\d.]+ and ([\d.]+)")
    assert (low, high) == (0.57, 5.54) and low < minimum < high and round(minimum, 3) == 1.444


def test_the_laplace_covariance_matches_the_spread_of_500_solutions(run):
    """'agree to within 3.9 %, about what 500 draws can resolve (... uncertain by 3.2 %)'."""
    disagreement = number(run, r"largest disagreement ([\d.]+)%")
    resolution = number(run, r"1/sqrt\(2 × 499\) = ([\d.]+)%")
    assert disagreement == 3.9 and resolution == 3.2 and disagreement < 2 * resolution


def test_the_seed_runs_least_squares_is_sparse(run):
    """'almost every entry of J and of JᵀJ is zero (2.6 % and 8.2 % are not)'."""
    assert number(run, r"J is 224 × 128: ([\d.]+)% of its entries") == 2.6
    assert number(run, r"([\d.]+)% of those of JᵀJ") == 8.2


def test_the_textbook_loop_and_the_fast_smoother_reach_the_same_optimum(run):
    """'The textbook loop took 40 iterations ... here it took 26 ... the same optimum, to about a micrometre'."""
    assert number(run, r"textbook Gauss-Newton: (\d+) iterations, converged") == 40
    assert number(run, r"GaussNewtonSmoother: +(\d+) iterations, converged: True") == 26
    poses = number(run, rf"largest difference: {FLOAT} m in the poses")
    landmarks = number(run, rf"m in the poses, {FLOAT} m in the landmarks")
    assert max(poses, landmarks) < 5e-6


def test_pose_rmse_and_ate(run):
    """'Turning the truth by 2° costs 0.593 m of pose RMSE and nothing of ATE'; Gauss-Newton 0.904 m against
    0.135 m, '98 %' removed, turned by 3.0°; dead reckoning's ATE 6.699 m; the ATE never larger."""
    assert number(run, r"turned by 2°: +pose RMSE ([\d.]+) m") == 0.593
    assert number(run, rf"turned by 2°: +pose RMSE [\d.]+ m, ATE {FLOAT} m") < 1e-9
    rows = {name: (float(rmse), float(ate)) for name, rmse, ate in
            re.findall(r"^(dead reckoning|Gauss-Newton) +pose RMSE ([\d.]+) m, ATE ([\d.]+) m", printed(run), re.M)}
    assert rows == {"dead reckoning": (9.376, 6.699), "Gauss-Newton": (0.904, 0.135)}
    assert all(ate <= rmse for rmse, ate in rows.values())
    assert number(run, r"pose_rmse ([\d.]+) m, ate") == 0.904 and number(run, r"m, ate ([\d.]+) m;") == 0.135
    assert number(run, r"the alignment removes (\d+)% of its squared error") == 98
    assert number(run, r"turns Gauss-Newton's path by ([\d.]+)°") == 3.0


def test_one_measurement_leaves_a_circle_of_poses():
    """'a whole circle of poses remains': every pose of the lesson's circle (heading from the bearing)
    explains the measurement exactly."""
    world = se.scenarios.seed()
    sensor, landmark, pose = world.sensor, world.landmarks[1], se.simulate(world, seed=0).true_poses[0]
    r, bearing = sensor.h(pose, landmark)
    around = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    positions = landmark + r * np.column_stack([np.cos(around), np.sin(around)])
    headings = np.arctan2(landmark[1] - positions[:, 1], landmark[0] - positions[:, 0]) - bearing
    z = sensor.h(np.column_stack([positions, headings]), landmark)
    assert np.allclose(z[:, 0], r) and np.allclose(se.wrap_angle(z[:, 1] - bearing), 0, atol=1e-12)


def test_the_first_gauss_newton_step_jumps_most_of_the_way(run):
    """'already jumps from 4.14 m off to 0.25 m; the second to 0.008 m'."""
    assert number(run, r"start: .*, ([\d.]+) m from the truth") == 4.14
    assert number(run, r"after the first step the car is ([\d.]+) m from the truth") == 0.25
    assert number(run, r"after the second ([\d.]+) m") == 0.008


def test_the_textbook_loop_converges_linearly_along_the_turn_about_the_start(run):
    """'stopped changing by iteration 10 (44.5164, then 44.5163)'; steps shrink by '0.52 each time' instead of
    squaring; 'smallest eigenvalue is 0.0083 against a largest of 145,003', '|cos| 0.95' with the turn about
    the start; the cost '44.5, against 1.444'; 'the true Hessian ... 0.0067 where JᵀJ says 0.0083'; theory
    predicts '0.52, as measured'."""
    text = printed(run)
    costs = {int(i): float(c.replace(",", "")) for i, c in re.findall(r"iteration +(\d+): cost +([\d,.]+), step", text)}
    steps = {int(i): float(s) for i, s in re.findall(r"iteration +(\d+): cost +[\d,.]+, step ([\d.e+-]+)", text)}
    assert costs[10] == 44.5164 and all(costs[i] == 44.5163 for i in (20, 30, 40))
    measured = number(run, r"each step is ([\d.]+) times the one before")
    assert measured == 0.52
    for before, after in ((20, 30), (30, 40)):              # linear: a constant factor each iteration
        assert steps[after] / steps[before] == pytest.approx(measured ** 10, rel=0.5)
    assert measured > 1000 * steps[20]                     # squaring would shrink 3e-5 by 3e-5 in one step
    assert number(run, r"eigenvalues of JᵀJ: smallest ([\d.]+)") == 0.0083
    assert number(run, r"largest ([\d,]+); \|cos\|") == 145003
    assert number(run, r"a turn about the start: ([\d.]+)") == 0.95
    assert number(run, r"the true Hessian ([\d.]+);") == 0.0067
    assert number(run, r"smallest eigenvalue: JᵀJ ([\d.]+),") == 0.0083
    assert number(run, r"\(Hessian − JᵀJ\): ([\d.]+)") == measured
