"""The claims lesson 10 (who is who) makes, read from the lesson's own run: the numbers a student sees."""
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "10_who_is_who.py"
NUM = r"([\d.]+)"


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    assert not errors(notebook), errors(notebook)
    return notebook


def row(run, key, table=0):
    """(precision, recall, mapped, spurious, ATE) of one association's row; table 0: the twin circuit, 1: MR.CLAM."""
    import re
    rows = re.findall(rf"^\s+{key}\s+{NUM}\s+{NUM}\s+(\d+)\s+(\d+)\s+{NUM}\s*$", printed(run), flags=re.M)
    assert len(rows) == 2, rows
    return tuple(float(v) for v in rows[table])


def test_the_data_has_clutter_and_missed_detections(run):
    """'some landmarks in view are not detected, some returns come from no landmark at all'; 'obs_landmark is -1'."""
    assert number(run, r"of landmarks, (\d+) clutter") > 0
    assert number(run, r"clutter; (\d+) of the \d+ detections missed") > 0
    assert "obs_landmark of the first returns: [-1 -1 -1 -1 -1 -1]" in printed(run)
    assert number(run, r"the gate chi2_2\(0.99\) = ([\d.]+)") == pytest.approx(9.21)


def test_nearest_neighbour_pairs_the_return_of_a_with_b_and_jcbb_does_not(run):
    """'The return of A lies closer to B's prediction than to A's (D^2 0.24 against 0.78) ... Each pairing
    passes its gate. Together they are impossible ... 31.1, far outside its gate. JCBB finds A with A and C
    with C, in 5 nodes.'"""
    import re
    text = printed(run)
    matrix = re.search(r"\[\[\s*([\d.]+)\s+([\d.]+)\s+([\d.]+)\]\s*\n\s*\[\s*([\d.]+)\s+([\d.]+)\s+([\d.]+)\]\]", text)
    a_a, a_b, _, _, _, c_c = (float(v) for v in matrix.groups())
    assert (a_b, a_a) == (0.24, 0.78) and a_b < a_a
    gate = number(run, r"the gate chi2_2\(0.99\) = ([\d.]+)")
    assert a_b < gate and c_c < gate
    assert "nearest neighbour: return of A -> B, return of C -> C" in text
    assert "JCBB: return of A -> A, return of C -> C" in text
    nn_joint = number(run, r"nearest neighbour: .*?joint D\^2 = ([\d.]+)")
    jcbb_joint = number(run, r"JCBB: .*?joint D\^2 = ([\d.]+)")
    gate4 = number(run, r"nearest neighbour: .*?chi2_4\(0.99\) = ([\d.]+)")
    assert nn_joint == 31.1 and nn_joint > 2 * gate4 and jcbb_joint < gate4
    assert number(run, r"JCBB visited (\d+) nodes of the search tree") == 5


def test_jcbb_fixes_nearest_neighbour_on_the_twin_circuit(run):
    """'Nearest neighbour associates fewer than half of its returns rightly (precision 0.397), keeps 80
    landmarks for the 40 true ones, 52 of them spurious, and its ATE is 4.619 m against 1.840 m ...
    JCBB ... precision 0.954 with 33 landmarks, 3 spurious, and an ATE of 1.814 m, as good as the known
    association on this draw. ... a median of 3 nodes a step and at most 63 (in a step of 9 returns).'"""
    known, nn, jc = row(run, "known"), row(run, "nn"), row(run, "jcbb")
    assert nn[0] == 0.397 and nn[0] < 0.5
    assert nn[2:4] == (80, 52) and nn[4] == 4.619 and known[4] == 1.840 and nn[4] > 2 * known[4]
    assert jc[0] == 0.954 and jc[2:4] == (33, 3) and jc[4] == 1.814
    assert jc[4] <= 1.05 * known[4]  # as good as the known association, on this draw
    assert known[0] == known[1] == 1.0
    assert number(run, r"JCBB's nodes per step: median (\d+)") == 3
    assert number(run, r"largest (\d+) \(that step") == 63
    assert number(run, r"that step had (\d+) returns") == 9


def test_the_other_draws_show_jcbb_more_precise_but_not_as_good_as_known(run):
    """'more precise than nearest neighbour on 4 of 5, but its ATE comes within 25 % of the known association's
    on only 1 of them (nearest neighbour on none), and on seed 1 it does worse than nearest neighbour (9.01 m
    against 3.32 m)'; 'The first draw flattered JCBB'; the summary's 'more precise on most draws ... on most
    draws the filter's error stays well above the known association's'."""
    assert number(run, r"JCBB more precise than nearest neighbour on (\d+) of 5 draws") == 4
    assert number(run, r"known association: JCBB on (\d+),") == 1
    assert number(run, r"JCBB on \d+, nearest neighbour on (\d+)") == 0
    assert number(run, r"seed 1: .*?nn ([\d.]+) m") == 3.32 and number(run, r"seed 1: .*?jcbb ([\d.]+) m") == 9.01
    known, jc = row(run, "known"), row(run, "jcbb")
    assert jc[4] <= 1.25 * known[4]  # the first draw: within 25 %, as only 1 of the 5 others
    assert jc[0] < 1.0  # 'it still makes wrong pairings'


