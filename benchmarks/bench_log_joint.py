"""The variational smoother's batched log joint on a long run: whole, by samples, by factor slices
(:mod:`slamedu.estimators.variational.log_joint`), CPU time of one evaluation of 32 samples.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_log_joint.py              # T = 10^5, M = 1000
    ... benchmarks/bench_log_joint.py --steps 10000

The samples are the dead-reckoned start plus 1 cm of noise (the values do not change the cost). Each
way is timed ``--repeat`` times (best CPU time, one torch thread), alternating, and checked against the
first: the values agree to rounding (printed: the largest relative difference).
"""
from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402
import torch  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu.estimators.variational import log_joint  # noqa: E402
from slamedu.factors import FactorGraph  # noqa: E402

torch.set_num_threads(1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--landmarks", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    world = se.scenarios.circuit(args.steps, args.landmarks, seed=0)
    graph = FactorGraph(world.model(), se.simulate(world, seed=0))
    x = graph.initial_guess() + 0.01 * np.random.default_rng(0).standard_normal((args.samples, graph.n_vars))
    print(f"T = {args.steps}, M = {args.landmarks}: {graph.n_residuals} residuals a sample, {args.samples} samples")
    ways = {"whole batch, one call": 10**12, "by samples, one a call": graph.n_residuals}
    ways.update({f"by factors, 2^{p} residuals a call": 2**p for p in (17, 18, 19, 20)})
    best, reference = {}, None
    for _ in range(args.repeat):
        for name, chunk in ways.items():
            start = time.process_time()
            value, grad = log_joint.log_joint_and_grad(graph, x, chunk_residuals=chunk)
            best[name] = min(best.get(name, np.inf), time.process_time() - start)
            if reference is None:
                reference = (value, grad)
            best[name + " diff"] = max(np.max(np.abs(value - reference[0]) / np.abs(reference[0])),
                                       np.max(np.abs(grad - reference[1])) / np.max(np.abs(reference[1])))
    for name in ways:
        print(f"  {name:36s} {best[name]:7.2f} s   (relative difference {best[name + ' diff']:.1e})")
    print(f"default (CPU_CHUNK_RESIDUALS = 2^{int(np.log2(log_joint.CPU_CHUNK_RESIDUALS))}, "
          f"FACTOR_CHUNK_RESIDUALS = 2^{int(np.log2(log_joint.FACTOR_CHUNK_RESIDUALS))}): "
          f"{'by factors' if graph.n_residuals > log_joint.CPU_CHUNK_RESIDUALS else 'by samples'}")


if __name__ == "__main__":
    main()
