"""FastSLAM 1.0 against 2.0 (and 2.0 with an iterated proposal), Monte Carlo over the lessons' regimes.

Which version ``se.compare`` and the CLI use by default (``Options.fastslam_version``) follows this
table. Six regimes, each over ``--worlds`` independent draws (default 20), every filter given the
simulation's own noise (a matched model) except in the first:

- ``seed (assumed)``: what ``slamedu compare`` runs by default, the seed world with the seed's own
  model (motion sd 0.01 assumed, 0.1 true); draw k is ``simulate(seed(), seed=k)``;
- ``seed (matched)``: the seed world (40 steps, 4 landmarks, motion sd 0.1, sensor sd 0.01) with
  ``model(matched=True)``; draw k is ``simulate(seed(), seed=k)`` (lesson 4's last section);
- ``lesson 4``: lesson 4's circuit (150 steps, 40 landmarks, the default noise: motion sd
  (0.05, 0.05, 0.01), sensor (0.1, 0.01)), world k ``circuit(150, 40, seed=k)``, ``simulate(seed=k)``;
- ``circuit default``: what ``slamedu compare --scenario circuit --seed k`` runs, ``circuit(500, 50)``
  (layout seed 0, the default noise), the noise drawn anew (``simulate(seed=k)``);
- ``lesson 6``: lesson 6's circuit (300 steps, 40 landmarks, motion sd (0.1, 0.1, 0.02), sensor
  (0.1, 0.01)), its layout fixed (``seed=2``), the noise drawn anew (``simulate(seed=100 + k)``);
- ``accurate sensor``: the regime of Montemerlo et al. (IJCAI 2003), a sensor much more precise
  than the motion: circuits of 300 steps and 30 landmarks, motion sd (0.2, 0.2, 0.05), sensor sd
  (0.05, 0.005); world k has layout and noise seed k.

Every FastSLAM runs with N = ``--particles`` (default 100) and particle seed k. EKF-SLAM is the
reference. Printed per regime and estimator: the median, 10th and 90th percentile over worlds of the
pose RMSE, the median ATE (position RMSE after the best rigid alignment), the median over worlds of
the run's median ESS, and in how many worlds the estimator's pose RMSE is below FastSLAM 1.0's and
below EKF-SLAM's. ``--mrclam`` adds one run of each on MR.CLAM dataset 6, robot 2, with its
calibrated model (``se.compare``'s ``n_particles=200``).

    .venv/bin/python benchmarks/fastslam_versions.py [--worlds 20] [--particles 100] [--jobs 2] [--mrclam] [--quiet]

Worlds run on ``--jobs`` processes (``se.experiments.run_worlds``, one BLAS thread each); the
numbers do not depend on it.
"""
from __future__ import annotations

import argparse
from functools import partial

import numpy as np

import slamedu as se
from slamedu.experiments import run_worlds

ITERATED = 3  # proposal_iterations of the iterated FastSLAM 2.0
REGIMES = ("seed (assumed)", "seed (matched)", "lesson 4", "circuit default", "lesson 6", "accurate sensor")


def make_world(regime: str, k: int):
    """``(Dataset, SlamModel)`` of world ``k`` of ``regime`` (see the module docstring)."""
    if regime == "seed (assumed)":
        world = se.scenarios.seed()
        return se.simulate(world, seed=k), world.model()
    if regime == "seed (matched)":
        world = se.scenarios.seed()
        return se.simulate(world, seed=k), world.model(matched=True)
    if regime == "lesson 4":
        world = se.scenarios.circuit(150, 40, seed=k)
        return se.simulate(world, seed=k), world.model()
    if regime == "circuit default":
        world = se.scenarios.circuit(500, 50, seed=0)
        return se.simulate(world, seed=k), world.model()
    if regime == "lesson 6":
        world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
        return se.simulate(world, seed=100 + k), world.model()
    if regime == "accurate sensor":
        world = se.scenarios.circuit(300, 30, seed=k, motion_std=(0.2, 0.2, 0.05), obs_std=(0.05, 0.005))
        return se.simulate(world, seed=k), world.model()
    raise ValueError(f"regime: expected one of {', '.join(REGIMES)}, got {regime!r}")


def estimators(n_particles: int, seed: int) -> dict:
    """``{label: build(model)}``: EKF-SLAM, FastSLAM 1.0, 2.0 and 2.0 with the iterated proposal."""
    def fast(model, version, iterations=1):
        return se.FastSLAM(model, n_particles=n_particles, version=version, proposal_iterations=iterations,
                           seed=seed, progress=False)

    return {
        "EKF-SLAM": lambda model: se.EKFSLAM(model, progress=False),
        "FastSLAM 1.0": lambda model: fast(model, 1),
        "FastSLAM 2.0": lambda model: fast(model, 2),
        f"FastSLAM 2.0, {ITERATED} it.": lambda model: fast(model, 2, ITERATED),
    }


