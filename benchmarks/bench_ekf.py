"""How the cost of an EKF-SLAM step grows with the map, and what the block structure buys.

    .venv/bin/python benchmarks/bench_ekf.py            # M = 50, 100, 200, 400, 800
    .venv/bin/python benchmarks/bench_ekf.py --quick    # M = 50, 100, 200, 400, fewer dense steps

Each world is a circuit with about 10 landmarks in view per step
(``se.scenarios.circuit(n_steps, M, landmarks_in_view=10)``), driven a little
more than one lap so that the whole map is in the state. The route never
shrinks below a 20 m radius, so the small maps have fewer landmarks in view:
the script also prints the time per update (step time / observations). ``EKFSLAM`` runs the
whole way (three times, keeping each step's fastest time); its step time is the
median over the last 20 steps (map complete).
The dense filterpy ``ExtendedKalmanFilter`` EKF-SLAM
(:mod:`slamedu.estimators.filters.ekf_reference`) is started from the EKF's joint state
at the same step and runs a few steps on the same data (it is slow: that is
the point); the script checks that both reach the same poses.

Both run single-threaded by default (``--threads`` to change): a per-core
comparison, and numbers that hold on a shared machine (small BLAS products
are slower, not faster, with threads competing for cores). ``benchmark()`` is
the same experiment as a function, for ``slamedu bench``; it cannot change the
thread count once numpy is loaded.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

if __name__ == "__main__":
    _threads = "1"
    if "--threads" in sys.argv:
        _threads = sys.argv[sys.argv.index("--threads") + 1]
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _threads

import numpy as np  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu.estimators.filters.ekf_reference import dense_filterpy_ekf  # noqa: E402
from slamedu.experiments.bench import ekf_update_time  # noqa: E402

SIZES = (50, 100, 200, 400, 800)


def _world(n_landmarks, n_steps, landmarks_in_view, seed):
    if n_steps is None:
        route = se.scenarios.circuit(1, n_landmarks, landmarks_in_view=landmarks_in_view, seed=seed).route
        n_steps = math.ceil(route.length / route.speed) + 30
    return se.scenarios.circuit(n_steps, n_landmarks, landmarks_in_view=landmarks_in_view, seed=seed)


def benchmark(sizes=SIZES, n_steps=None, landmarks_in_view=10.0, dense_steps=3, dense_sizes=None,
              timed_steps=20, repeat=3, seed=0, progress=False, update="sequential") -> list[dict]:
    """Time an EKF-SLAM step at each map size in ``sizes``; one dict per size.

    ``n_steps`` defaults to one lap plus 30 steps. The block EKF runs ``repeat`` times and each
    step keeps its fastest time (the usual defence against a busy machine). ``dense_sizes`` (default: all) are the sizes at
    which filterpy's dense EKF is also timed, over ``dense_steps`` steps that start where the
    block EKF's last ``timed_steps`` steps start. Keys: ``n_landmarks``, ``state_dim``,
    ``n_steps``, ``obs_per_step`` (over the timed steps), ``landmarks_in_state``, ``ekf_ms``
    (median step time), ``update_ms`` (``ekf_ms`` per observation), ``ekf_run_s``, ``dense_ms`` (median, NaN when not run), ``speedup``,
    ``max_pose_difference`` (block vs dense after the dense steps, metres). ``update``: the
    EKF's ``"sequential"`` updates (the default, as in ``EKFSLAM``) or ``"batch"`` (one joint update of a
    step's re-sightings).
    """
    dense_sizes = sizes if dense_sizes is None else dense_sizes
    rows = []
    for n_landmarks in sizes:
        world = _world(n_landmarks, n_steps, landmarks_in_view, seed)
        data = se.simulate(world, seed=seed)
        model = world.model()
        start = data.n_steps - timed_steps
        runs = [se.EKFSLAM(model, record_map_at=[start - 1], update=update, progress=progress).run(data) for _ in range(repeat)]
        est = runs[0]
        step_times = np.min([run.info["step_times_s"] for run in runs], axis=0)
        timed = slice(start, data.n_steps)
        row = {
            "n_landmarks": n_landmarks,
            "state_dim": 3 + 2 * n_landmarks,
            "n_steps": data.n_steps,
            "obs_per_step": float(np.mean(np.diff(data.obs_offsets)[timed])),
            "landmarks_in_state": int(np.any(est.info["state_cov_at"][start - 1][3::2] != 0, axis=1).sum()),
            "ekf_ms": float(np.median(step_times[timed]) * 1e3),
            "ekf_run_s": min(run.runtime_s for run in runs),
            "update_ms": float("nan"),
            "dense_ms": float("nan"),
            "speedup": float("nan"),
            "max_pose_difference": float("nan"),
        }
        row["update_ms"] = row["ekf_ms"] / max(row["obs_per_step"], 1e-9)
        if n_landmarks in dense_sizes and dense_steps > 0:
            cov = est.info["state_cov_at"][start - 1]
            mean = np.concatenate([est.poses[start - 1], est.info["map_at"][start - 1].ravel()])
            seen = np.zeros(data.n_landmarks, bool)
            seen[data.obs_landmark[data.obs_step < start]] = True
            dense = dense_filterpy_ekf(model, data, n_steps=dense_steps, first_step=start, initial=(mean, cov, seen))
            row["dense_ms"] = float(np.median(dense["step_times_s"]) * 1e3)
            row["speedup"] = row["dense_ms"] / row["ekf_ms"]
            row["max_pose_difference"] = float(np.abs(dense["poses"] - est.poses[start:start + dense_steps]).max())
        rows.append(row)
    return rows


def loglog_slope(rows, key="ekf_ms", min_landmarks=0) -> float:
    """Least-squares slope of log(time) against log(M) over the rows with M >= ``min_landmarks``."""
    chosen = [r for r in rows if r["n_landmarks"] >= min_landmarks and np.isfinite(r[key])]
    if len(chosen) < 2:
        return float("nan")
    m = np.log([r["n_landmarks"] for r in chosen])
    t = np.log([r[key] for r in chosen])
    return float(np.polyfit(m, t, 1)[0])


def format_rows(rows) -> str:
    header = (f"{'M':>5} {'dim':>5} {'steps':>6} {'obs/step':>8} {'EKF ms/step':>12} {'ms/update':>10} "
              f"{'filterpy ms/step':>17} {'speed-up':>9}")
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(f"{r['n_landmarks']:>5} {r['state_dim']:>5} {r['n_steps']:>6} {r['obs_per_step']:>8.1f} "
                     f"{r['ekf_ms']:>12.2f} {r['update_ms']:>10.3f} {r['dense_ms']:>17.1f} {r['speedup']:>8.0f}x")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="M up to 400 and 2 dense steps (about a minute)")
    parser.add_argument("--sizes", type=int, nargs="+", help="map sizes M to time")
    parser.add_argument("--dense-steps", type=int, default=None, help="steps of the dense filterpy EKF per size")
    parser.add_argument("--threads", default="1", help="BLAS threads for both filters (default 1)")
    parser.add_argument("--update", choices=("batch", "sequential", "both"), default="both",
                        help="the EKF's update of a step's re-sightings; 'both' (default): the table for the batch "
                             "update, and the sequential one timed at M=400 beside it")
    args = parser.parse_args(argv)
    sizes = tuple(args.sizes) if args.sizes else ((50, 100, 200, 400) if args.quick else SIZES)
    dense_steps = args.dense_steps if args.dense_steps is not None else (2 if args.quick else 3)
    print(f"EKF-SLAM step time ({'sequential' if args.update == 'sequential' else 'batch'} update), circuit worlds with ~10 landmarks in view, BLAS threads: "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'default')}")
    rows = benchmark(sizes, dense_steps=dense_steps, update="sequential" if args.update == "sequential" else "batch")
    print(format_rows(rows))
    if args.update == "both" and 400 in sizes:
        seq = benchmark((400,), dense_steps=0, update="sequential")[0]
        batch = next(r for r in rows if r["n_landmarks"] == 400)
        print(f"M = 400, {batch['obs_per_step']:.1f} measurements per step: batch update {batch['ekf_ms']:.2f} ms per step "
              f"(target < 2 ms), sequential {seq['ekf_ms']:.2f} ms")
    print(f"log-log slope of the EKF step time against M: {loglog_slope(rows):.2f} over all sizes, "
          f"{loglog_slope(rows, min_landmarks=200):.2f} for M >= 200 (O(M^2) per update: 2)")
    print(f"log-log slope of the time per update (step time / observations): {loglog_slope(rows, 'update_ms'):.2f} "
          f"over all sizes, {loglog_slope(rows, 'update_ms', min_landmarks=200):.2f} for M >= 200")
    # The update alone, as lesson 7 measures it: one step's ten re-sightings on a map of M, minus the
    # same on a map of ten (the fixed cost of ten model evaluations and gates).
    floor = ekf_update_time(10)
    update = [dict(n_landmarks=m, marginal_ms=1e3 * (ekf_update_time(m) - floor)) for m in (400, 800, 1600)]
    print(f"... of one step's ten updates alone (ekf_update_time) above their fixed cost ({1e3 * floor:.3f} ms), "
          f"M = 400, 800, 1600: " + ", ".join(f"{r['marginal_ms']:.2f}" for r in update) +
          f" ms, slope {loglog_slope(update, 'marginal_ms'):.2f}")
    print(f"log-log slope of filterpy's dense step: {loglog_slope(rows, 'dense_ms'):.2f} (O(M^3): 3)")
    for r in rows:
        if r["n_landmarks"] == 400 and np.isfinite(r["speedup"]):
            print(f"speed-up at M = 400: {r['speedup']:.0f}x (target >= 50x)")
    worst = max((r["max_pose_difference"] for r in rows if np.isfinite(r["max_pose_difference"])), default=float("nan"))
    print(f"largest pose difference between the two filters over the dense steps: {worst:.2e} m")
    return rows


if __name__ == "__main__":
    main()
