"""The iterated EKF against the EKF on the seed world with the matched model (issue 21).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/iekf_step_control.py            # seeds 1..10
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/iekf_step_control.py --seeds 20 --iterations 30

(the "before" column: the same script with ``PYTHONPATH`` on a checkout of the commit before the
step control, ``git archive <commit> slamedu | tar -x -C /tmp/before``).

First the draw ``make demo`` shows (``slamedu compare --scenario seed --matched``: simulation
seed 0): pose RMSE and mean pose NEES of the EKF and the iterated EKF (the registry's default,
5 iterations), and of the iterated EKF with 1 and 2 iterations. Then the median pose RMSE of
each over the other draws of the seed world (simulation seeds 1..n), and on how many draws the
iterated EKF is worse than 1.1 times the EKF.

The iterated update halves a Gauss-Newton step that raises its MAP cost
(:mod:`slamedu.estimators.filters.iekf`). Measured (one BLAS thread), pose RMSE in m (NEES):

    seed world, matched model       EKF            full step (before)   step control (after)
    seed 0, 5 iterations            1.737 (4.0)    3.954 (60.2)         1.700 (2.6)
    seed 0, 1 / 2 iterations                       1.614 / 1.317        1.614 / 1.551
    seed 0, 30 iterations                          1.599 (4.9)          1.961 (4.1)
    median, seeds 1..10             3.391          2.163                2.568
    median, seeds 1..20             2.271          1.756                2.381
    median, seeds 1..20, 30 iter.   2.271          2.570                2.460

So the step control fixes the overshoot on seed 0, but the full step's better median over the
other draws does not survive it: with 5 iterations most updates stop at the limit, short of the
update's minimum (Gauss-Newton converges slowly here, often in 10 to 35 steps), and iterated towards
convergence (``--iterations 30``) the update's MAP, with or without the step control, is no
better than the EKF on this world (nor, on seed 0, within 1.1 times it with the step control). The full step's median came from iterates that are neither
the EKF's nor the MAP.
"""
from __future__ import annotations

import argparse

import numpy as np

import slamedu as se


def errors(world, seed, **iekf_options):
    """``{name: summary row}`` for the EKF and the iterated EKF on simulation ``seed`` of ``world``."""
    data, model = se.simulate(world, seed=seed), world.model(matched=True)
    rows = {"ekf": se.metrics.summary(se.EKFSLAM(model, progress=False).run(data), data)}
    iekf = se.IteratedEKF(model, progress=False, **iekf_options).run(data)
    rows["iekf"] = se.metrics.summary(iekf, data)
    rows["iekf"]["halvings"] = int(np.sum(iekf.info.get("update_halvings", 0)))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="how many other draws (seeds 1..n, default 10)")
    parser.add_argument("--iterations", type=int, default=5, help="the iterated EKF's iterations (default 5)")
    args = parser.parse_args(argv)
    world = se.scenarios.seed()

    print("seed world, matched model, simulation seed 0 (make demo's draw)")
    rows = errors(world, 0, iterations=args.iterations)
    for name, row in rows.items():
        print(f"  {name + (f', {args.iterations} iter.' if name == 'iekf' else ''):<14} pose RMSE {row['pose_rmse']:.3f} m   NEES {row['nees']:.1f}")
    print(f"  (iterated EKF: {rows['iekf']['halvings']} step halvings in the run)")
    for k in (1, 2):
        row = errors(world, 0, iterations=k)["iekf"]
        print(f"  iekf, {k} iter.  pose RMSE {row['pose_rmse']:.3f} m   NEES {row['nees']:.1f}")

    seeds = range(1, args.seeds + 1)
    table = [errors(world, seed, iterations=args.iterations) for seed in seeds]
    ekf = np.array([r["ekf"]["pose_rmse"] for r in table])
    iekf = np.array([r["iekf"]["pose_rmse"] for r in table])
    print(f"\nseeds 1..{args.seeds}: pose RMSE per seed (ekf / iekf)")
    for seed, a, b in zip(seeds, ekf, iekf):
        print(f"  {seed:>3}  {a:.3f}  {b:.3f}")
    print(f"median pose RMSE: ekf {np.median(ekf):.3f} m, iekf {np.median(iekf):.3f} m; "
          f"iekf worse than 1.1 x ekf on {int(np.sum(iekf > 1.1 * ekf))} of {len(ekf)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
