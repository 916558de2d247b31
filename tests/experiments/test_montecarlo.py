"""Monte Carlo studies: per-world seeds that do not depend on the engine, and the same numbers
serially, on two processes and on a local dask cluster of two workers."""
import numpy as np
import pytest

import slamedu as se
from slamedu import cli
from slamedu.estimators.registry import Options
from slamedu.experiments.montecarlo import run_worlds, study, table, world_seeds

METHODS = ["ekf", "fastslam", "gauss-newton"]  # FastSLAM reads the estimator seed: it must travel too


@pytest.fixture(scope="module")
def world():
    return se.scenarios.circuit(n_steps=30, n_landmarks=8, seed=2)


@pytest.fixture(scope="module")
def serial(world):
    return study(world, METHODS, n_worlds=4, seed=7, options=Options(n_particles=20, progress=False), progress=False)


def _same(a, b):
    """Two studies agree to rounding, world by world (run times aside)."""
    assert [r.index for r in a] == [r.index for r in b]
    for ra, rb in zip(a, b):
        assert (ra.data_seed, ra.estimator_seed) == (rb.data_seed, rb.estimator_seed)
        for row_a, row_b in zip(ra.rows, rb.rows):
            assert row_a["method"] == row_b["method"]
            for key, value in row_a.items():
                if key == "runtime_s":
                    continue
                if isinstance(value, float):
                    assert row_b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (ra.index, row_a["method"], key)
                else:
                    assert row_b[key] == value
        for method in ra.pose_nees:
            np.testing.assert_allclose(rb.pose_nees[method], ra.pose_nees[method], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(rb.pose_errors[method], ra.pose_errors[method], rtol=1e-9, atol=1e-12)


def test_world_seeds_depend_on_the_study_seed_and_the_index_only():
    seeds = world_seeds(3, 6)
    assert seeds == world_seeds(3, 6)
    assert world_seeds(3, 4) == seeds[:4]  # a longer study extends a shorter one
    assert len(set(seeds)) == 6 and len({s for pair in seeds for s in pair}) == 12
    assert world_seeds(4, 6) != seeds
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="seed"):
            world_seeds(bad, 3)
    with pytest.raises(ValueError, match="n_worlds"):
        world_seeds(0, 0)


def test_a_study_runs_each_world_on_its_own_seeds(world, serial):
    assert [r.index for r in serial] == [0, 1, 2, 3]
    first = se.simulate(world, seed=serial[0].data_seed)
    errors = np.hypot(*(first.dead_reckoning[:, :2] - first.true_poses[:, :2]).T)
    assert serial[0].rows[0]["method"] == "dead reckoning"
    assert serial[0].rows[0]["pose_rmse"] == pytest.approx(np.sqrt(np.mean(errors ** 2)), rel=1e-9)
    rmse = [r.rows[1]["pose_rmse"] for r in serial]
    assert len(set(rmse)) == 4  # four different noise draws
    assert set(serial[0].pose_nees) == set(METHODS)
    assert serial[0].pose_errors["ekf"].shape == (world.n_steps,)


def test_two_processes_give_the_serial_numbers(world, serial):
    parallel = study(world, METHODS, n_worlds=4, seed=7, options=Options(n_particles=20, progress=False),
                     n_jobs=2, progress=False)
    _same(serial, parallel)


def test_a_local_dask_cluster_gives_the_serial_numbers(world, serial):
    from dask import distributed  # a dev dependency: installed wherever the tests run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        on_cluster = study(world, METHODS, n_worlds=4, seed=7, options=Options(n_particles=20, progress=False),
                           client=client, progress=False)
    _same(serial, on_cluster)


def test_the_runner_refuses_bad_engines():
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="n_jobs"):
            run_worlds(abs, [1, 2], n_jobs=bad, progress=False)
    with pytest.raises(ValueError, match="client"):
        run_worlds(abs, [1, 2], client=object(), progress=False)
    assert run_worlds(abs, [-1, 2, -3], progress=False) == [1, 2, 3]


def test_the_table_summarises_each_method(serial):
    summary = table(serial, "pose_rmse")
    assert set(summary) == {"dead reckoning", *METHODS}
    ekf = [r.rows[1]["pose_rmse"] for r in serial]
    assert summary["ekf"]["median"] == pytest.approx(np.median(ekf))
    assert summary["ekf"]["p10"] <= summary["ekf"]["median"] <= summary["ekf"]["p90"]
    assert summary["ekf"]["worlds"] == 4
    assert "dead reckoning" not in table(serial, "nees")  # it has no covariance
    with pytest.raises(ValueError, match="quantity"):
        table(serial, "speed")
    with pytest.raises(ValueError, match="results"):
        table([], "pose_rmse")


def test_the_study_command(tmp_path, capsys):
    out = tmp_path / "study.json"
    assert cli.main(["study", "--scenario", "circuit", "--steps", "25", "--landmarks", "6", "--worlds", "3",
                     "--methods", "ekf", "--matched", "--quiet", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "3 worlds of circuit" in text and "EKF-SLAM" in text
    import json
    saved = json.loads(out.read_text())
    assert len(saved["worlds"]) == 3 and saved["summary"]["pose_rmse"]["ekf"]["worlds"] == 3
    assert cli.main(["study", "--worlds", "2", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--jobs, --scheduler" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["study", "--worlds", "0"])
