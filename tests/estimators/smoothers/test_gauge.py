"""The long-run path of GaussNewtonSmoother: the rigid-motion (gauge) step and the stretch-by-stretch start.

The gauge step moves poses and observed landmarks by one rigid motion, which changes only the first
motion factor and the landmark priors; it must find the rigid motion that undoes a rigid motion of
the MAP, and the long-run path must reach the same MAP as the plain iteration."""
import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.smoothers.gauge import rigid_alignment
from slamedu.estimators.smoothers.gauss_newton import GaussNewtonSmoother
from slamedu.estimators.smoothers.initialisation import grown_start
from slamedu.factors import FactorGraph


@pytest.fixture(scope="module")
def world_and_data():
    world = se.scenarios.circuit(240, 60, seed=1)
    return world, se.simulate(world, seed=1)


@pytest.fixture(scope="module")
def tight_map(world_and_data):
    world, data = world_and_data
    return GaussNewtonSmoother(world.model(), tolerance=1e-14, gradient_tolerance=1e-7, max_iterations=300,
                               long_run=None, progress=False).run(data)


def _rigidly_moved(graph, x, angle, shift, centre):
    poses, landmarks = graph.unpack(np.array(x))
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    poses[:, :2] = (poses[:, :2] - centre) @ rotation.T + centre + shift
    poses[:, 2] += angle
    seen = graph.data.landmark_observed
    landmarks[seen] = (landmarks[seen] - centre) @ rotation.T + centre + shift
    return graph.pack(poses, landmarks)


def test_a_rigid_motion_changes_only_the_first_motion_factor_and_the_priors(world_and_data, tight_map):
    world, data = world_and_data
    graph = FactorGraph(world.model(), data)
    x = tight_map.info["x"]
    moved = _rigidly_moved(graph, x, 0.02, np.array([0.3, -0.2]), np.array([5.0, 7.0]))
    before, after = graph.residuals(x), graph.residuals(moved)
    T = graph.n_steps
    # each later motion factor's residual turns with the motion (its xy norm and its heading stay: the
    # circuit's motion noise is isotropic in x and y); each observation's is unchanged
    motion_before, motion_after = before[:3 * T].reshape(T, 3), after[:3 * T].reshape(T, 3)
    np.testing.assert_allclose(np.linalg.norm(motion_after[1:, :2], axis=1), np.linalg.norm(motion_before[1:, :2], axis=1),
                               atol=1e-9)
    np.testing.assert_allclose(motion_after[1:, 2], motion_before[1:, 2], atol=1e-9)
    obs = slice(3 * T, 3 * T + 2 * graph.n_obs)
    np.testing.assert_allclose(after[obs], before[obs], atol=1e-9)
    assert not np.allclose(motion_after[0], motion_before[0])


def test_the_gauge_step_undoes_a_rigid_motion_of_the_map(world_and_data, tight_map):
    world, data = world_and_data
    graph = FactorGraph(world.model(), data)
    x = tight_map.info["x"]
    moved = _rigidly_moved(graph, x, 0.02, np.array([0.3, -0.2]), np.array([5.0, 7.0]))
    assert graph.objective(moved) > graph.objective(x) + 1.0
    back = rigid_alignment(graph, moved)
    assert graph.objective(back) == pytest.approx(graph.objective(x), abs=1e-7)
    np.testing.assert_allclose(back, x, atol=1e-6)


def test_the_gauge_step_leaves_the_map_where_it_is(world_and_data, tight_map):
    world, data = world_and_data
    graph = FactorGraph(world.model(), data)
    x = tight_map.info["x"]
    np.testing.assert_allclose(rigid_alignment(graph, x), x, atol=1e-6)  # the MAP to its gradient tolerance


def test_the_long_run_path_reaches_the_same_map(world_and_data, tight_map):
    world, data = world_and_data
    plain = GaussNewtonSmoother(world.model(), long_run=None, progress=False).run(data)
    aligned = GaussNewtonSmoother(world.model(), long_run=100, progress=False).run(data)
    assert plain.info["n_aligned"] == 0 < aligned.info["n_aligned"]
    assert aligned.info["converged"]
    best = tight_map.info["objective"]
    assert aligned.info["objective"] - best <= 1e-8 * best
    np.testing.assert_allclose(aligned.poses, tight_map.poses, atol=1e-3)