def test_neither_search_holds_in_dense_clutter(run):
    """'nearest neighbour's precision falls to 0.308 and JCBB's to 0.324, both keep 71 and 76 spurious
    landmarks, and their ATEs (4.291 m and 5.858 m) are far above the known association's 2.443 m'."""
    value = lambda key, field: number(run, rf"2.0 clutter a step, +{key}: .*?{field} ([\d.]+)")  # noqa: E731
    assert value("nn", "precision") == 0.308 and value("jcbb", "precision") == 0.324
    assert (value("nn", "spurious"), value("jcbb", "spurious")) == (71, 76)
    known = value("known", "ATE")
    assert (value("nn", "ATE"), value("jcbb", "ATE"), known) == (4.291, 5.858, 2.443)
    assert min(value("nn", "ATE"), value("jcbb", "ATE")) > 1.5 * known
    assert value("nn", "precision") < row(run, "nn")[0] and value("jcbb", "precision") < row(run, "jcbb")[0]  # 'falls'


def test_one_wrong_pairing_is_never_taken_back(run):
    """'7.62 m (step 59), and its own position sd is 3.05 m, three times the distance between twins';
    'the same filter' before; '0.267 m apart right after it ... the smallest gap after step 76 is 0.013 m,
    and 0.061 m at the end'; 'its ATE hardly changes (1.840 m and 1.849 m)'; 'one lap is about 65 steps';
    the twin 'also mapped at the start'."""
    assert number(run, r"largest position error: ([\d.]+) m at step") == 7.62
    assert number(run, r"at step (\d+), where the filter's") == 59
    sd = number(run, r"own position sd is ([\d.]+) m")
    assert sd == 3.05 and sd >= 3 * number(run, r"the twins stand ([\d.]+) m apart")
    assert number(run, r"one lap is about (\d+) steps") == 65
    assert number(run, r"is paired with its twin \d+ \(first seen at step (\d+)\)") < 15
    assert number(run, r"equal before step \d+ \(largest gap ([\d.e+-]+) m\)") == 0.0
    after = number(run, r"\), ([\d.]+) m apart after it")
    smallest = number(run, r"smallest gap after step \d+: ([\d.]+) m")
    end = number(run, r"([\d.]+) m apart at the end")
    assert (after, smallest, end) == (0.267, 0.013, 0.061)
    assert smallest > 0.001 and after > 10 * smallest
    assert number(run, r"smallest gap after step (\d+)") == 76
    right = number(run, r"ATE: the right pairing ([\d.]+) m")
    wrong = number(run, r"the one wrong pairing ([\d.]+) m")
    assert (right, wrong) == (1.840, 1.849) and abs(wrong - right) < 0.02 * right


def test_mrclam_without_barcodes_defeats_per_step_association(run):
    """'JCBB more than doubles the error of the known-association filter here (ATE 0.507 m against 0.213 m):
    it keeps 27 landmarks for the 15 true ones, 13 of them matched to no true landmark, ... (precision 0.458).
    Nearest neighbour does worse still (0.645 m).' The summary: 'neither nearest neighbour nor JCBB tells them
    apart: the filter's error more than doubles'."""
    known, nn, jc = row(run, "known", 1), row(run, "nn", 1), row(run, "jcbb", 1)
    assert (jc[4], known[4]) == (0.507, 0.213) and jc[4] > 2 * known[4]
    assert jc[2:4] == (27, 13) and jc[0] == 0.458 and jc[0] < 0.5
    assert nn[4] == 0.645 and nn[4] > jc[4] and nn[4] > 2 * known[4]
    assert known[2] == 15 and "(15 true landmarks)" in printed(run)


def test_the_mrclam_landmarks_stand_closer_than_the_range_noise(run):
    """'each 0.18 to 0.25 m from its nearest neighbour, less than one standard deviation of the range noise
    (about 0.35 m). Even from the true pose, with the true landmarks, most returns (68 %) would pass the gate
    of their landmark's nearest neighbour too'."""
    low = number(run, r"nearest other landmark: ([\d.]+) to")
    high = number(run, r"nearest other landmark: [\d.]+ to ([\d.]+) m")
    sd = number(run, r"range noise sd ([\d.]+) m")
    assert (low, high) == (0.18, 0.25) and high < sd and sd == pytest.approx(0.35, abs=0.01)
    assert number(run, r"also passes the gate, from the true pose: (\d+)%") == 68


