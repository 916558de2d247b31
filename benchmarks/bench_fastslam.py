"""Time per step of FastSLAM against the number of particles N and of landmarks M.

Each world is a circuit sized so that about ten landmarks are in view at every
step (``se.scenarios.circuit(n_steps, M, landmarks_in_view=10, min_radius=5)``: the
small world may shrink below the default 20 m radius, or it would see only
2.6 landmarks a step), driven long
enough to close the first lap, so by the end every particle carries the full
map and resampling copies all of it. Only ``FastSLAM.run`` is timed (not the
simulation). The target is N = 1,000, M = 500 at 50 steps/s or more on a
2-core machine; for scale, an educational implementation with a Python loop
per particle takes about 4 s per step at N = 100, M = 200.

    .venv/bin/python benchmarks/bench_fastslam.py [--quick] [--version 2]

``benchmark(...)`` returns the rows as dicts, for ``slamedu bench``.
"""
from __future__ import annotations

import argparse
import math
import time

import slamedu as se

TARGET_STEPS_PER_S = 50.0
MIN_RADIUS = 5.0


def lap_steps(n_landmarks: int, landmarks_in_view: float = 10.0) -> int:
    """Steps of one lap of the circuit that ``se.scenarios.circuit`` builds for ``n_landmarks``."""
    world = se.scenarios.circuit(1, n_landmarks, landmarks_in_view=landmarks_in_view, min_radius=MIN_RADIUS)
    return math.ceil(world.route.length / world.route.speed)


def benchmark(n_particles=(100, 1000), n_landmarks=(50, 500), n_steps: int | None = None,
              version: int = 1, resampling: str = "systematic", repeats: int = 1, seed: int = 0,
              quick: bool = False) -> list[dict]:
    """Time ``FastSLAM.run`` for every (N, M); one dict per pair.

    ``n_steps`` defaults to 1.2 laps of the largest world (at least 200 steps);
    ``quick`` runs 60 steps, once. The best of ``repeats`` runs is reported.
    Keys: ``n_particles``, ``n_landmarks``, ``n_steps``, ``obs_per_step``,
    ``seconds``, ``ms_per_step``, ``steps_per_s``, ``resampled_fraction``,
    ``pose_rmse``, ``version``.
    """
    if n_steps is None:
        n_steps = 60 if quick else max(200, math.ceil(1.2 * lap_steps(max(n_landmarks))))
    repeats = 1 if quick else repeats
    rows = []
    for m in n_landmarks:
        world = se.scenarios.circuit(n_steps, m, seed=seed, landmarks_in_view=10, min_radius=MIN_RADIUS)
        data = se.simulate(world, seed=seed)
        for n in n_particles:
            filt = se.FastSLAM(world.model(), n_particles=n, version=version, resampling=resampling,
                               seed=seed, progress=False)
            best, est = math.inf, None
            for _ in range(repeats):
                start = time.perf_counter()
                est = filt.run(data)
                best = min(best, time.perf_counter() - start)
            rows.append({
                "n_particles": n, "n_landmarks": m, "n_steps": data.n_steps,
                "obs_per_step": data.n_obs / data.n_steps, "seconds": best,
                "ms_per_step": 1e3 * best / data.n_steps, "steps_per_s": data.n_steps / best,
                "resampled_fraction": float(est.info["resampled"].mean()),
                "pose_rmse": se.metrics.summary(est, data)["pose_rmse"], "version": version,
            })
    return rows


def format_rows(rows) -> str:
    header = f"{'N':>6} {'M':>5} {'steps':>6} {'obs/step':>8} {'ms/step':>8} {'steps/s':>8} {'resampled':>9} {'pose RMSE [m]':>13}"
    lines = [header, "-" * len(header)]
    for row in rows:
        lines.append(f"{row['n_particles']:>6} {row['n_landmarks']:>5} {row['n_steps']:>6} {row['obs_per_step']:>8.1f} "
                     f"{row['ms_per_step']:>8.2f} {row['steps_per_s']:>8.1f} {row['resampled_fraction']:>9.0%} "
                     f"{row['pose_rmse']:>13.3f}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="60 steps, one run per size")
    parser.add_argument("--version", type=int, default=1, choices=(1, 2), help="FastSLAM 1.0 or 2.0")
    parser.add_argument("--repeats", type=int, default=3, help="runs per size; the fastest counts")
    args = parser.parse_args(argv)
    rows = benchmark(version=args.version, repeats=args.repeats, quick=args.quick)
    print(f"FastSLAM {args.version}.0, about 10 landmarks in view per step")
    print(format_rows(rows))
    target = [r for r in rows if r["n_particles"] == 1000 and r["n_landmarks"] == 500]
    if target:
        verdict = "meets" if target[0]["steps_per_s"] >= TARGET_STEPS_PER_S else "misses"
        print(f"N=1000, M=500: {target[0]['steps_per_s']:.1f} steps/s, {verdict} the target of "
              f"{TARGET_STEPS_PER_S:.0f} steps/s")
    return rows


if __name__ == "__main__":
    main()
