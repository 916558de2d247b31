"""The claims lesson 7 (scaling) makes, read from the lesson's own run: the numbers a student sees.
No test times anything: the lesson's exponents that the text asserts are counted (entries changed,
bytes allocated, non-zeros, factor evaluations, iterations), never clocked; where the text reads a
timing it says that it scatters, and nothing here checks one."""
import re
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "07_scaling.py"
SMOOTHERS = ("mean-field VI", "structured VI", "Gauss-Newton (Laplace)")  # the registry's labels


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    assert not errors(notebook), errors(notebook)
    return notebook


def _table(run, title, stop):
    """The rows (lists of numbers) of the printed table between ``title`` and ``stop``."""
    text = printed(run)
    start = text.index(title)
    block = text[start:text.index(stop, start)]
    return [[float(v.replace(",", "")) for v in re.findall(r"-?\d[\d,]*(?:\.\d+)?", line)]
            for line in block.splitlines()[1:] if line.strip()]


def test_the_sweep_prints_k_and_the_smoothers_iterations(run):
    """The table names each method by its label (as the figure does); 'Write k for the number of landmarks seen per step (the sweep below prints it)'; 'the iterations can
    change from one world to the next (the last column)'; second-order fits 'stay at about ten however long
    the run'."""
    assert number(run, r"observations per step k: ([\d.]+) to") > 1
    iterations = {m: [int(v) for v in re.search(rf"^{re.escape(m)} .*\[([\d, ]+)\]", printed(run), re.M).group(1).split(",")]
                  for m in SMOOTHERS}
    assert any(len(set(v)) > 1 for v in iterations.values())
    assert all(i <= 12 for v in iterations.values() for i in v)


def _mean_field_rows(run):
    rows = _table(run, "T   T + K  at the mean", "samples S of a sampled evaluation")
    return [r for r in rows if len(r) == 8]  # T, T + K, iterations (2), evaluations (2), per sampled iteration, CPU


def test_the_mean_field_iteration_taken_apart(run):
    """'Every iteration evaluates its objective at least twice [...] and more when the line search halves
    the step'; 'the "per sampled iteration" column stays between 2.3 and 2.5 (two an iteration [...] plus the
    phase's first)'; 'S(T + K) grows like T to the power printed, close to 1' (counted)."""
    rows = _mean_field_rows(run)
    assert [int(r[0]) for r in rows] == [250, 500, 1000, 2000, 4000]
    for T, factors, at_mean, sampled, mean_evaluations, sampled_evaluations, per_iteration, _ in rows:
        assert factors > T
        assert mean_evaluations >= 1 + 2 * at_mean and sampled_evaluations >= 1 + 2 * sampled
        assert per_iteration == pytest.approx(sampled_evaluations / sampled, abs=0.05)
    assert min(r[6] for r in rows) == 2.3 and max(r[6] for r in rows) == 2.5
    assert all(r[5] <= 1 + 2 * r[3] for r in rows)  # no halving spent on negligible steps
    assert 0.95 < number(run, r"S\(T \+ K\) grows like T\^([\d.]+) \(counted\)") < 1.05
    assert number(run, r"samples S of a sampled evaluation: (\d+)") > 1


def test_ekf_update_changes_every_entry_of_the_covariance(run):
    """'Every entry changes, so every entry must be computed': one update changes all (3 + 2M)^2 entries."""
    for m in (100, 200, 400, 800):
        changed = number(run, rf"M = +{m}: one update changes +([\d,]+) entries")
        assert changed == (3 + 2 * m) ** 2, (m, changed)


def test_ekf_memory_is_the_covariance(run):
    """'the covariance holds (3 + 2M)^2 numbers of 8 bytes'; 'At ten thousand landmarks the covariance alone is
    3 GiB'; the peak measured at M = 800 is that and little more."""
    assert 3000 < number(run, r"M = +10,000: the covariance takes +([\d,.]+) MiB") < 3100
    peak = number(run, r"measured at M = 800: peak ([\d.]+) MiB")
    formula = number(run, r"measured at M = 800: peak [\d.]+ MiB allocated, formula ([\d.]+) MiB")
    assert formula == pytest.approx(8 * 1603**2 / 2**20, abs=0.05)
    assert formula < peak < 1.5 * formula