def test_the_exercises_start_unsolved(run):
    """The student's stubs raise NotImplementedError: the checkers say so instead of a traceback."""
    assert printed(run).count("not implemented") >= 2 or printed(run).count("not yet") >= 2


def wrong_pairing_row(run, name):
    """(right, twin, FAR, FAR/right) ATEs of one estimator in the 'one wrong pairing, four estimators' table."""
    import re
    rows = re.findall(rf"^\s*{re.escape(name)}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}\s*$", printed(run), flags=re.M)
    assert len(rows) == 1, (name, rows)
    return tuple(float(v) for v in rows[0])


GN = "Gauss-Newton (Laplace)"


def test_one_wrong_pairing_in_four_estimators(run):
    """'Paired with the twin, no estimator changes much'; 'FAR, 20.6 m away'; 'the error of EKF-SLAM grows
    5.59 times'; 'The Gauss-Newton smoother with the Gaussian loss grows 9.72 times ... though the other
    returns keep its error below the filter's'; 'With the Cauchy loss the smoother does not move at all
    (0.189 m in all three columns)'; 'FastSLAM 2.0 moves only 1.06 times'. The summary: 'multiplies the error
    of EKF-SLAM and of the Gauss-Newton smoother with the Gaussian loss several times; with the Cauchy loss
    the smoother ignores it'."""
    rows = {name: wrong_pairing_row(run, name) for name in ("EKF-SLAM", "FastSLAM 2.0", GN, f"{GN}, Cauchy loss")}
    for right, twin, _, _ in rows.values():
        assert abs(twin - right) < 0.05 * right  # the twin: no estimator changes much
    assert 15 < number(run, r"landmark FAR = \d+, first seen at step \d+, ([\d.]+) m from") < 25
    assert number(run, r"landmark FAR = \d+, first seen at step (\d+)") < 15  # 'also mapped at the start'
    ekf, fast, gauss, cauchy = rows.values()
    assert ekf[3] > 3 and gauss[3] > 3  # 'several times'
    assert gauss[2] < ekf[2]  # below the filter's
    assert max(cauchy[:3]) - min(cauchy[:3]) < 0.01 * cauchy[0] and cauchy[3] == 1.0  # does not move
    assert fast[3] < 1.2 and fast[3] < ekf[3] and fast[3] < gauss[3]  # 'moves only'
    for values in rows.values():
        assert values[3] == pytest.approx(values[2] / values[0], rel=0.01)
    # 'its weight 1/(1 + e^2/c^2) is 1.2e-04 (a residual of one standard deviation keeps 0.85)'
    weight = number(run, r"weight 1 / \(1 \+ e\^2 / c\^2\) = ([\d.e+-]+) with c")
    assert weight < 1e-3 and number(run, r"a residual of one standard deviation: ([\d.]+)") > 0.8
    assert number(run, r"the FAR pairing at the Cauchy smoother's estimate: e\^2 = (\d+)") > 1000


def test_fastslam_particles_disagree_and_resampling_settles_it(run):
    """'At step 57 the particles hold three hypotheses about the return of landmark 9, whose twin 29 stands
    1.0 m away: 11 ... 19 ... 70'; 'The weights decide at once: the 11 right particles hold 1.00 of the weight,
    the others 0.00, and after the resampling of step 57 all 100 particles descend from the 11 (... from step
    58 on, one hypothesis)'. The summary: 'resampling settles them within a few steps'."""
    text = printed(run)
    step = int(number(run, r"filter seed 1; step (\d+), the return of landmark"))
    own = number(run, r"the return of landmark (\d+) \(its twin")
    assert number(run, r"the return of landmark \d+ \(its twin: (\d+)\)") == own + 20  # a twin pair
    groups = {}
    for name in ("pair it with its own landmark", "pair it with its twin's landmark", "start a new landmark"):
        groups[name] = (number(run, rf"(\d+) particles {name}, holding"),
                        number(run, rf"\d+ particles {name}, holding ([\d.]+) of the weight"))
    assert all(count >= 5 for count, _ in groups.values())  # three hypotheses, each held by several particles
    assert sum(count for count, _ in groups.values()) == 100
    assert groups["pair it with its own landmark"][1] >= 0.95  # the weights decide at once
    own_before = number(run, r"before the step: (\d+) of the \d+ that pair it with their own")
    twin_before = number(run, r"before the step: .*?, (\d+) of the \d+ that pair it with the twin's")
    new_before = number(run, r"before the step: .*?, (\d+) of the \d+ that start a new one")
    assert own_before == groups["pair it with its own landmark"][0] and twin_before == new_before == 0  # inherited
    assert f"after the resampling of step {step}: 100 descend from those that pair it with its own landmark" in text
    settled = number(run, r"descend from those that pair it with its own landmark from step (\d+) on")
    assert settled == step + 1 and settled - step <= 5


