"""The claims lesson 7 (scaling) makes: read from the lesson's own run where it prints them, computed
here where they are structure. No test times anything: exponents are counted (entries changed, bytes
allocated, non-zeros), never clocked."""
import tracemalloc
from pathlib import Path

import numpy as np

import slamedu as se
from slamedu.estimators import Options
from slamedu.experiments.bench import SweepSizes, ekf_update_entries, fit_slope, sweep
from slamedu.factors import FactorGraph

from lesson_runs import executed, number

LESSON = Path(__file__).parents[2] / "lessons" / "07_scaling.py"


def test_ekf_update_changes_every_entry_of_the_covariance():
    """Lesson 7: one update changes all (3 + 2M)^2 entries of P, so its cost is O(M^2) per observation
    (the exponent counted, not timed), in the lesson's own run and here."""
    nb, _ = executed(LESSON)
    for m in (100, 200, 400, 800):
        changed = number(nb, rf"M = +{m}: one update changes +([\d,]+) entries", 1)
        assert changed == (3 + 2 * m) ** 2, (m, changed)
    sizes = [50, 100, 200]
    assert 1.9 < fit_slope(sizes, [ekf_update_entries(m) for m in sizes]) < 2.0


def test_ekf_memory_is_the_covariance():
    """Lesson 7: the peak memory allocated at M = 800 is 8 (3 + 2M)^2 bytes, the covariance, and little more."""
    world = se.scenarios.circuit(20, 800, seed=1)
    data = se.simulate(world, seed=1)
    tracemalloc.start()
    se.EKFSLAM(world.model(), progress=False).run(data)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    formula = 8 * 1603**2 / 2**20
    assert formula < peak < 1.5 * formula, (peak, formula)


def test_fastslam_memory_is_linear_in_the_particles():
    """Lesson 7: FastSLAM's peak memory grows like N (printed slope), and at N = 1600 it is about twice the
    particles' maps (resampling builds the new set beside the old)."""
    nb, _ = executed(LESSON)
    assert 0.9 < number(nb, r"memory grows like N\^([\d.]+)") < 1.1
    peaks = number(nb, r"peak MiB at N = 100, 400, 1600: \[[\d.]+, [\d.]+, ([\d.]+)\]")
    maps = number(nb, r"the maps of 1600 particles: ([\d.]+) MiB")
    assert 1.5 * maps < peaks < 3 * maps, (peaks, maps)


def test_information_matrix_nonzeros_grow_linearly_in_t():
    """Lesson 7: the non-zeros of J^T J grow like T^1 while the dense matrix grows like T^2."""
    sizes, nonzeros = [250, 500, 1000, 2000], []
    for n_steps in sizes:
        world = se.scenarios.circuit(n_steps, 50, seed=1)
        graph = FactorGraph(world.model(), se.simulate(world, seed=1))
        nonzeros.append(graph.information(graph.initial_guess()).nnz)
    assert 0.95 < fit_slope(sizes, nonzeros) < 1.05


def test_chains_get_worse_conditioned_but_second_order_iterations_stay_flat():
    """Lesson 7: the scaled condition number grows with T; second-order fits take about ten iterations."""
    condition = []
    for n_steps in (50, 100, 200, 400):
        world = se.scenarios.circuit(n_steps, 20, seed=1)
        data = se.simulate(world, seed=1)
        model = world.model()
        best = se.GaussNewtonSmoother(model, progress=False).run(data, initial=se.EKFSLAM(model, progress=False).run(data))
        curvature = se.FactorGraph(model, data).information(best.info["x"]).toarray()
        scale = 1 / np.sqrt(np.diag(curvature))
        eigenvalues = np.linalg.eigvalsh(curvature * scale[:, None] * scale[None])
        condition.append(eigenvalues.max() / eigenvalues.min())
    assert np.all(np.diff(condition) > 0) and condition[0] > 1e4
    rows = sweep(["vi-mean-field", "gauss-newton"], SweepSizes(steps=(150, 300, 600), landmarks=(40,),
                                                               fixed_steps=100, fixed_landmarks=30),
                 Options(progress=False), progress=False)
    assert all(r["iterations"] <= 20 for r in rows)


def test_plain_gauss_newton_rises_where_dogleg_and_levenberg_marquardt_do_not():
    """Lesson 7: on the seed world (matched model, from dead reckoning) plain Gauss-Newton's objective
    rises at some iterations, dogleg's and Levenberg-Marquardt's never do, dogleg rejects a step, and
    all three reach one optimum."""
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    runs = {strategy: se.GaussNewtonSmoother(world.model(matched=True), strategy=strategy, progress=False).run(data)
            for strategy in ("none", "levenberg-marquardt", "dogleg")}
    rises = {s: np.diff(est.info["objective_history"]) > 0 for s, est in runs.items()}
    assert rises["none"].any()
    assert not rises["levenberg-marquardt"].any() and not rises["dogleg"].any()
    assert runs["dogleg"].info["n_rejected"] >= 1
    objectives = [est.info["objective"] for est in runs.values()]
    assert all(est.info["converged"] for est in runs.values())
    assert max(objectives) - min(objectives) <= 1e-6 * min(objectives)


def test_reusing_the_factorisation_on_the_lessons_circuit():
    """Lesson 7 (fast mode's circuit, from EKF-SLAM): every strategy reaches one objective, dogleg and
    plain Gauss-Newton take the same steps, and reusing the factorisation factorises less."""
    world = se.scenarios.circuit(1000, 60, seed=0)
    data = se.simulate(world, seed=0)
    model = world.model()
    start = se.EKFSLAM(model, progress=False).run(data)
    runs = {label: se.GaussNewtonSmoother(model, progress=False, **options).run(data, initial=start)
            for label, options in [("dogleg", {}), ("refactorised", dict(reuse_factorisation=False)),
                                   ("lm", dict(strategy="levenberg-marquardt")), ("none", dict(strategy="none"))]}
    objectives = [est.info["objective"] for est in runs.values()]
    assert max(objectives) - min(objectives) <= 1e-7 * min(objectives)
    np.testing.assert_allclose(runs["dogleg"].info["objective_history"], runs["none"].info["objective_history"])
    assert runs["dogleg"].info["n_rejected"] == 0
    assert runs["dogleg"].info["n_cg_steps"] >= 1
    assert runs["dogleg"].info["n_factorisations"] < runs["refactorised"].info["n_factorisations"]
    assert runs["refactorised"].info["n_cg_steps"] == 0
