"""The textbook mean field (slamedu.textbook.mean_field) takes the fast VariationalSmoother's natural step and
reaches its optimum.

Like for like: ``family="mean-field"``, the natural optimizer, the same seed and number of samples (so the
same antithetic draws). One step from the same (mean, precision) is the same to 1e-9. The optima agree to 1%
of the mean field's own standard deviation in every coordinate (2e-4 m here) and 1e-4 in every precision:
the textbook iterates its step to the exact fixed point, the fast smoother halves the step until its sampled
ELBO rises, and that ELBO carries a control variate (the quadratic model's sampled minus exact expectation,
zero on average, not for 16 fixed samples) whose slope in the mean its step ignores, so it stops a little
short of the fixed point.
"""
import numpy as np
import pytest

import slamedu as se
from slamedu.textbook import gauss_newton, mean_field

N_SAMPLES = 16


@pytest.fixture(scope="module")
def small_world():
    world = se.scenarios.circuit(30, 8, landmarks_in_view=4, seed=2)
    return world.model(), se.simulate(world, seed=0)


def fast(model, data, **options):
    return se.VariationalSmoother(model, family="mean-field", n_samples=N_SAMPLES, seed=0, tolerance=1e-12,
                                  progress=False, **options).run(data)


def packed(estimate):
    """The estimate's (mean, precision) as the textbook's vectors: poses first, then landmarks."""
    variances = np.concatenate([np.diagonal(estimate.pose_covs, axis1=1, axis2=2).ravel(),
                                np.diagonal(estimate.landmark_covs, axis1=1, axis2=2).ravel()])
    return np.concatenate([estimate.poses.ravel(), estimate.landmarks.ravel()]), 1.0 / variances


def difference(a, b, n_steps):
    d = a - b
    d[2:3 * n_steps:3] = se.wrap_angle(d[2:3 * n_steps:3])
    return d


def test_the_samples_are_the_fast_smoothers():
    eps = mean_field.antithetic_samples(4, 3, seed=5)
    half = np.random.default_rng(5).standard_normal((2, 3))
    np.testing.assert_array_equal(eps, np.vstack([half, -half]))


def test_one_natural_step_is_the_fast_smoothers(small_world):
    """The fast smoother stopped after its phase 1 (the MAP, precision diag(J^T J)) and one iteration later:
    the textbook step from the first gives the second (the full step was accepted)."""
    model, data = small_world
    before = fast(model, data, max_iterations=1000)
    phase1 = before.info.sampled_from - 1
    start, after = fast(model, data, max_iterations=phase1), fast(model, data, max_iterations=phase1 + 1)
    mu, lam = packed(start)
    expected_mu, expected_lam = packed(after)
    assert np.max(np.abs(expected_mu - mu)) > 1e-3  # the step moves the mean: a real comparison
    eps = mean_field.antithetic_samples(N_SAMPLES, len(mu), seed=0)
    new_mu, new_lam = mean_field.natural_step(mu, lam, eps, data, model)
    np.testing.assert_allclose(difference(new_mu, expected_mu, data.n_steps), 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(new_lam, expected_lam, rtol=1e-9)


def test_the_textbook_mean_field_reaches_the_fast_smoothers_optimum(small_world):
    model, data = small_world
    mu, variances, iterations = mean_field.mean_field(data, model, n_samples=N_SAMPLES, seed=0)
    assert 1 < iterations < 50
    estimate = fast(model, data)
    assert estimate.info.converged
    fast_mu, fast_lam = packed(estimate)
    gap = np.abs(difference(fast_mu, mu, data.n_steps)) / np.sqrt(variances)
    assert gap.max() < 0.01                               # 1% of the mean field's sd, every coordinate
    np.testing.assert_allclose(1.0 / variances, fast_lam, rtol=1e-4)
    # the mean field is narrower than the Laplace approximation's marginals, never wider
    poses, landmarks, _ = gauss_newton.gauss_newton(data, model)
    _, J = gauss_newton.residuals_and_jacobian(np.concatenate([poses.ravel(), landmarks.ravel()]), data, model)
    assert np.all(variances < np.diag(np.linalg.inv(J.T @ J)) * 1.01)
    # the same ELBO (the textbook's sampled one, no control variate) at the two optima, to 1e-4 nats
    eps = mean_field.antithetic_samples(N_SAMPLES, len(mu), seed=0)
    at_textbook = mean_field.elbo(mu, 1.0 / variances, eps, data, model)
    at_fast = mean_field.elbo(mu + difference(fast_mu, mu, data.n_steps), fast_lam, eps, data, model)
    assert at_fast == pytest.approx(at_textbook, abs=1e-4)


def test_bad_input_names_the_field(small_world):
    model, data = small_world
    with pytest.raises(ValueError, match="n_samples: expected an even number"):
        mean_field.antithetic_samples(3, 10)
    with pytest.raises(TypeError, match="model: expected a SlamModel"):
        mean_field.mean_field(data, "model")
    with pytest.raises(RuntimeError, match="max_iterations: the mean field did not converge in 1"):
        mean_field.mean_field(data, model, max_iterations=1)
