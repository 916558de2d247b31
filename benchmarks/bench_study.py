"""A Monte Carlo study on every core, and on a local dask cluster: speed-up and identical numbers (issue 25).


    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_study.py                 # 200 worlds
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_study.py --worlds 20 --no-dask

Lesson 6's consistency experiment (every estimator of its table on the 150-step, 20-landmark circuit
with the lesson's model and 200 FastSLAM particles) over ``--worlds`` noise draws, run three ways by
:func:`slamedu.experiments.study`: serially, on ``--jobs`` processes (joblib), and on a local dask
cluster of ``--jobs`` single-threaded workers (joblib's dask backend). It prints each wall time, the
speed-ups over the serial run, and the largest difference between the runs' numbers (every
column of every world's row but the run time, and the per-step NEES and errors): the target is a
speed-up of at least 1.8 on 2 cores and a difference of exactly 0. The worker processes start
once, before the timings (their start, printed first, is paid once per session); the dask cluster's
start is not timed either.

Measured here (2 cores, 200 worlds, 2026-12-24; two runs, the second with FastSLAM 2.0 as lesson 6 now runs):

    engine              wall s           speed-up      largest difference
    serial              77.2 / 68.0      1.00          0
    2 processes         39.4 / 29.9      1.96 / 2.28   0
    dask, 2 workers     43.9 / 38.9      1.76 / 1.75   0
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import slamedu as se
from slamedu.estimators.registry import Options
from slamedu.experiments.montecarlo import study, table

METHODS = ["ekf", "fastslam", "vi-mean-field", "vi-structured", "gauss-newton"]  # lesson 6's table


def largest_difference(a, b) -> float:
    """The largest absolute difference between two studies' numbers (run times aside)."""
    worst = 0.0
    for ra, rb in zip(a, b, strict=True):
        for row_a, row_b in zip(ra.rows, rb.rows, strict=True):
            for key, value in row_a.items():
                if key != "runtime_s" and isinstance(value, float):
                    worst = max(worst, abs(value - row_b[key]))
        for method in ra.pose_nees:
            worst = max(worst, float(np.max(np.abs(ra.pose_nees[method] - rb.pose_nees[method]))),
                        float(np.max(np.abs(ra.pose_errors[method] - rb.pose_errors[method]))))
    return worst


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--no-dask", action="store_true", help="skip the local dask cluster")
    args = parser.parse_args(argv)
    world = se.scenarios.circuit(150, 20, seed=2, motion_std=(0.1, 0.1, 0.02))
    run = dict(methods=METHODS, n_worlds=args.worlds, seed=0, model=world.model(),
               options=Options(n_particles=200, progress=False))
    # warm-up: this process's imports, and the loky workers (started once, reused by later calls)
    study(world, n_worlds=2, methods=METHODS, model=world.model(), progress=False)
    start = time.perf_counter()
    study(world, n_worlds=args.jobs, methods=METHODS, model=world.model(), n_jobs=args.jobs, progress=False)
    print(f"starting {args.jobs} worker processes (imports included) took {time.perf_counter() - start:.1f} s")
    timings, studies = {}, {}
    start = time.perf_counter()
    studies["serial"] = study(world, **run, progress=True)
    timings["serial"] = time.perf_counter() - start
    start = time.perf_counter()
    studies[f"{args.jobs} processes"] = study(world, **run, n_jobs=args.jobs, progress=True)
    timings[f"{args.jobs} processes"] = time.perf_counter() - start
    if not args.no_dask:
        from dask.distributed import Client, LocalCluster

        with LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            start = time.perf_counter()
            studies[f"dask, {args.jobs} workers"] = study(world, **run, client=client, progress=True)
            timings[f"dask, {args.jobs} workers"] = time.perf_counter() - start
    print(f"\n{args.worlds} worlds of lesson 6's study ({', '.join(METHODS)}), one BLAS thread per world")
    print(f"{'engine':<20} {'wall s':>8} {'speed-up':>9} {'largest difference':>20}")
    for name, seconds in timings.items():
        diff = largest_difference(studies["serial"], studies[name])
        print(f"{name:<20} {seconds:>8.1f} {timings['serial'] / seconds:>9.2f} {diff:>20.3g}")
    summary = table(studies["serial"], "pose_rmse")
    print("median pose RMSE (m): " + ", ".join(f"{m} {v['median']:.3f}" for m, v in summary.items()))


if __name__ == "__main__":
    main()