def test_fastslam_per_particle_association_on_the_whole_run(run):
    """'the particles disagree on at least 287 of the 776 returns ... precision of 0.635, keeps 59 landmarks
    (30 spurious) and has an ATE of 3.104 m, against 1.873 m with the association known: ... the right
    hypothesis is often not among the survivors'."""
    line = r"the whole run: the particles disagree on at least (\d+) of (\d+) returns"
    assert number(run, line) > 0
    precision = number(run, r"the whole run: .*?precision ([\d.]+)")
    ate = number(run, r"the whole run: .*?ATE ([\d.]+) m against")
    known = number(run, r"the whole run: .*?against ([\d.]+) m with the association known")
    assert precision < 0.9 and ate > 1.25 * known
    assert number(run, r"the whole run: .*?landmarks \((\d+) spurious\)") > 0


def repair_row(run, name):
    """(precision, recall, mapped, spurious, ATE) of one row of the re-association table."""
    import re
    rows = re.findall(rf"^\s*{re.escape(name)}\s+{NUM}\s+{NUM}\s+(\d+)\s+(\d+)\s+{NUM}\s*$", printed(run), flags=re.M)
    assert len(rows) == 1, (name, rows)
    return tuple(float(v) for v in rows[0])


def test_the_smoother_repairs_a_mostly_right_filter(run):
    """'the smoother re-associated 3 times, changing 60, 1 and then 0 returns, and stopped: converged. Its
    precision rises to 0.968 and its recall to 0.954. Of the filter's 25 wrong pairings it pairs 16 rightly
    ...'; 'The ATE falls from 1.814 m to 0.286 m, most of it from smoothing alone: on the filter's
    associations kept as they are the smoother reaches 0.299 m, and the re-association takes it to 0.286 m,
    against 0.188 m with the association known.' The summary: 'repairs most of a mostly right filter's wrong
    pairings and raises precision and recall'."""
    import re
    ekf, gn = repair_row(run, "EKF-SLAM (JCBB)"), repair_row(run, f"{GN}, re-associated")
    assert ekf[0] > 0.9  # mostly right
    assert gn[0] > ekf[0] and gn[1] > ekf[1]
    changes = re.search(r"re-associations: (\d+), changing \[([\d, ]+)\] returns \(converged: (\w+)\)", printed(run))
    rounds, counts = int(changes.group(1)), [int(v) for v in changes.group(2).split(",")]
    assert rounds >= 2 and len(counts) == rounds and counts[-1] == 0 and changes.group(3) == "True"
    wrong = number(run, r"the filter's wrong pairings: (\d+);")
    repaired = number(run, r"the smoother pairs (\d+) of them rightly")
    assert repaired > 0.5 * wrong
    # 'On the laps after the first ... the filter made 13 wrong pairings, and the smoother pairs 7 of them rightly
    # (its own wrong pairings there: 8): the loop closures that a filter got wrong ..., repaired'
    later_wrong = number(run, r"on the laps after the first: the filter's wrong pairings (\d+)")
    later_repaired = number(run, r"on the laps after the first: .*?of which the smoother pairs (\d+) rightly")
    later_own = number(run, r"the smoother's own wrong pairings there (\d+)")
    assert later_repaired > 0.5 * later_wrong and later_own < later_wrong
    kept = number(run, rf"{re.escape(GN)}: ATE ([\d.]+) m on the filter's associations kept")
    known = number(run, r"on the filter's associations kept, ([\d.]+) m with the association known")
    assert known <= gn[4] <= kept < ekf[4]
    assert ekf[4] - kept > kept - gn[4]  # most of it from smoothing alone


def test_the_smoother_cannot_repair_a_lost_filter(run):
    """'On the confused draw the re-association repairs nothing: precision 0.315 becomes 0.295 and the ATE
    9.013 m becomes 9.258 m'; 'where EKF-SLAM with JCBB reached a precision of 0.32'."""
    value = lambda name, field: number(run, rf"seed 1, {name}: .*?{field} ([\d.]+)")  # noqa: E731
    import re
    ekf, gn = re.escape("EKF-SLAM (JCBB)"), re.escape(f"{GN}, re-associated")
    assert value(ekf, "precision") < 0.5 and value(gn, "precision") <= value(ekf, "precision") + 0.02
    assert value(gn, "ATE") >= 0.9 * value(ekf, "ATE") > 5.0
    assert number(run, r"seed 1: .*?jcbb [\d.]+ m \(precision ([\d.]+)\)") == pytest.approx(value(ekf, "precision"),
                                                                                          abs=0.006)
