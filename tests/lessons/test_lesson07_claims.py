"""The claims lesson 7 (scaling) makes, computed. Timing-based checks use one thread and best-of-n
timings, with wide bounds: they check exponents, not speeds."""
import tracemalloc

import numpy as np
from threadpoolctl import threadpool_limits

import slamedu as se
from slamedu.estimators import Options
from slamedu.experiments.bench import SweepSizes, ekf_update_time, fit_slope, sweep
from slamedu.factors import FactorGraph


def test_ekf_update_is_quadratic_in_the_map():
    """Lesson 7: the fitted slope of the EKF update's own cost (above the same update on a tiny map) against M is about 2."""
    floor = ekf_update_time(10)
    sizes = [400, 800, 1600]
    slope = fit_slope(sizes, [ekf_update_time(m) - floor for m in sizes])
    assert 1.6 < slope < 2.6, slope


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


def test_fastslam_cost_per_extra_particle_is_roughly_constant():
    """Lesson 7: beyond a fixed cost per step, FastSLAM's time is linear in N."""
    world = se.scenarios.circuit(100, 100, seed=1)
    data = se.simulate(world, seed=1)
    counts = np.array([100, 400, 1600])
    times = []
    with threadpool_limits(limits=1):
        for n in counts:
            times.append(min(se.FastSLAM(world.model(), n_particles=int(n), seed=0, progress=False).run(data).runtime_s
                             for _ in range(3)))
    marginal = np.diff(times) / np.diff(counts)
    assert np.all(marginal > 0)
    assert 0.4 < marginal[1] / marginal[0] < 2.5
    assert times[-1] > times[0]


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