def one_world(item, n_particles: int) -> dict:
    """``{label: (pose_rmse, ate, median_ess)}`` of every estimator on world ``item = (regime, k)``."""
    regime, k = item
    data, model = make_world(regime, k)
    out = {}
    for label, build in estimators(n_particles, k).items():
        est = build(model).run(data)
        summary = se.metrics.summary(est, data)
        ess = float(np.median(est.info["ess"])) if "ess" in est.info else np.nan
        out[label] = (summary["pose_rmse"], summary["ate"], ess)
    return out


def study(n_worlds: int = 20, n_particles: int = 100, n_jobs: int = 2, regimes=REGIMES, progress: bool = True):
    """``{regime: {label: {"pose_rmse": (W,), "ate": (W,), "median_ess": (W,)}}}`` over W worlds."""
    items = [(regime, k) for regime in regimes for k in range(n_worlds)]
    worlds = run_worlds(partial(one_world, n_particles=n_particles), items, n_jobs=n_jobs, progress=progress)
    results = {}
    for (regime, _), world in zip(items, worlds):
        for label, values in world.items():
            row = results.setdefault(regime, {}).setdefault(label, {"pose_rmse": [], "ate": [], "median_ess": []})
            for key, value in zip(("pose_rmse", "ate", "median_ess"), values):
                row[key].append(value)
    return {regime: {label: {key: np.array(v) for key, v in row.items()} for label, row in table.items()}
            for regime, table in results.items()}


def format_results(results, n_particles: int) -> str:
    header = (f"{'regime':<16} {'estimator':<20} {'pose RMSE [m]: median':>21} {'10%':>6} {'90%':>6} "
              f"{'ATE [m]':>8} {'ESS of ' + str(n_particles):>10} {'beats 1.0':>9} {'beats EKF':>9}")
    lines = ["over the worlds of each regime", header, "-" * len(header)]
    for regime, table in results.items():
        one, ekf = table["FastSLAM 1.0"]["pose_rmse"], table["EKF-SLAM"]["pose_rmse"]
        for label, row in table.items():
            rmse = row["pose_rmse"]
            ess = "" if np.all(np.isnan(row["median_ess"])) else f"{np.median(row['median_ess']):.1f}"
            wins = "" if label == "FastSLAM 1.0" else f"{int(np.sum(rmse < one))}/{len(one)}"
            wins_ekf = "" if label == "EKF-SLAM" else f"{int(np.sum(rmse < ekf))}/{len(ekf)}"
            lines.append(f"{regime:<16} {label:<20} {np.median(rmse):21.2f} {np.percentile(rmse, 10):6.2f} "
                         f"{np.percentile(rmse, 90):6.2f} {np.median(row['ate']):8.2f} {ess:>10} {wins:>9} "
                         f"{wins_ekf:>9}")
    return "\n".join(lines)


def mrclam(n_particles: int = 200) -> str:
    """One run of each estimator on MR.CLAM dataset 6, robot 2, its calibrated model (gate 0.999)."""
    run = se.datasets.mrclam(6, robot=2)
    data, model = run.data, run.model()
    lines = [f"MR.CLAM 6, robot 2 ({data.n_steps} steps), calibrated model, N = {n_particles}, seed 0",
             f"{'estimator':<20} {'pose RMSE [m]':>13} {'ATE [m]':>8} {'map RMSE [m]':>12} {'median ESS':>10} "
             f"{'gated':>6}"]
    for label, build in estimators(n_particles, 0).items():
        est = build(model).run(data)
        s = se.metrics.summary(est, data)
        ess = f"{np.median(est.info['ess']):.1f}" if "ess" in est.info else ""
        gated = str(est.info.get("n_gated", ""))
        lines.append(f"{label:<20} {s['pose_rmse']:13.3f} {s['ate']:8.3f} {s['landmark_rmse']:12.3f} {ess:>10} "
                     f"{gated:>6}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, default=20, help="worlds per regime (default 20)")
    parser.add_argument("--particles", type=int, default=100, help="FastSLAM particles (default 100)")
    parser.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--regimes", default=",".join(REGIMES), help="comma-separated subset of the regimes")
    parser.add_argument("--mrclam", action="store_true", help="also one run on MR.CLAM 6, robot 2")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    regimes = [r.strip() for r in args.regimes.split(",")]
    for regime in regimes:
        make_world(regime, 0) if regime not in REGIMES else None
    results = study(args.worlds, args.particles, args.jobs, regimes, progress=not args.quiet)
    print(f"{args.worlds} worlds per regime, N = {args.particles} particles, matched models but seed (assumed)")
    print(format_results(results, args.particles))
    if args.mrclam:
        print()
        print(mrclam())


if __name__ == "__main__":
    main()
