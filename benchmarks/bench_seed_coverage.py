"""Calibration on the matched seed world: how often do structured VI's and Laplace's intervals cover the truth?

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_seed_coverage.py              # 30 worlds
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_seed_coverage.py --worlds 10

The seed world (``se.scenarios.seed()``) simulated with seeds 1..N and fitted with the matched model
(``world.model(matched=True)``): for every coordinate (pose x and y, heading wrapped, the landmarks), is
the truth within 1 sd and within 1.96 sd (the 95 % marginal interval) of each method's mean? The
fraction over all coordinates and worlds is printed per method, with the spread over worlds
(a world's coordinates are correlated, so the standard error is over worlds, not coordinates).
A calibrated Gaussian covers 68 % and 95 %. Lesson 5 runs the same study on small circuits (where
structured VI is calibrated); this is the regime where the posterior bends.

Measured (30 worlds, seeds 1..30, on the shared 2-core machine, 5 s):

    structured VI           : within 1 sd 23% (+- 4%), within 1.96 sd 42% (+- 5%)  [nominal 68 %, 95 %]
    Gauss-Newton (Laplace)  : within 1 sd 69% (+- 7%), within 1.96 sd 91% (+- 4%)  [nominal 68 %, 95 %]

(the issue's own count: structured VI 22 % / 41 %, Laplace 70 % / 92 % within 1 and 2 sd). Lesson 5
runs this study too and prints the same fractions; tests/lessons/test_lesson05_claims.py checks them.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import slamedu as se


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=30)
    args = parser.parse_args(argv)
    world = se.scenarios.seed()
    model = world.model(matched=True)
    methods = {"structured VI": lambda d: se.VariationalSmoother(model, family="structured", progress=False).run(d),
               "Gauss-Newton (Laplace)": lambda d: se.GaussNewtonSmoother(model, progress=False).run(d)}
    results = {name: [] for name in methods}
    start = time.perf_counter()
    for seed in range(1, args.worlds + 1):
        data = se.simulate(world, seed=seed)
        for name, fit in methods.items():
            results[name].append(se.metrics.coverage(fit(data), data, widths=(1.0, 1.96)))
    print(f"matched seed world, simulation seeds 1..{args.worlds} ({time.perf_counter() - start:.0f} s)")
    for name, values in results.items():
        values = np.asarray(values)
        se_world = values.std(0, ddof=1) / np.sqrt(len(values))
        print(f"{name:24s}: within 1 sd {values[:, 0].mean():.0%} (+- {se_world[0]:.0%}), "
              f"within 1.96 sd {values[:, 1].mean():.0%} (+- {se_world[1]:.0%})  [nominal 68 %, 95 %]")


if __name__ == "__main__":
    main()
