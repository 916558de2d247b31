"""The numbers lesson 04 ("The seed, reproduced and improved") quotes in its text, computed the
lesson's way (the Adam claims are in tests/estimators/variational/test_variational.py, the coverage in tests/estimators/variational/test_gaussian_vi.py)."""
import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.variational.gaussian_vi import laplace_family


def fit(model, data, initial=None, **options):
    """``(q, estimate)``: the fitted posterior object (``estimate.posterior``) and the estimate."""
    est = se.VariationalSmoother(model, progress=False, **options).run(data, initial=initial)
    return est.posterior, est


def error(est, data):
    return np.linalg.norm(est.poses[:, :2] - data.true_poses[:, :2], axis=1)


def spread(est):
    return np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))


def rmse(est, data):
    return float(np.sqrt(np.mean(error(est, data) ** 2)))


def stds(est):
    return np.sqrt(np.concatenate([np.diagonal(est.pose_covs, axis1=1, axis2=2).ravel(),
                                   np.diagonal(est.landmark_covs, axis1=1, axis2=2).ravel()]))


@pytest.fixture(scope="module")
def lesson(seed_world, seed_data):
    seed_model, matched_model = seed_world.model(), seed_world.model(matched=True)
    maps = {name: se.GaussNewtonSmoother(model, progress=False).run(seed_data)
            for name, model in (("seed", seed_model), ("matched", matched_model))}
    structured = {name: fit(model, seed_data, family="structured")
                  for name, model in (("seed", seed_model), ("matched", matched_model))}
    return seed_model, maps, structured


def test_the_map_numbers(lesson, seed_data):
    """'its median error is 9.5 of its own standard deviations'; matched 'about 0.6'."""
    _, maps, _ = lesson
    assert np.median(error(maps["seed"], seed_data) / spread(maps["seed"])) == pytest.approx(9.5, abs=0.05)
    assert np.median(error(maps["matched"], seed_data) / spread(maps["matched"])) == pytest.approx(0.6, abs=0.05)


def test_the_unwrapped_numbers(lesson, seed_data):
    """Unwrapped: from dead reckoning about 450,000 nats lower (-451,829); from the MAP the optimum is
    the wrapped one (-1,608); the seed's -1,879 is about 270 below it; Adam from dead reckoning lower still."""
    seed_model, maps, _ = lesson
    _, wrapped = fit(seed_model, seed_data)
    _, from_dr = fit(seed_model, seed_data, wrap_residuals=False)
    _, from_map = fit(seed_model, seed_data, wrap_residuals=False, initial=maps["seed"])
    assert round(from_dr.info["elbo"]) == -451829
    assert round(wrapped.info["elbo"]) == round(from_map.info["elbo"]) == -1608
    assert 265 < from_map.info["elbo"] + 1879 < 275
    _, adam = fit(seed_model, seed_data, optimizer="adam", wrap_residuals=False, max_iterations=3000)
    assert np.mean(adam.info["elbo_history"][-100:]) < from_dr.info["elbo"]


def test_the_structured_numbers(lesson, seed_data):
    """Seed's model: structured / Laplace std median 0.62, at least 0.56; its sampled ELBO about
    2 nats above the Laplace Gaussian's; the mean field's stds about ten times smaller than Laplace's."""
    seed_model, maps, structured = lesson
    smoother, est = structured["seed"]
    ratio = stds(est) / stds(maps["seed"])
    assert np.median(ratio) == pytest.approx(0.62, abs=0.005) and ratio.min() > 0.56
    ours, _ = smoother.sampled_elbo(n_samples=4096, seed=2)
    laplace = laplace_family(smoother.graph, maps["seed"])
    theirs, _ = smoother.graph.sampled_elbo(laplace.sample_chunks(4096, 2, 4096), laplace.entropy())
    assert 1.5 < ours - theirs < 2.5
    _, mean_field = fit(seed_model, seed_data)
    assert 0.07 < np.median(stds(mean_field) / stds(maps["seed"])) < 0.11


def test_the_matched_numbers(lesson, seed_data):
    """'the path error drops by more than half (structured VI, from 2.29 m to 0.89 m)'; structured VI's ellipses
    about five times narrower than Laplace's, its median error about 2.4 of its standard deviations."""
    _, maps, structured = lesson
    seed_est, matched = structured["seed"][1], structured["matched"][1]
    assert round(rmse(seed_est, seed_data), 2) == 2.29 and round(rmse(matched, seed_data), 2) == 0.89
    assert 0.17 < np.median(spread(matched) / spread(maps["matched"])) < 0.25
    assert np.median(error(matched, seed_data) / spread(matched)) == pytest.approx(2.4, abs=0.05)
