"""The fused small-problem graph gives the generic FactorGraph's residuals, gradient and H."""
import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.smoothers.small_problem import compiled_kernels, fused
from slamedu.factors import FactorGraph


def _graph(motion="car", matched=True, wrap=True):
    world = se.scenarios.seed() if motion == "car" else se.scenarios.circuit(30, 8, seed=2, motion=motion)
    data = se.simulate(world, seed=1)
    return FactorGraph(world.model(matched=matched), data, wrap_residuals=wrap)


COMPILED = [False, True]  # numba is a dev dependency: the compiled path is tested wherever the tests run


@pytest.mark.parametrize("compiled", COMPILED)
@pytest.mark.parametrize("motion,wrap", [("car", True), ("car", False), ("velocity", True)])
def test_fused_matches_generic(motion, wrap, compiled):
    graph = _graph(motion, wrap=wrap)
    fast = fused(graph, compiled=compiled)
    assert fast is not None
    x = graph.initial_guess() + np.random.default_rng(0).normal(0.0, 0.5, graph.n_vars)
    r = graph.residuals(x)
    np.testing.assert_allclose(fast.residuals(x), r, rtol=0, atol=1e-10)
    assert fast.objective_of(fast.residuals(x)) == pytest.approx(graph.objective_of(r), rel=1e-12)
    for residuals in (fast.residuals(x), None):  # from the kept residual pass, and recomputed
        expected, got = graph.normal_equations(x, r), fast.normal_equations(x, residuals)
        assert got[0] == pytest.approx(expected[0], rel=1e-12)
        for want, have in zip(expected[1:], got[1:]):
            scale = max(np.abs(want).max(), 1.0)
            np.testing.assert_allclose(have, want, rtol=0, atol=1e-12 * scale)


def test_fused_only_for_known_models():
    graph = _graph()
    robust = graph.model.replace(obs_loss="huber")
    assert fused(FactorGraph(robust, graph.data)) is None
    linear = se.scenarios.linear()
    assert fused(FactorGraph(linear.model(), se.simulate(linear, seed=0))) is None


@pytest.mark.parametrize("compiled", COMPILED)
def test_gauss_newton_small_path_reaches_the_generic_optimum(compiled):
    """The dense path with the fused graph against the same iteration on the generic graph."""
    from slamedu.estimators.smoothers.gauss_newton_steps import Settings, optimise
    from slamedu.linalg import SlamStructure

    graph = _graph(matched=False)
    data = graph.data
    structure = SlamStructure(graph.n_steps, graph.n_landmarks, data.obs_step, data.obs_landmark)
    x0 = graph.initial_guess()
    generic = optimise(graph, structure, x0, Settings(), progress=False)[1]
    fast = optimise(fused(graph, compiled=compiled), structure, x0, Settings(), progress=False)[1]
    assert fast["iterations"] == generic["iterations"] and fast["converged"]
    np.testing.assert_allclose(fast["x"], generic["x"], rtol=0, atol=1e-9)


def test_envelope_cholesky_is_lapacks():
    for world in (se.scenarios.seed(), se.scenarios.circuit(40, 12, seed=3)):
        graph = FactorGraph(world.model(matched=True), se.simulate(world, seed=2))
        fast = fused(graph, compiled=True)
        hessian = fast.normal_equations(graph.initial_guess())[3]
        lower = np.tril(fast.lower_factor(hessian))
        np.testing.assert_allclose(lower @ lower.T, hessian, rtol=0, atol=1e-10 * np.abs(hessian).max())
        not_positive = hessian.copy()
        not_positive[5, 5] = -1.0
        assert fast.lower_factor(not_positive) is None


@pytest.mark.parametrize("strategy", ["levenberg-marquardt", "none"])
def test_other_strategies_on_the_small_path(strategy):
    from slamedu.estimators.smoothers.gauss_newton_steps import Settings, optimise
    from slamedu.linalg import SlamStructure

    graph = _graph(matched=True)
    data = graph.data
    structure = SlamStructure(graph.n_steps, graph.n_landmarks, data.obs_step, data.obs_landmark)
    settings = Settings(strategy=strategy)
    generic = optimise(graph, structure, graph.initial_guess(), settings, progress=False)[1]
    fast = optimise(fused(graph), structure, graph.initial_guess(), settings, progress=False)[1]
    assert fast["iterations"] == generic["iterations"]
    np.testing.assert_allclose(fast["x"], generic["x"], rtol=0, atol=1e-9)
