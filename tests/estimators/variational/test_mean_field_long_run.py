"""The variational smoother's long-run path (``long_run``): the mean field's mean steps by conjugate gradients
preconditioned with the last factorisation, and the precision update and mean step judged together by one
sampled evaluation. Here on a 400-step circuit with ``long_run=200`` (the default, 5000, leaves it off)."""
import numpy as np
import pytest

import slamedu as se


@pytest.fixture(scope="module")
def circuit_fits():
    world = se.scenarios.circuit(400, 20, seed=0)
    data = se.simulate(world, seed=0)
    fit = lambda **kw: se.VariationalSmoother(world.model(), family="mean-field", progress=False, **kw).run(data)  # noqa: E731
    return {"long": fit(long_run=200), "plain": fit(long_run=None), "default": fit()}


def test_the_long_run_path_reaches_the_plain_fit_with_fewer_factorisations_and_evaluations(circuit_fits):
    long, plain = circuit_fits["long"], circuit_fits["plain"]
    assert long.info.long_run and not plain.info.long_run
    assert long.info.converged and plain.info.converged
    assert long.info.cg_steps > 0 and plain.info.cg_steps == 0
    assert long.info.factorisations < plain.info.factorisations
    assert long.info.evaluations[1] < plain.info.evaluations[1]  # the sampled phase's evaluations
    # the same optimum, to the stopping test's tolerance (1e-7 of the ELBO an iteration)
    assert abs(long.info.elbo - plain.info.elbo) <= 10 * 1e-7 * abs(plain.info.elbo)
    sd = np.sqrt(np.diagonal(plain.pose_covs, axis1=1, axis2=2)[:, :2])
    assert np.max(np.abs(long.poses[:, :2] - plain.poses[:, :2]) / sd) < 0.2
    np.testing.assert_allclose(long.pose_covs, plain.pose_covs, rtol=1e-3)


def test_runs_up_to_long_run_steps_are_unchanged(circuit_fits):
    default, plain = circuit_fits["default"], circuit_fits["plain"]
    assert not default.info.long_run and default.info.cg_steps == 0
    np.testing.assert_allclose(default.poses, plain.poses, rtol=0, atol=1e-12)
    np.testing.assert_allclose(default.info.elbo_history, plain.info.elbo_history, rtol=1e-12)


@pytest.mark.parametrize("value", [0, -5, 2.5])
def test_long_run_must_be_a_positive_whole_number(value):
    with pytest.raises((ValueError, TypeError), match="long_run"):
        se.VariationalSmoother(se.scenarios.seed().model(), long_run=value)
