"""Every registered estimator on the bundled recorded runs (MR.CLAM dataset 6, robots 2 and 3).

Each runs with the run's recommended model (``run.model()``: calibrated noise, a chi-square gate
for the filters, a robust loss for the smoothers) and the smoothers start from **dead
reckoning**, the hard case. Printed per estimator: ATE (position RMSE after the best rigid
alignment), pose RMSE, mean NEES, whether the smoother's optimality test passed, and wall time.
For Gauss-Newton it also prints the objective reached from dead reckoning against the one reached
from the EKF's estimate (issue 11: the same optimum, relative difference below 1e-6).

    .venv/bin/python benchmarks/bench_recorded.py [--robots 2,3] [--methods ekf,gauss-newton] [--fastslam-version 2]

Data: Leung, Halpern, Barfoot and Liu, "The UTIAS multi-robot cooperative localization and
mapping dataset", IJRR 30(8), 2011.
"""
from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import slamedu as se


def rows(robot: int, methods=None, fastslam_version: int = 1):
    run = se.datasets.mrclam(6, robot=robot)
    model, data = run.model(), run.data
    options = se.estimators.Options(progress=False, fastslam_version=fastslam_version)
    out = []
    for name in se.estimators.parse_methods(methods):
        spec = se.estimators.get(name)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            est = spec.build(model, options).run(data)
        seconds = time.perf_counter() - start
        summary = se.metrics.summary(est, data)
        out.append({"robot": robot, "method": name, "label": est.method, "ate": summary["ate"],
                    "pose_rmse": summary["pose_rmse"], "nees": summary["nees"],
                    "converged": est.info.get("converged", "-") if np.ndim(est.info.get("converged", "-")) == 0 else "-",
                    "seconds": seconds})
    return out


def same_optimum(robot: int) -> str:
    run = se.datasets.mrclam(6, robot=robot)
    model, data = run.model(), run.data
    ekf = se.EKFSLAM(model, progress=False).run(data)
    from_ekf = se.GaussNewtonSmoother(model, progress=False).run(data, initial=ekf)
    from_dr = se.GaussNewtonSmoother(model, progress=False).run(data)
    gap = abs(from_dr.info["objective"] - from_ekf.info["objective"]) / from_ekf.info["objective"]
    return (f"robot {robot}: Gauss-Newton objective from dead reckoning {from_dr.info['objective']:.6f}, "
            f"from the EKF {from_ekf.info['objective']:.6f}, relative difference {gap:.1e} "
            f"({from_dr.info['incremental_stages']} stretches solved first)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="2,3", help="comma-separated robots of dataset 6 (bundled: 2, 3)")
    parser.add_argument("--methods", default="all", help="comma-separated registry names (default: all)")
    parser.add_argument("--fastslam-version", type=int, choices=(1, 2), default=1,
                        help="FastSLAM 1.0 (the class's default; default here) or 2.0 (se.compare's default)")
    args = parser.parse_args(argv)
    print(f"{'robot':>5} {'estimator':<16} {'what it is':<32} {'ATE [m]':>8} {'pose [m]':>9} {'NEES':>10} "
          f"{'conv':>6} {'time [s]':>9}")
    for robot in (int(r) for r in args.robots.split(",")):
        for row in rows(robot, args.methods, args.fastslam_version):
            print(f"{row['robot']:>5} {row['method']:<16} {row['label'][:32]:<32} {row['ate']:8.3f} "
                  f"{row['pose_rmse']:9.3f} {row['nees']:10.3g} {str(row['converged']):>6} {row['seconds']:9.1f}")
    for robot in (int(r) for r in args.robots.split(",")):
        print(same_optimum(robot))


if __name__ == "__main__":
    main()
