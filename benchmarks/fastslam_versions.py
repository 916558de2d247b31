"""FastSLAM 1.0 against 2.0 (and 2.0 with an iterated proposal), Monte Carlo over the lessons' regimes.

Which version ``se.compare`` and the CLI use by default (``Options.fastslam_version``) follows this
table. Four regimes, each over ``--worlds`` independent draws (default 20), every filter given the
simulation's own noise (a matched model):

- ``seed``: the seed world (40 steps, 4 landmarks, motion sd 0.1, sensor sd 0.01) with
  ``model(matched=True)``; draw k is ``simulate(seed(), seed=k)`` (lesson 4's last section);
- ``lesson 4``: lesson 4's circuit (150 steps, 40 landmarks, the default noise: motion sd
  (0.05, 0.05, 0.01), sensor (0.1, 0.01)), world k ``circuit(150, 40, seed=k)``, ``simulate(seed=k)``;
- ``lesson 6``: lesson 6's circuit (300 steps, 40 landmarks, motion sd (0.1, 0.1, 0.02), sensor
  (0.1, 0.01)), its layout fixed (``seed=2``), the noise drawn anew (``simulate(seed=100 + k)``);
- ``accurate sensor``: the regime of Montemerlo et al. (IJCAI 2003), a sensor much more precise
  than the motion: circuits of 300 steps and 30 landmarks, motion sd (0.2, 0.2, 0.05), sensor sd
  (0.05, 0.005); world k has layout and noise seed k.

Every FastSLAM runs with N = ``--particles`` (default 100, half of ``compare``'s 200, to keep the
study at a few minutes on one core) and particle seed k. EKF-SLAM is the reference. Printed per
regime and estimator: the median over worlds of the pose RMSE and of the ATE (position RMSE after
the best rigid alignment), the median over worlds of the run's median ESS, and in how many worlds
the estimator's pose RMSE is below FastSLAM 1.0's and below EKF-SLAM's.

    .venv/bin/python benchmarks/fastslam_versions.py [--worlds 20] [--particles 100] [--quiet]
"""
from __future__ import annotations

import argparse

import numpy as np
from tqdm import tqdm

import slamedu as se

ITERATED = 3  # proposal_iterations of the iterated FastSLAM 2.0


def regimes():
    """``{name: world(k) -> (Dataset, SlamModel)}``, the three regimes of the module docstring."""
    def seed_world(k):
        world = se.scenarios.seed()
        return se.simulate(world, seed=k), world.model(matched=True)

    def lesson4(k):
        world = se.scenarios.circuit(150, 40, seed=k)
        return se.simulate(world, seed=k), world.model()

    def lesson6(k):
        world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
        return se.simulate(world, seed=100 + k), world.model()

    def accurate(k):
        world = se.scenarios.circuit(300, 30, seed=k, motion_std=(0.2, 0.2, 0.05), obs_std=(0.05, 0.005))
        return se.simulate(world, seed=k), world.model()

    return {"seed (matched)": seed_world, "lesson 4": lesson4, "lesson 6": lesson6, "accurate sensor": accurate}


def estimators(n_particles: int, seed: int):
    """``{label: estimator}``: EKF-SLAM, FastSLAM 1.0, 2.0 and 2.0 with the iterated proposal."""
    def fast(model, version, iterations=1):
        return se.FastSLAM(model, n_particles=n_particles, version=version, proposal_iterations=iterations,
                           seed=seed, progress=False)

    return {
        "EKF-SLAM": lambda model: se.EKFSLAM(model, progress=False),
        "FastSLAM 1.0": lambda model: fast(model, 1),
        "FastSLAM 2.0": lambda model: fast(model, 2),
        f"FastSLAM 2.0, {ITERATED} iterations": lambda model: fast(model, 2, ITERATED),
    }


def study(n_worlds: int = 20, n_particles: int = 100, progress: bool = True):
    """``{regime: {label: {"pose_rmse": (W,), "ate": (W,), "median_ess": (W,)}}}`` over W worlds."""
    results = {}
    total = n_worlds * len(regimes())
    bar = tqdm(total=total, desc="worlds", disable=not progress)
    for regime, make in regimes().items():
        table = {}
        for k in range(n_worlds):
            data, model = make(k)
            for label, build in estimators(n_particles, k).items():
                est = build(model).run(data)
                summary = se.metrics.summary(est, data)
                row = table.setdefault(label, {"pose_rmse": [], "ate": [], "median_ess": []})
                row["pose_rmse"].append(summary["pose_rmse"])
                row["ate"].append(summary["ate"])
                row["median_ess"].append(float(np.median(est.info["ess"])) if "ess" in est.info else np.nan)
            bar.update()
        results[regime] = {label: {key: np.array(values) for key, values in row.items()}
                           for label, row in table.items()}
    bar.close()
    return results


def format_results(results, n_particles: int) -> str:
    header = (f"{'regime':<16} {'estimator':<26} {'pose RMSE [m]':>13} {'ATE [m]':>8} "
              f"{'ESS of ' + str(n_particles):>10} {'beats 1.0':>10} {'beats EKF':>10}")
    lines = ["medians over the worlds", header, "-" * len(header)]
    for regime, table in results.items():
        one, ekf = table["FastSLAM 1.0"]["pose_rmse"], table["EKF-SLAM"]["pose_rmse"]
        for label, row in table.items():
            ess = "" if np.all(np.isnan(row["median_ess"])) else f"{np.median(row['median_ess']):.1f}"
            wins = "" if label == "FastSLAM 1.0" else f"{int(np.sum(row['pose_rmse'] < one))}/{len(one)}"
            wins_ekf = "" if label == "EKF-SLAM" else f"{int(np.sum(row['pose_rmse'] < ekf))}/{len(ekf)}"
            lines.append(f"{regime:<16} {label:<26} {np.median(row['pose_rmse']):13.2f} {np.median(row['ate']):8.2f} "
                         f"{ess:>10} {wins:>10} {wins_ekf:>10}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, default=20, help="worlds per regime (default 20)")
    parser.add_argument("--particles", type=int, default=100, help="FastSLAM particles (default 100)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    results = study(args.worlds, args.particles, progress=not args.quiet)
    print(f"{args.worlds} worlds per regime, N = {args.particles} particles, matched models")
    print(format_results(results, args.particles))


if __name__ == "__main__":
    main()
