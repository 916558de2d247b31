"""`slamedu compare` and `slamedu bench` end to end on small sizes, and their bad options."""
import json

import numpy as np
import pytest

import slamedu as se
from slamedu import cli
from slamedu.estimators.registry import parse_methods
from slamedu.experiments.bench import PeakMemory, SweepSizes, fit_slope, fit_slopes

METHODS = se.estimators.names()


def test_compare_runs_every_method_and_writes_outputs(tmp_path, capsys):
    out, table = tmp_path / "out", tmp_path / "table.json"
    code = cli.main(["compare", "--scenario", "seed", "--matched", "--particles", "50", "--out", str(out),
                     "--json", str(table), "--quiet"])
    assert code == 0
    rows = json.loads(table.read_text())
    assert [r["method"] for r in rows] == ["dead reckoning", *METHODS]
    # each row says what its estimate is, by the estimator's own label
    assert [r["label"] for r in rows][1:] == [se.Estimate.load(out / f"estimate_{m}.npz").method for m in METHODS]
    printed = capsys.readouterr().out
    for method, row in zip(METHODS, rows[1:]):
        assert row["label"] in printed
        assert (out / f"estimate_{method}.npz").exists()
    assert (out / "compare.png").stat().st_size > 20_000
    assert se.Dataset.load(out / "dataset.npz").n_steps == 40
    by_method = {r["method"]: r for r in rows}
    # Every estimator beats dead reckoning on the seed world with the matched model.
    for method in METHODS:
        assert by_method[method]["pose_rmse"] < by_method["dead reckoning"]["pose_rmse"], method


