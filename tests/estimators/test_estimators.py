"""What every registered estimator must do, checked once for all of them (and for any added later).

Shapes and kinds of the result, the same numbers for the same seed, clear errors for a bad model,
bad data or a bad warm start, and an unseen landmark that keeps its prior.
"""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu.estimators import registry

SPECS = registry.specs()
OPTIONS = registry.Options(n_particles=30, seed=0, progress=False)


@pytest.fixture(scope="module")
def world_and_data():
    """A short circuit in which landmark 0 is never measured (its observations removed)."""
    world = se.scenarios.circuit(100, 10, seed=1, motion_std=(0.1, 0.1, 0.02))  # dead reckoning drifts 7 m
    data = se.simulate(world, seed=1)
    keep = data.obs_landmark != 0
    data = dataclasses.replace(data, obs_step=data.obs_step[keep], obs_landmark=data.obs_landmark[keep],
                               obs_z=data.obs_z[keep])
    assert not data.landmark_observed[0] and data.landmark_observed[1:].any()
    return world, data


@pytest.fixture(scope="module")
def results(world_and_data):
    world, data = world_and_data
    return {spec.name: spec.build(world.model(), OPTIONS).run(data) for spec in SPECS}


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_result_shapes_kind_and_label(spec, world_and_data, results):
    _, data = world_and_data
    est = results[spec.name]
    T, M = data.n_steps, data.n_landmarks
    assert est.kind == spec.kind
    assert isinstance(est.method, str) and est.method
    assert est.poses.shape == (T, 3) and est.pose_covs.shape == (T, 3, 3)
    assert est.landmarks.shape == (M, 2) and est.landmark_covs.shape == (M, 2, 2)
    for covs in (est.pose_covs, est.landmark_covs):
        assert np.all(np.isfinite(covs))
        np.testing.assert_allclose(covs, np.swapaxes(covs, 1, 2), atol=1e-9)
        assert np.all(np.linalg.eigvalsh(covs) > 0)
    assert np.all(np.abs(est.poses[:, 2]) <= np.pi)
    assert est.runtime_s > 0
    dead_reckoning = se.metrics.dead_reckoning_summary(data)["pose_rmse"]
    assert se.metrics.summary(est, data)["pose_rmse"] < dead_reckoning


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_same_options_same_numbers(spec, world_and_data, results):
    world, data = world_and_data
    again = spec.build(world.model(), OPTIONS).run(data)
    for field in ("poses", "pose_covs", "landmarks", "landmark_covs"):
        # the same numbers, to rounding (BLAS may take another kernel for another memory alignment)
        np.testing.assert_allclose(getattr(again, field), getattr(results[spec.name], field), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_an_unseen_landmark_keeps_its_prior(spec, world_and_data, results):
    world, _ = world_and_data
    model = world.model()
    est = results[spec.name]
    np.testing.assert_allclose(est.landmarks[0], model.landmark_prior_mean, atol=1e-6 * model.landmark_prior_std)
    np.testing.assert_allclose(est.landmark_covs[0], model.landmark_prior_cov, rtol=1e-3)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_bad_model_and_data_name_the_field(spec, world_and_data):
    world, data = world_and_data
    with pytest.raises(TypeError, match="model"):
        spec.build("not a model", OPTIONS)
    estimator = spec.build(world.model(), OPTIONS)
    with pytest.raises(TypeError, match="data"):
        estimator.run({"controls": data.controls})
    with pytest.raises(ValueError, match="n_landmarks"):
        spec.build(world.model().replace(n_landmarks=data.n_landmarks + 1), OPTIONS).run(data)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_warm_starts(spec, world_and_data, results):
    """Filters take no warm start; smoothers take an Estimate of the same size, and say when it is not."""
    world, data = world_and_data
    estimator = spec.build(world.model(), OPTIONS)
    other = results[spec.name]
    if spec.kind == "filter":
        with pytest.raises(ValueError, match="initial"):
            estimator.run(data, initial=other)
        return
    short = data.truncate(20)
    with pytest.raises(ValueError, match="initial"):
        estimator.run(short, initial=other)
    with pytest.raises(ValueError, match="initial"):
        estimator.run(data, initial="the truth")
    warm = estimator.run(data, initial=results["ekf"])
    assert se.metrics.summary(warm, data)["pose_rmse"] < se.metrics.dead_reckoning_summary(data)["pose_rmse"]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_a_run_keeps_no_state(spec, world_and_data, results):
    """``run()`` leaves the estimator as it was built: one object run on two datasets gives what two
    fresh objects give, and its configuration is unchanged."""
    world, data = world_and_data
    other = se.simulate(world, seed=2)
    estimator = spec.build(world.model(), OPTIONS)
    before = {key: value for key, value in vars(estimator).items()}
    first, second = estimator.run(data), estimator.run(other)
    assert set(vars(estimator)) == set(before)
    assert all(vars(estimator)[key] is value for key, value in before.items())
    fresh = spec.build(world.model(), OPTIONS).run(other)
    for name in ("poses", "pose_covs", "landmarks", "landmark_covs"):
        np.testing.assert_allclose(getattr(first, name), getattr(results[spec.name], name), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(getattr(second, name), getattr(fresh, name), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_info_is_a_typed_record_with_the_shared_fields(spec, results):
    """Every estimator's ``info`` is a :class:`RunInfo`: the same four fields with the same types,
    and it still reads like a dict."""
    from slamedu.estimators.results import RunInfo

    info = results[spec.name].info
    assert isinstance(info, RunInfo)
    assert type(info.iterations) is int and info.iterations > 0
    assert type(info.converged) is bool and isinstance(info.stop_reason, str) and info.stop_reason
    assert info.timings["total_s"] > 0 and all(type(v) is float for v in info.timings.values())
    assert info["iterations"] == info.iterations and "iterations" in info and set(dict(info)) == set(info)
    assert info.get("no such key", 7) == 7


def test_torch_threads_restores_the_setting_even_after_an_error():
    import torch

    from slamedu.estimators.base import torch_threads

    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError, match="inside"):
        with torch_threads(1):
            raise RuntimeError("inside")
    assert torch.get_num_threads() == before
