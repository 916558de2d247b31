"""`slamedu compare` and `slamedu bench` end to end on small sizes, and their bad options."""
import json
from pathlib import Path

import numpy as np
import pytest

import slamedu as se
from slamedu import cli
from slamedu.estimators.registry import parse_methods
from slamedu.experiments.bench import SweepSizes, fit_slope, fit_slopes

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


_PEAK_MEMORY_SCRIPT = """
import time
import numpy as np

if HEAP_HOLDS_FREE_BLOCKS:  # what earlier work leaves: 320 MB of freed, still resident heap blocks
    primer = np.ones(2_500_000)  # a 20 MB mapped block: its free raises glibc's mmap threshold
    del primer
    blocks = [np.ones(2_000_000) for _ in range(20)]  # 16 MB each, now served from the heap
    pins = [np.ones(100) for _ in range(100)]  # small blocks above them keep the heap from shrinking
    del blocks
from slamedu.experiments.bench import PeakMemory  # after the heap work, as in a worker that ran other tests

with PeakMemory() as memory:
    block = np.ones(30_000_000)  # 240 MB
    block[::1000] = 2.0
    seen, waited = memory.samples, time.perf_counter()
    while memory.samples < seen + 2 and time.perf_counter() - waited < 30:
        time.sleep(0.001)
    del block
print(memory.samples - seen, memory.megabytes)
"""


@pytest.mark.parametrize("heap_holds_free_blocks", [False, True])
def test_peak_memory_sees_a_large_array(heap_holds_free_blocks):
    """The sampler sees a buffer that lives for two of its samples, also where the heap already holds
    enough freed memory for it (glibc then reuses resident pages unless PeakMemory hands them back: the
    clean-clone CI run measured 0.004 MB for this 240 MB buffer after other tests in the same worker).
    Each case runs in a fresh interpreter so that the heap's history is the one set up here; the test
    waits for samples, not for a time (on a busy machine the sampler's thread can sleep through a
    short-lived buffer)."""
    import subprocess
    import sys

    script = _PEAK_MEMORY_SCRIPT.replace("HEAP_HOLDS_FREE_BLOCKS", str(heap_holds_free_blocks))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr
    samples, megabytes = done.stdout.split()
    assert int(samples) >= 2, "the sampler took no sample in 30 s"
    assert float(megabytes) > 150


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


_RELEASE_SCRIPT = """
import ctypes, ctypes.util
from slamedu.experiments.memory import _rss_bytes, release_free_memory

libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
libc.mallopt(-3, 64 * 2**20)  # M_MMAP_THRESHOLD: 8 MB blocks come from the heap
libc.mallopt(-1, 2**30)  # M_TRIM_THRESHOLD: free() itself does not shrink the heap
blocks, pins = [], []
for _ in range(20):
    block = libc.malloc(8 * 2**20)
    ctypes.memset(block, 1, 8 * 2**20)  # touched: resident
    blocks.append(block)
    pins.append(libc.malloc(64))  # a live block above each: the heap cannot shrink from its top
for block in blocks:
    libc.free(block)
held = _rss_bytes()
release_free_memory()
print((held - _rss_bytes()) / 2**20)
"""


def test_release_free_memory_hands_freed_heap_pages_back():
    """160 MB of freed heap blocks, each below a live one, stay resident until release_free_memory hands them
    back (compare calls it after each estimator). In a fresh interpreter, with glibc told to serve the blocks
    from the heap and not to trim it on free, so that the heap's history is this one."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _RELEASE_SCRIPT], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) > 100, f"{done.stdout.strip()} MB handed back"
