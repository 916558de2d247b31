"""The variational smoothers' long-run path, side by side with an earlier commit: T = 10^5, M = 1000.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_long_run.py --before 7b6d3e9
    ... benchmarks/bench_long_run.py --before 7b6d3e9 --methods vi-mean-field --steps 30000

Each row is one run of :func:`slamedu.experiments.bench.measure` (what ``bench_linear_t.py`` and ``slamedu bench``
measure: CPU time of the process, peak resident memory, the pose RMSE against the truth) in a fresh child
process, from dead reckoning built stretch by stretch (50 steps, as ``bench_linear_t.py --full``), after a
warm-up on 200 steps. "before" is the package at ``--before`` (``git archive`` into a temporary folder),
"after" the working tree; the rows alternate before / after so that the shared machine's load, which moves
these times by half from one hour to the next, falls on both alike: compare the ratio.

Printed on 24 Dec 2026 (the shared 2-core machine, one BLAS thread), ``--before 7b6d3e9``::

    T = 100000, M = 1000, from dead reckoning; before = 7b6d3e9, after = working tree
    method                iterations  CPU [s] wall [s] peak [MB] pose RMSE [m]
    vi-mean-field  before         10   131.61   125.31    2971.0         5.541
    vi-mean-field  after           5    57.48    54.51    2750.7         3.807
    vi-mean-field  after / before CPU: 0.44
    vi-structured  before          7   128.42   122.48    4882.0         7.421
    vi-structured  after           4    94.33    89.77    4784.4         2.396
    vi-structured  after / before CPU: 0.73

The pose RMSE is against the simulated truth: the mean field's own optimum lies some 8 m from it on this circuit
(docs/theory/variational.md, "Long runs"), so the answer that stops sooner reads closer.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, os, sys
for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
import torch
torch.set_num_threads(1)
from slamedu.estimators.registry import Options
from slamedu.experiments.bench import TIMING_MMAP_THRESHOLD, measure, prepare
method, n_steps, n_landmarks = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
options = Options(n_particles=100, progress=False, initial="dead-reckoning", incremental=50)
warm = prepare(200, n_landmarks, options, start=False)
measure(method, 200, n_landmarks, options, prepared=warm, mmap_threshold=TIMING_MMAP_THRESHOLD)
row = measure(method, n_steps, n_landmarks, options, prepared=prepare(n_steps, n_landmarks, options, start=False),
              mmap_threshold=TIMING_MMAP_THRESHOLD)
print(json.dumps({k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()
                  if isinstance(v, (int, float, str)) or hasattr(v, "item")}))
'''


def _row(root, method, n_steps, n_landmarks):
    done = subprocess.run([sys.executable, "-c", CHILD, method, str(n_steps), str(n_landmarks)], cwd=root,
                          capture_output=True, text=True, check=True, env={**os.environ, "PYTHONPATH": str(root)})
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="the commit to compare with")
    parser.add_argument("--methods", default="vi-mean-field,vi-structured")
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--landmarks", type=int, default=1000)
    args = parser.parse_args(argv)
    print(f"T = {args.steps}, M = {args.landmarks}, from dead reckoning; before = {args.before}, after = working tree")
    print(f"{'method':14s} {'':6s} {'iterations':>10s} {'CPU [s]':>8s} {'wall [s]':>8s} {'peak [MB]':>9s} "
          f"{'pose RMSE [m]':>13s}")
    with tempfile.TemporaryDirectory() as before_root:
        archive = subprocess.run(["git", "archive", args.before, "slamedu"], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", before_root], input=archive.stdout, check=True)
        for method in args.methods.split(","):
            rows = {}
            for label, root in (("before", before_root), ("after", ROOT)):
                rows[label] = row = _row(root, method, args.steps, args.landmarks)
                print(f"{method:14s} {label:6s} {str(row['iterations']):>10s} {row['cpu_s']:8.2f} {row['time_s']:8.2f} "
                      f"{row['peak_mb']:9.1f} {row['pose_rmse']:13.3f}", flush=True)
            print(f"{method:14s} after / before CPU: {rows['after']['cpu_s'] / rows['before']['cpu_s']:.2f}")


if __name__ == "__main__":
    main()