def test_fastslam_memory_is_linear_in_the_particles(run):
    """'The peak is linear in N and about twice the particles' maps'."""
    assert 0.9 < number(run, r"memory grows like N\^([\d.]+)") < 1.1
    peaks = number(run, r"peak MiB at N = 100, 400, 1600: \[[\d.]+, [\d.]+, ([\d.]+)\]")
    maps = number(run, r"the maps of 1600 particles: ([\d.]+) MiB")
    assert 1.5 * maps < peaks < 3 * maps, (peaks, maps)


def test_information_matrix_nonzeros_grow_linearly_in_t(run):
    """'The non-zeros grow linearly in T while the dense matrix grows quadratically'."""
    assert 0.95 < number(run, r"non-zeros grow like T\^([\d.]+)") < 1.05
    shares = [float(v) for v in re.findall(r"non-zeros \(([\d.]+)% of the dense matrix\)", printed(run))]
    assert len(shares) == 4 and all(b < 0.6 * a for a, b in zip(shares, shares[1:]))


def test_chains_get_worse_conditioned(run):
    """'A chain of poses is badly conditioned, and more so the longer it is [...] differs by orders of
    magnitude'."""
    condition = [float(v) for v in re.findall(r"condition number of the scaled curvature ([\d.e+]+)", printed(run))]
    assert len(condition) == 4 and condition[0] > 1e4
    assert all(b > a for a, b in zip(condition, condition[1:]))


def _strategies(run, title, stop):
    text = printed(run)
    start = text.rindex("\n", 0, text.index(title)) + 1  # the header line that holds the title
    block = text[start:text.index(stop, start)]
    return {line.split()[0] if not line.startswith("dogleg, refactorised") else "refactorised": line
            for line in block.splitlines()[1:] if line.strip()}


def test_plain_gauss_newton_rises_where_dogleg_and_levenberg_marquardt_do_not(run):
    """'Plain Gauss-Newton goes up' at the iterations the table lists; 'Levenberg-Marquardt and dogleg never go
    up'; dogleg, after its rejected step, takes more iterations; 'All three end at one objective'."""
    lines = _strategies(run, "objective rose at", "T = 2000")
    assert re.search(r"\[\d+(, \d+)*\]$", lines["none"].strip())
    assert lines["levenberg-marquardt"].strip().endswith("never") and lines["dogleg"].strip().endswith("never")
    numbers = {s: [float(v) for v in re.findall(r"\d+\.?\d*", line.split(maxsplit=1)[1])] for s, line in lines.items()
               if s in ("none", "levenberg-marquardt", "dogleg")}
    assert numbers["dogleg"][1] >= 1  # rejected
    assert numbers["dogleg"][0] > max(numbers["none"][0], numbers["levenberg-marquardt"][0])
    objectives = [numbers[s][3] for s in numbers]
    assert max(objectives) - min(objectives) <= 1e-4


def test_reusing_the_factorisation_on_the_lessons_circuit(run):
    """'All four reach the same objective'; dogleg and plain Gauss-Newton 'take the same steps'; 'dogleg
    factorises 4 times and takes 3 CG steps, where refactorising every step takes 7 factorisations'."""
    lines = _strategies(run, "CG iterations", "[log-log slope]")
    values = {s: [float(v) for v in re.findall(r"\d+\.?\d*", line[32:])] for s, line in lines.items()}
    # iterations, factorisations, CG steps, CG iterations, seconds, objective
    objectives = [v[5] for v in values.values()]
    assert max(objectives) - min(objectives) <= 1e-7 * min(objectives) + 1e-4
    assert values["dogleg"][:4] == values["none"][:4]
    assert values["dogleg"][1] == 4 and values["dogleg"][2] == 3
    assert values["refactorised"][1] == 7 and values["refactorised"][2] == 0
