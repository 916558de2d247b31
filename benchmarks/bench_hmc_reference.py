"""Lesson 5's reference posterior: HMC on the matched seed world, its verdict, and its cost, by frame and gradient.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_hmc_reference.py                 # the lesson's run
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_hmc_reference.py --before        # the old one
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_hmc_reference.py --frame first-pose --target-accept 0.98
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_hmc_reference.py --gradient autograd

Prints divergent trajectories, the worst split R-hat, the smallest bulk and tail ESS, the step size and
leapfrog steps, gradient evaluations, CPU time, and HMC's own verdict (R-hat at most 1.01, ESS at least
400, no divergence). ``--before``: the lesson's run before the sightings frame (first-pose frame,
64 chains x 1,000 draws after 300 warm-up, target_accept 0.95).

Measured on the shared 2-core machine (5 processes on it; CPU seconds of this process, the wall
time was 2 to 4 times longer), seed 0 unless said:

| frame, chains x draws, target_accept | divergent | max R-hat | ESS bulk / tail | step, leapfrog | CPU s |
| --- | --- | --- | --- | --- | --- |
| first-pose, 64 x 1000, 0.95 (before) | 187 of 64,000 | 1.085 | 509 / 735 | 0.076, 21 | 88 |
| sightings (first landmark of a step), 64 x 1000, 0.95 | 64 | 1.025 | 2579 / 2858 | 0.148, 11 | 48 |
| sightings (only single-landmark steps), 64 x 1000, 0.95 | 71 | 1.039 | 1258 / 1515 | 0.111, 15 | 64 |
| sightings (nearest landmark), 64 x 1000, 0.95 | 163 | 1.023 | 2583 / 2590 | 0.141, 12 | 60 |
| sightings (farthest landmark), 64 x 1000, 0.95 | 4 | 1.009 | 6556 / 8257 | 0.196, 8 | 46 |
| the same, seed 1 | 3 | 1.009 | 6820 / 7693 | 0.195, 9 | 49 |
| sightings (farthest), 64 x 1000, 0.98: converged | 0 | 1.009 | 6464 / 7372 | 0.136, 12 | 69 |
| sightings (farthest), 32 x 2000, 0.98 (the lesson's run): converged | 0 | 1.006 | 5693 / 6362 | 0.137, 12 | 60 |
| the same, seed 1: converged | 0 | 1.004 | 7833 / 9704 | 0.135, 12 | 59 |
| sightings (farthest), 32 x 500, 0.98, gradient by hand | 0 | 1.016 | 1699 / 2227 | 0.137, 12 | 23 |
| the same, autograd (back to back, same machine load) | 0 | 1.016 | 1700 / 2227 | 0.137, 12 | 34 |

The gradient by hand saves about a third of the CPU time (23 s against 34 s for the same 10,560
gradient evaluations); 500 draws per chain are too few for R-hat 1.01 (pose 18 y), 2,000 pass.
On the machine when it was quiet (wall = CPU), with the final code (Stan's per-step test, gradient by
hand): ``--before`` 240 divergent of 64,000 (the stricter test finds more than the 187 above), R-hat
1.079, ESS 573 / 1004, step 0.0805 x 20, 46.4 s CPU; the default (the lesson's run) 0 divergent,
R-hat 1.006, ESS 5693 / 6362, step 0.137 x 12, 40.7 s CPU: converged, ten times the effective draws
for less time.
(Before the sightings frame, target_accept 0.98 with 500 warm-up left 22 divergences and R-hat 1.114.)
The divergence test is Stan's: an energy error above 1000 nats at any leapfrog step. The rows at 0.95
were run before that test (and before the gradient by hand): they checked only the trajectory's end,
a looser test. The same 64 x 1000 at 0.98 with that older code and autograd: 0 divergent, R-hat 1.009,
ESS 6592 / 7327, 85 s CPU.
"""
from __future__ import annotations

import argparse
import time
import warnings

import slamedu as se
from slamedu.estimators.sampling import HMC


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", action="store_true", help="the lesson's run before the sightings frame")
    parser.add_argument("--frame", default="sightings")
    parser.add_argument("--chains", type=int, default=32)
    parser.add_argument("--draws", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--target-accept", type=float, default=0.98)
    parser.add_argument("--gradient", default="by hand")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    options = dict(frame=args.frame, n_chains=args.chains, n_draws=args.draws, n_warmup=args.warmup,
                   target_accept=args.target_accept, gradient=args.gradient, seed=args.seed)
    if args.before:
        options.update(frame="first-pose", n_chains=64, n_draws=1000, n_warmup=300, target_accept=0.95)
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    model = world.model(matched=True)
    laplace = se.GaussNewtonSmoother(model, progress=False).run(data)
    cpu = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the verdict is printed below
        info = HMC(model, progress=False, **options).run(data, initial=laplace).info
    cpu = time.process_time() - cpu
    print(options)
    print(f"divergent {info.divergences} of {info.n_chains * info.n_draws}, max R-hat {info.max_rhat:.3f}, "
          f"ESS bulk {info.min_ess_bulk:.0f} tail {info.min_ess_tail:.0f}, step {info.step_size:.3g} x "
          f"{info.n_leapfrog}, {info.gradient_evaluations} gradient evaluations, {cpu:.1f} s CPU "
          f"({info.timings['total_s']:.1f} s wall)")
    print(info.stop_reason)


if __name__ == "__main__":
    main()
