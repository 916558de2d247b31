"""What a lag costs: the fixed-lag smoother's time per step against L, and against the EKF at the same map.

    .venv/bin/python benchmarks/bench_fixed_lag.py            # T = 1000, M = 100, L = 0 .. 50
    .venv/bin/python benchmarks/bench_fixed_lag.py --quick    # T = 300, fewer lags
    .venv/bin/python benchmarks/bench_fixed_lag.py --lags 10  # one lag

The world is a circuit of ``--steps`` steps with ``--landmarks`` landmarks, about 10 in view per
step (``se.scenarios.circuit(T, M, seed=0)``). For each lag the smoother runs the whole way and
its time per step is the median of ``info["step_times_s"]`` over the second half of the run (the
map is complete there: the window holds 3(L+1) + 2M unknowns, of which Gauss-Newton solves the
3(L+1) + 2k "active" ones, the poses and the k landmarks measured in the window; the others
follow in closed form, and the prior over the whole map is updated in O(M^2) per step, as the
EKF's covariance). The script prints

- the time per step against L, with the window's size, the most active unknowns, and the
  Gauss-Newton iterations per step (the converged last step included);
- the slope of the time against L (a least-squares line, ms per unit of lag) and the log-log
  slope of the time against the active unknowns (3 for a dense Cholesky, less while the fixed
  costs of the step, the model calls and the O(M^2) prior update, dominate);
- the L = 10 time against the 10 ms target;
- EKF-SLAM and the iterated EKF on the same data, for the L <= 5 comparison (the smoother at
  its default settings, at most 5 Gauss-Newton iterations per step, and with a single one).

Each configuration runs twice; every step keeps its faster time.

Single-threaded (as bench_ekf.py), so the numbers hold on a shared machine.
"""
from __future__ import annotations

import argparse
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import slamedu as se  # noqa: E402

LAGS = (0, 1, 2, 5, 10, 20, 50)
QUICK_LAGS = (0, 2, 5, 10, 20)


def _timed(estimator, data, repeat):
    """``(estimate, ms per step)``: each step's fastest time over ``repeat`` runs, the median over the
    second half of the run (the estimators without per-step times: the fastest run's mean)."""
    runs = [estimator.run(data) for _ in range(repeat)]
    if "step_times_s" in runs[0].info:
        fastest = np.min([est.info["step_times_s"] for est in runs], axis=0)
        return runs[0], 1e3 * float(np.median(fastest[len(fastest) // 2:]))
    return runs[0], 1e3 * min(est.runtime_s for est in runs) / data.n_steps


def benchmark(n_steps=1000, n_landmarks=100, lags=LAGS, seed=0, repeat=2) -> dict:
    """Time the fixed-lag smoother at each lag and the two EKFs on one circuit; a dict of rows."""
    world = se.scenarios.circuit(n_steps, n_landmarks, seed=seed)
    data = se.simulate(world, seed=seed)
    model = world.model()
    se.FixedLagSmoother(model, lag=2, progress=False).run(data.truncate(50))  # warm up: imports, first calls
    rows = []
    for lag in lags:
        for iterations in (5, 1) if lag <= 5 else (5,):
            est, step_ms = _timed(se.FixedLagSmoother(model, lag=lag, iterations=iterations, progress=False), data, repeat)
            rows.append({
                "lag": lag, "max_iterations": iterations, "step_ms": step_ms,
                "window": 3 * (lag + 1) + 2 * int(data.landmark_observed.sum()), "active": est.info["max_active"],
                "iterations": float(est.info["step_iterations"].mean()), "pose_rmse": se.metrics.summary(est, data)["pose_rmse"],
            })
    filters = {}
    for name, estimator in (("EKF-SLAM", se.EKFSLAM(model, progress=False)),
                            ("iterated EKF", se.IteratedEKF(model, progress=False))):
        est, step_ms = _timed(estimator, data, repeat)
        filters[name] = {"step_ms": step_ms, "pose_rmse": se.metrics.summary(est, data)["pose_rmse"]}
    return {"data": repr(data), "rows": rows, "filters": filters}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--landmarks", type=int, default=100)
    parser.add_argument("--lags", type=lambda text: [int(v) for v in text.split(",")], default=None,
                        help="comma-separated lags (default 0,1,2,5,10,20,50)")
    parser.add_argument("--quick", action="store_true", help="T = 300 and fewer lags")
    args = parser.parse_args(argv)
    n_steps, lags = (300, QUICK_LAGS) if args.quick else (args.steps, LAGS)
    lags = args.lags or lags
    result = benchmark(n_steps, args.landmarks, lags)
    print(result["data"])
    print(f"{'L':>4} {'max it':>6} {'window':>7} {'active':>6} {'ms/step':>8} {'GN it/step':>10} {'pose rmse':>9}")
    for row in result["rows"]:
        print(f"{row['lag']:>4} {row['max_iterations']:>6} {row['window']:>7} {row['active']:>6} {row['step_ms']:>8.2f} "
              f"{row['iterations']:>10.2f} {row['pose_rmse']:>9.3f}")
    default = [r for r in result["rows"] if r["max_iterations"] == 5]
    lag = np.array([r["lag"] for r in default], float)
    ms = np.array([r["step_ms"] for r in default])
    active = np.array([r["active"] for r in default], float)
    if len(default) > 1:
        slope, intercept = np.polyfit(lag, ms, 1)
        loglog = np.polyfit(np.log(active), np.log(ms), 1)[0]
        print(f"time per step ~ {intercept:.2f} ms + {slope:.3f} ms x L (least squares over L = {lags[0]}..{lags[-1]}); "
              f"log-log slope against the active unknowns {loglog:.2f}")
    for row in default:
        if row["lag"] == 10:
            verdict = "under" if row["step_ms"] < 10 else "OVER"
            print(f"L = 10: {row['step_ms']:.2f} ms per step, {verdict} the 10 ms target")
    for name, row in result["filters"].items():
        print(f"{name}: {row['step_ms']:.2f} ms per step, pose rmse {row['pose_rmse']:.3f}")
    ekf = result["filters"]["EKF-SLAM"]["step_ms"]
    for row in result["rows"]:
        if row["lag"] <= 5:
            verdict = "at or below" if row["step_ms"] <= ekf else "ABOVE"
            print(f"L = {row['lag']}, at most {row['max_iterations']} iteration(s): "
                  f"{row['step_ms'] / ekf:.2f} x the EKF's time per step, {verdict} it")


if __name__ == "__main__":
    main()