def test_compare_on_a_circuit_subset(tmp_path, capsys):
    assert cli.main(["compare", "--scenario", "circuit", "--steps", "60", "--landmarks", "8", "--methods",
                     "ekf,gauss-newton", "--out", str(tmp_path), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "EKF-SLAM" in printed and "Gauss-Newton" in printed and "FastSLAM" not in printed


@pytest.mark.parametrize("argv, message", [
    (["compare", "--methods", "ekf,kalman"], "methods: unknown method(s) ['kalman']"),
    (["compare", "--scenario", "circuit", "--steps", "-3"], "--steps must be positive"),
    (["compare", "--particles", "0"], "--particles must be positive"),
    (["bench", "--steps-list", "10,-5"], "sizes must be positive"),
    (["bench", "--landmarks-list", "ten"], "expected comma-separated integers"),
])
def test_bad_options_fail_clearly(argv, message, capsys, tmp_path):
    argv = argv + ["--out", str(tmp_path)]
    try:
        code = cli.main(argv)
    except SystemExit as stop:
        code = stop.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_parse_methods():
    assert parse_methods("all") == list(METHODS)
    assert parse_methods("ekf, fastslam") == ["ekf", "fastslam"]
    with pytest.raises(ValueError, match="methods"):
        parse_methods("")


def test_compare_checks_the_model(seed_data):
    wrong = se.scenarios.circuit(20, 7).model()
    with pytest.raises(ValueError, match="n_landmarks"):
        se.compare(seed_data, wrong, ["ekf"])


def test_bench_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "bench"
    assert cli.main(["bench", "--methods", "ekf,gauss-newton", "--steps-list", "40,80", "--landmarks-list", "10,20",
                     "--out", str(out), "--quiet"]) == 0
    lines = (out / "bench.csv").read_text().splitlines()
    assert lines[0].startswith("sweep,method,n_steps,n_landmarks")
    assert len(lines) == 1 + 2 * 2 * 2
    assert (out / "bench.png").stat().st_size > 20_000
    assert "time~T^" in capsys.readouterr().out


def test_fit_slope_recovers_exponents():
    sizes = np.array([10, 20, 40, 80])
    assert fit_slope(sizes, 3 * sizes**2.0) == pytest.approx(2.0)
    assert np.isnan(fit_slope([10], [1.0]))
    rows = [{"method": "x", "sweep": "T", "n_steps": n, "n_landmarks": 5, "time_s": 0.1 * n} for n in sizes]
    rows += [{"method": "x", "sweep": "M", "n_steps": 9, "n_landmarks": n, "time_s": 0.1 * n**2} for n in sizes]
    slopes = fit_slopes(rows)
    assert slopes[("x", "T")] == pytest.approx(1.0) and slopes[("x", "M")] == pytest.approx(2.0)


def test_peak_memory_sees_a_large_array():
    """The sampler sees a buffer that lives for two of its samples (on a busy machine the sampler's
    thread can sleep through a short-lived one, so the test waits for the samples, not for a time)."""
    import time

    with PeakMemory() as memory:
        block = np.ones(30_000_000)  # 240 MB
        block[::1000] = 2.0
        seen, waited = memory.samples, time.perf_counter()
        while memory.samples < seen + 2 and time.perf_counter() - waited < 30:
            time.sleep(0.001)
        del block
    assert memory.samples >= seen + 2, "the sampler took no sample in 30 s"
    assert memory.megabytes > 150


def test_sweep_sizes_are_validated():
    with pytest.raises(ValueError, match="steps"):
        SweepSizes(steps=(10, 0))
    with pytest.raises(ValueError, match="landmarks"):
        SweepSizes(landmarks=())


def test_ekf_update_time_times_the_update_and_checks_its_input():
    from slamedu.experiments.bench import ekf_update_time

    assert 0 < ekf_update_time(20, in_view=5, repeats=2) < 1.0
    with pytest.raises(ValueError, match="in_view"):
        ekf_update_time(4, in_view=10)
    with pytest.raises(ValueError, match="n_landmarks"):
        ekf_update_time(0)


def test_t_exponents_use_cpu_per_iteration_for_whole_run_smoothers_and_the_two_largest_sizes():
    from slamedu.experiments.bench import fit_power_with_floor, t_exponents

    sizes = [100, 1000, 10_000]
    rows = [{"method": "s", "sweep": "T", "n_steps": n, "cpu_s": 1.0, "cpu_per_iteration_s": 0.05 + 1e-4 * n}
            for n in sizes]
    rows += [{"method": "f", "sweep": "T", "n_steps": n, "cpu_s": 2e-3 * n, "cpu_per_iteration_s": float("nan")}
             for n in sizes]
    exponents = t_exponents(rows)
    assert exponents["f"] == pytest.approx(1.0)
    assert exponents["s"] == pytest.approx(np.log(1.05 / 0.15) / np.log(10))  # the two largest only
    a, b, p = fit_power_with_floor(sizes, [0.05 + 1e-4 * n for n in sizes])
    assert (a, b, p) == pytest.approx((0.05, 1e-4, 1.0), rel=1e-3)
    assert np.isnan(fit_power_with_floor(sizes[:2], [1.0, 2.0])[2])


def test_compare_without_posteriors_has_the_same_rows(seed_world, seed_data):
    """``keep_posteriors=False`` (what ``slamedu compare`` runs) drops each posterior and nothing else."""
    methods = ["ekf", "fastslam", "gauss-newton"]
    kept, rows = se.compare(seed_data, seed_world.model(), methods, progress=False)
    lean, lean_rows = se.compare(seed_data, seed_world.model(), methods, progress=False, keep_posteriors=False)
    assert kept["gauss-newton"].posterior is not None
    assert all(estimate.posterior is None for estimate in lean.values())
    for row, lean_row in zip(rows, lean_rows):
        assert lean_row.keys() == row.keys()
        for key, value in row.items():
            if key != "runtime_s" and isinstance(value, float):
                assert lean_row[key] == pytest.approx(value, rel=1e-9, nan_ok=True), key
            elif key != "runtime_s":
                assert lean_row[key] == value, key
    for name in methods:
        np.testing.assert_allclose(lean[name].poses, kept[name].poses, rtol=1e-12, atol=1e-12)