def test_runs_up_to_long_run_steps_are_unchanged(world_and_data):
    world, data = world_and_data
    default = GaussNewtonSmoother(world.model(), progress=False).run(data)  # 240 steps <= 5000
    off = GaussNewtonSmoother(world.model(), long_run=None, progress=False).run(data)
    assert default.info["n_aligned"] == 0
    assert default.info["iterations"] == off.info["iterations"]
    np.testing.assert_allclose(default.info["x"], off.info["x"], rtol=0, atol=1e-12)


def test_long_run_is_checked(world_and_data):
    world, _ = world_and_data
    with pytest.raises(ValueError, match="long_run"):
        GaussNewtonSmoother(world.model(), long_run=0)


def test_the_start_built_stretch_by_stretch(world_and_data):
    """The start built stretch by stretch: each stretch's graph has only its own landmarks, and the start
    is the same as a stretch graph over the whole map would give (the priors of the others a constant)."""
    world, data = world_and_data
    model = world.model()
    x0, stages = grown_start(model, data, 40)
    assert stages == 6
    graph = FactorGraph(model, data)
    dead = graph.objective(graph.initial_guess())
    assert graph.objective(x0) < 0.5 * dead
    poses, landmarks = graph.unpack(x0)
    never = ~data.landmark_observed
    np.testing.assert_allclose(landmarks[never], np.broadcast_to(model.landmark_prior_mean, landmarks[never].shape))


def test_a_stretch_that_sees_nothing_is_dead_reckoned(world_and_data):
    """Steps 80..159 see no landmark (two whole stretches of 40): those stretches are the motion factors
    alone, which dead reckoning from the last solved pose satisfies exactly."""
    world, data = world_and_data
    keep = (data.obs_step < 80) | (data.obs_step >= 160)
    fields = {k: getattr(data, k) for k in ("start_pose", "controls", "n_landmarks", "true_poses", "true_landmarks")}
    blind = se.Dataset(**fields, obs_step=data.obs_step[keep], obs_landmark=data.obs_landmark[keep], obs_z=data.obs_z[keep])
    model = world.model()
    x0, stages = grown_start(model, blind, 40)
    assert stages == 6
    poses = FactorGraph(model, blind).unpack(x0)[0]
    np.testing.assert_allclose(poses[80:160], model.motion.rollout(poses[79], blind.controls[80:160]), atol=1e-12)


def test_a_solved_prefix_gives_a_better_start(world_and_data, tight_map):
    """With the first 100 steps solved whole (loop closures and all) before the later stretches are
    localised against their map, the start is nearer the MAP; the prefix solve is one more stage, at the
    first stretch end at or past 100 (step 120)."""
    world, data = world_and_data
    model = world.model()
    graph = FactorGraph(model, data)
    plain, plain_stages = grown_start(model, data, 40)
    solved, solved_stages = grown_start(model, data, 40, prefixes=(100,))
    assert solved_stages == plain_stages + 1
    best = tight_map.info["objective"]
    assert graph.objective(solved) - best < 0.5 * (graph.objective(plain) - best)


def test_the_long_run_path_from_dead_reckoning_reaches_the_same_map(world_and_data, tight_map, monkeypatch):
    """A 240-step run as a long run (``long_run=100``, its prefix 100 steps where the default is 1600): the
    gauge step and, from dead reckoning, the start with its prefix solved (a stage more than the
    stretches); the same MAP as the plain iteration's."""
    from slamedu.estimators.smoothers import gauss_newton

    monkeypatch.setattr(gauss_newton, "LONG_RUN_PREFIX", 100)
    world, data = world_and_data
    est = GaussNewtonSmoother(world.model(), long_run=100, incremental=40, progress=False).run(data)
    assert est.info["incremental_stages"] == 7 and est.info["converged"]
    best = tight_map.info["objective"]
    assert est.info["objective"] - best <= 1e-8 * best


def test_the_fused_stretches_give_the_same_start(world_and_data):
    world, data = world_and_data
    model = world.model()
    plain, _ = grown_start(model, data, 40)
    fast, _ = grown_start(model, data, 40, fused_stretches=True)
    np.testing.assert_allclose(fast, plain, atol=1e-6)
