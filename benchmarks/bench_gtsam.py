"""Gauss-Newton against GTSAM's Levenberg-Marquardt on the 5000x200 circuit, side by side.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_gtsam.py [--steps 5000 --landmarks 200 --rounds 3]

Issue 25's target: from the EKF estimate, slamedu's Gauss-Newton (the optimisation, ``optimise_s``)
at least 1.3x faster than GTSAM's LM in the same session. Both start from the same EKF-SLAM estimate
(and, in a second row each, from dead reckoning), on the circuit's assumed model; GTSAM's graph is
``bench_small._gtsam_problem`` (its own motion factor: noise in the pose's frame, so the two optima
differ slightly; the pose RMSE of each against the truth is printed beside). The rounds alternate
slamedu / GTSAM in one process so that the machine's load falls on both; the best CPU time of the
rounds is the number to read (``time.process_time``, this process only). GTSAM's graph building is
timed apart and not counted. slamedu's whole run (MAP plus its Laplace marginals, which LM does not
compute) is printed too.
"""
from __future__ import annotations

import argparse
import importlib.metadata
import os
import sys
import time
import warnings

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_small import _gtsam_problem  # noqa: E402


def _cpu(function):
    start, wall = time.process_time(), time.perf_counter()
    result = function()
    return (time.process_time() - start, time.perf_counter() - wall), result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--landmarks", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    try:
        import gtsam
    except ImportError:
        sys.exit("GTSAM is not importable here (pip install gtsam): nothing to compare against")
    import slamedu as se
    from slamedu.factors import FactorGraph

    warnings.simplefilter("ignore")
    world = se.scenarios.circuit(args.steps, args.landmarks, seed=0)
    data = se.simulate(world, seed=0)
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    graph = FactorGraph(model, data)
    starts = {"EKF": (ekf, graph.pack(ekf.poses, ekf.landmarks)), "dead reckoning": ("dead-reckoning", None)}
    T, M = data.n_steps, data.n_landmarks
    print(f"circuit T={T} M={M}, {data.n_obs} measurements, assumed model; gtsam {importlib.metadata.version('gtsam')}, "
          f"best of {args.rounds} rounds")
    print(f"{'start':15s} {'solver':40s} {'CPU s':>8s} {'wall s':>8s} {'iterations':>10s} {'pose RMSE m':>11s}")
    for start, (initial, x0) in starts.items():
        build = _gtsam_problem(model, data, x0)
        (build_s, _), (factors, values) = _cpu(build)
        best = {"map": np.inf, "map_cpu": np.inf, "run": np.inf, "run_wall": np.inf, "gtsam": np.inf, "gtsam_wall": np.inf}
        for _ in range(args.rounds):
            run_s, estimate = _cpu(lambda: se.GaussNewtonSmoother(model, progress=False).run(data, initial=initial))
            best["map"] = min(best["map"], estimate.info["optimise_s"])
            best["map_cpu"] = min(best["map_cpu"], estimate.info["optimise_cpu_s"])
            best["run"], best["run_wall"] = min(best["run"], run_s[0]), min(best["run_wall"], run_s[1])
            optimiser = gtsam.LevenbergMarquardtOptimizer(factors, values, gtsam.LevenbergMarquardtParams())
            lm_s, result = _cpu(optimiser.optimize)
            best["gtsam"], best["gtsam_wall"] = min(best["gtsam"], lm_s[0]), min(best["gtsam_wall"], lm_s[1])
        gn_rmse = float(np.sqrt(np.mean(np.sum((estimate.poses[:, :2] - data.true_poses[:, :2]) ** 2, axis=1))))
        lm_xy = np.array([[result.atPose2(gtsam.symbol("x", t)).x(), result.atPose2(gtsam.symbol("x", t)).y()]
                          for t in range(T)])
        lm_rmse = float(np.sqrt(np.mean(np.sum((lm_xy - data.true_poses[:, :2]) ** 2, axis=1))))
        print(f"{start:15s} {'slamedu Gauss-Newton, MAP':40s} {best['map_cpu']:8.3f} {best['map']:8.3f} "
              f"{estimate.info['iterations']:10d} {gn_rmse:11.3f}")
        print(f"{start:15s} {'slamedu Gauss-Newton, MAP + marginals':40s} {best['run']:8.3f} {best['run_wall']:8.3f}")
        print(f"{start:15s} {'GTSAM LM optimize()':40s} {best['gtsam']:8.3f} {best['gtsam_wall']:8.3f} "
              f"{optimiser.iterations():10d} {lm_rmse:11.3f}")
        print(f"{start:15s} {'GTSAM graph building (not counted)':40s} {build_s:8.3f}")
        print(f"{start:15s} speed-up, GTSAM LM / slamedu MAP: {best['gtsam'] / best['map_cpu']:.2f}x CPU, "
              f"{best['gtsam_wall'] / best['map']:.2f}x wall (target from the EKF: >= 1.3x); with slamedu's "
              f"marginals too: {best['gtsam'] / best['run']:.2f}x CPU")


if __name__ == "__main__":
    main()
