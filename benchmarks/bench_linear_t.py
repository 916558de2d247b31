"""Linear in T, measured: time per iteration, iterations and peak memory of every estimator
against the length T of the run, with the fitted exponent (issue 25, "Linear in T, measured").

    python benchmarks/bench_linear_t.py            # T = 1,000 and 10,000, M = 100 (some minutes)
    python benchmarks/bench_linear_t.py --quick    # T = 500, 1,000, 2,000, M = 50 (about a minute)
    python benchmarks/bench_linear_t.py --full     # T = 1,000, 10,000, 100,000, M = 1000 (about 10 minutes quiet; --fresh)
    python benchmarks/bench_linear_t.py --steps 2000,8000,32000 --landmarks 100   # the issue's table

The worlds are circuits, ``se.scenarios.circuit(T, M, seed=0)``, about ten landmarks in view and
5-10 measurements a step (K, printed, is the number of measurements), simulated with seed 0.
Each row is :func:`slamedu.experiments.bench.measure`, the function ``slamedu bench`` uses: one
run, one BLAS/OpenMP thread, peak resident memory above the start of the run
(:class:`~slamedu.experiments.bench.PeakMemory`, with glibc mapping buffers above 32 MiB one by
one: ``TIMING_MMAP_THRESHOLD``; at PeakMemory's default 64 KiB every large temporary faults in fresh
pages, which tripled the mean field's CPU time).

**Times are CPU time of this process** (``time.process_time``, every thread of it, the memory
sampler's included, about 1%), printed beside the wall time: on a shared machine the wall clock
counts the other jobs' time too. torch runs on one thread (``torch.set_num_threads(1)``).

The smoothers (Gauss-Newton, mean-field VI, structured VI) start from the EKF-SLAM estimate of the
same data (computed before the clock starts, as ``slamedu compare`` does), or, with ``--start
dead-reckoning`` (the default at M > 200, where EKF-SLAM's O(M^2) step is too slow for long runs),
from dead reckoning; that start is then built inside the run (Gauss-Newton stretch by stretch over
400 steps, or 50 at M > 200, ``--incremental``) and its time counts in the run's, not in the iterations. Their cost is
reported per iteration (CPU time / iterations; for the variational smoothers ``iters`` reads
"all (phase 1 + phase 2)": phase 1's Gauss-Newton steps are evaluated at the mean only and cost a
fraction of phase 2's sampled (mean field) or cubature (structured) iterations, so the average
over a run depends on the mix: ``phase-2 iter`` is the CPU time of one of phase 2's iterations,
``info["phase2_cpu_s"]`` over their number); the filters' (EKF-SLAM, FastSLAM with 100
particles) and the fixed-lag smoother's (L = 10) per step. A filter is skipped at a size where its
time, extrapolated linearly from the smallest size, would pass ``--budget`` seconds.

The exponents: ``p (largest two)`` is the log-log slope against T of the CPU time of an
iteration (the smoothers over the whole run) or of the whole run (the filters and the fixed-lag
smoother, whose steps each cost the same: T of them), so that linear in T reads 1 for every
method, between the two largest T, where fixed costs weigh least; ``p (a + bT^p)`` fits the fixed cost
``a`` too (with at least three sizes; three points fit it exactly); the last two columns are the
slopes of the total CPU time and of the peak memory between the two largest T. The issue's target:
per-iteration exponent between 0.9 and 1.1 over 10^3-10^5, memory linear in T.

Measured on 24 Dec 2026 on a shared 2-core machine (load 8-14 from other jobs: the wall times are
noise, CPU times are the numbers; torch 2.13, numpy 2.4). ``python benchmarks/bench_linear_t.py``
(M = 100, from the EKF-SLAM estimate), CPU time:

    method          T       K      iters      CPU [s]  per iter/step   phase-2 iter  peak [MB]
    ekf             1000    5625   1000       0.69     0.686 ms/step                 0.0
    fastslam        1000    5625   1000       1.57     1.566 ms/step                 0.0
    fixed-lag       1000    5625   3063       1.20     1.197 ms/step                 87.9
    gauss-newton    1000    5625   6          0.15     0.0247 s/iter                 23.2
    vi-mean-field   1000    5625   8 (5+3)    1.18     0.147 s/iter    0.351 s       41.5
    vi-structured   1000    5625   9 (5+4)    0.61     0.068 s/iter    0.116 s       33.6
    ekf             10000   56305  10000      7.36     0.736 ms/step                 0.0
    fastslam        10000   56305  10000      13.83    1.383 ms/step                 0.0
    fixed-lag       10000   56305  30087      10.17    1.017 ms/step                 853.6
    gauss-newton    10000   56305  13         1.81     0.140 s/iter                  206.0
    vi-mean-field   10000   56305  7 (4+3)    6.20     0.886 s/iter    1.641 s       263.6
    vi-structured   10000   56305  13 (4+9)   10.48    0.806 s/iter    1.008 s       285.8

    exponent (10^3 -> 10^4)  per iter (whole run for filters)  total CPU  phase-2 iter  memory
    ekf                      1.03                                1.03                     -
    fastslam                 0.95                                0.95                     -
    fixed-lag                0.93                                0.93                     0.99
    gauss-newton             0.75 (6 -> 13 iterations)           1.09                     0.95
    vi-mean-field            0.78                                0.72       0.67          0.80
    vi-structured            1.07                                1.23       0.94          0.93

Gauss-Newton's "per iteration" divides a run that includes its one-off Laplace covariance by the
iterations, so it falls when the iterations double; its total is the linear one. At T = 1000 fixed
costs (and the mean field's backtracking, below) flatten the variational slopes.

The issue's table, ``--steps 8000,32000 --landmarks 100 --methods gauss-newton,vi-mean-field,vi-structured``
(structured VI after its fix, the cubature in chunks; before it: 5.07 s a phase-2 iteration, 18.5 s, 2.6 GB):

    method          T       K       iters      CPU [s]  per iter      phase-2 iter  peak [MB]
    gauss-newton    8000    45061   9          0.86     0.096 s                     154.0
    vi-mean-field   8000    45061   10 (5+5)   3.36     0.336 s       0.542 s       171.5
    vi-structured   8000    45061   8 (5+3)    4.26     0.532 s       0.925 s       330.5
    gauss-newton    32000   180053  8          2.71     0.339 s                     176.3
    vi-mean-field   32000   180053  19 (4+15)  36.65    1.929 s       2.125 s       297.3
    vi-structured   32000   180053  7 (4+3)    13.37    1.910 s       2.963 s       1035.8

    exponent (8,000 -> 32,000): Gauss-Newton 0.91 per iteration; mean field 1.26 per iteration
    but 0.99 per phase-2 iteration (the average mixes 5 + 5 with 4 + 15 cheap + sampled iterations);
    structured 0.92 per iteration, 0.84 per phase-2 iteration (1.35 and 1.29 before its fix).

``--full`` (T = 10^3, 10^4, 10^5 at M = 1000; each row in a fresh process, ``--fresh``, so that its peak memory
is its own). The smoothers start from dead reckoning, built stretch by stretch (``--incremental``, 50 steps at
M > 200: a lap of this circuit is some 390 steps; with 400 Gauss-Newton is unconverged after 100 iterations at
T = 1000, with 100 it takes 63 iterations at T = 10^4 and is unconverged after 100 at 10^5, with 50 it took
10 and 34 before the long-run path below). EKF-SLAM cannot start them at that size: its step costs 7.4-9.7 ms
CPU at M = 1000 (the (3 + 2M)^2 covariance), some 15 minutes for T = 10^5, so it is left out. The solver core no longer forms V = L^{-1} B whole
(``slamedu/linalg/coupling.py``: row chunks with the landmark columns each carries, 14-18 % of the dense V at
M = 1000). Measured 24 Dec 2026 on the shared 2-core machine, quiet then (wall = CPU),
``python benchmarks/bench_linear_t.py --full --methods gauss-newton,vi-mean-field,vi-structured``:

    method          T       K       iters       CPU [s]  per iter    phase-2 iter  peak [MB]
    gauss-newton    1000    9112    6           1.34     0.223 s                   170.1   (unchanged: below)
    vi-mean-field   1000    9112    7 (4+3)     2.30     0.329 s     0.499 s       112.5
    vi-structured   1000    9112    8 (4+4)     3.88     0.485 s     0.650 s       183.1
    gauss-newton    10000   92583   10          7.33     0.733 s                   443.8   (now 3 iterations, 3.49 s, 432.4 MB)
    vi-mean-field   10000   92583   8 (4+4)     10.18    1.272 s     1.066 s       336.0
    vi-structured   10000   92583   9 (4+5)     15.47    1.718 s     2.115 s       586.6
    gauss-newton    100000  926596  34          84.65    2.49 s                    2991.2  (now 3, 31.39 s, 2813.1 MB)
    vi-mean-field   100000  926596  22 (4+18)   234.53   10.66 s     10.31 s       2667.0
    vi-structured   100000  926596  7 (4+3)     113.75   16.25 s     17.79 s       4830.5

    exponent        per iter, p (a + bT^p)  total CPU 10^4->10^5  phase-2 iter  memory 10^4->10^5
    gauss-newton    0.54 (0.91 now)         1.06 (0.86 now)                     0.83 (0.81 now)
    vi-mean-field   1.00                    1.36                  0.99          0.90
    vi-structured   1.07                    0.87                  0.92          0.92

Against the issue's targets at T = 10^5, M = 1000 (from dead reckoning, the EKF start being out of reach):
structured VI 114 s (target 120 s: met); Gauss-Newton 85 s then (target 30 s: missed, 34
iterations), now 28-31 s on the loaded machine and 22 s timed by parts (below); the mean field 235 s (target
60 s: missed, 18 sampled iterations against 4 at 10^4: ``slamedu/estimators/variational/natural.py`` says why).

Gauss-Newton's long-run path (``GaussNewtonSmoother(long_run=5000)``, runs of more than 5000 steps; shorter
runs, every lesson's and the 5000 x 200 GTSAM benchmark, are as they were). Of the 34 iterations at 10^5, 30
crept along the rigid motion of the whole solution, which one motion factor ties to the start (ten successive
steps parallel to 1e-4, each 0.7-0.9 of the last): each point is now moved by the rigid motion the objective
prefers (``slamedu/estimators/smoothers/gauge.py``). The start kept the first lap's drift in its map, objective
6.80e6 against the optimum's 0.925e6: its first 1600 steps are now solved whole (2 iterations) before the later
stretches are localised against their map, 0.99e6. And each stretch's graph holds only the landmarks it sees
(its dense matrices were (150 + 2M)^2, 2150^2), with the fused small-problem passes: the start 28.3 s -> about
4 s. The MAP: at 10^5 the objective 925356.2400 against 925356.3539 before (the optimum, iterated to 1e-13,
925356.2398); pose RMSE against the truth 1.68 m against 0.71 m before, because before stopped short along the
rigid rotation: at T = 30,000 the old iteration run to 1e-13 reaches RMSE 0.960 m, the new one 0.961 m, the old
default 1.238 m. Measured 24 Dec 2026 on the shared machine, ``python benchmarks/bench_linear_t.py --full
--methods gauss-newton``, before (the code before the long-run path, under load 4-6: CPU times some 40 % above
the quiet machine's, 117.93 s against 84.65 s) and after:

    method          T       K       iters  CPU [s]  wall [s]  peak [MB]   (before, same session: iters, CPU, peak)
    gauss-newton    1000    9112    6      1.17     1.13      171.3       6, 1.79, 171.3 (T = 1000 is not a long run)
    gauss-newton    10000   92583   3      3.49     3.57      432.4       10, 10.57, 447.5
    gauss-newton    100000  926596  3      31.39    51.33     2813.1      34, 117.93, 2994.0

(the final code, rerun at load 2.4-3.2, wall 51 s against 31 s CPU in the 10^5 row; the same long-run path
right after the before run gave 3.86 s at 10^4 and 28.02 s, 2814.5 MB at 10^5.)

    exponents: total CPU 10^4 -> 10^5 0.95 (1.05 before), memory 0.81 (0.83), p (a + bT^p) 0.98 (0.53)

At 10^5, one run timed by parts (load 3.4): 21.9 s CPU, of which the start 4.2 s, the three
whole-run iterations 12.0 s (two factorisations, 2.5-3 s each, and the one-off block layout), the Laplace
marginals 5.8 s.

The mean field after its phase-2 jump (``natural.extrapolation``: the plain iteration had been converging along
the map's slow turn about the start, gains falling by 0.87 an iteration) and the line search that gives up on
negligible steps; ``--full --methods vi-mean-field``, 24 Dec 2026, the machine loaded by other jobs for the
10^4 and 10^5 rows (wall 2x CPU: the CPU times are inflated too, so compare the iterations):

    method          T       K       iters       CPU [s]  per iter    phase-2 iter  peak [MB]
    vi-mean-field   1000    9112    7 (4+3)     1.92     0.274 s     0.299 s       124.7
    vi-mean-field   10000   92583   8 (4+4)     17.93    2.242 s     1.738 s       326.5
    vi-mean-field   100000  926596  10 (4+6)    146.75   14.68 s     12.85 s       2931.9

and, quiet, the same session, ``--steps 1000,10000 --landmarks 1000 --fresh --methods vi-mean-field``, before
(main's code) -> after: T = 1000 7 (4+3) both, 2.33 -> 1.39 s CPU, phase-2 iteration 0.523 -> 0.210 s (its
line search had halved a step for nothing); T = 10^4 8 (4+4) both, 9.88 -> 10.47 s (the same work: noise). At
10^5 the iterations fall 4 + 18 -> 4 + 6 (ELBO 3462184.42 -> 3462185.03 from the same start, in a script that
times the fit alone: 198 -> 132 s CPU); the run is still 147 s against the 60 s target: the start built stretch
by stretch takes some 28 s, phase 1 15-25 s, and a phase-2 iteration 10-13 s, of which the sparse factorisation
of J^T J for the mean's step is about 40 % (profiled at T = 30,000: 1.85 s of each 3.8 s iteration, both phases).
The issue's T = 32,000, M = 100 from the EKF, same session: 19 (4+15) -> 13 (4+9) iterations, 39.16 -> 26.54 s CPU,
peak 685 -> 740 MB (a jump holds one more evaluation, the one it may fall back to).

The variational smoothers' long-run path (``VariationalSmoother(long_run=5000)``, runs of more than 5000 steps:
the Gauss-Newton smoother's long-run start; for the mean field, its mean steps by CG on the last factorisation
and one sampled evaluation an iteration; docs/theory/variational.md, "Long runs"). ``--full --methods
gauss-newton,vi-mean-field,vi-structured``, 24 Dec 2026, the shared machine in one of its slow hours (the
Gauss-Newton row, whose code did not change, 43.7 s against 29.9 s the day before):

    method          T       K       iters      CPU [s]  per iter      phase-2 iter  peak [MB]
    gauss-newton    1000    9112    6          1.56     0.260 s                     154.5
    vi-mean-field   1000    9112    7 (4+3)    1.63     0.233 s       0.294 s       122.4   (T = 1000: not a long run)
    vi-structured   1000    9112    8 (4+4)    4.87     0.608 s       0.871 s       246.6
    gauss-newton    10000   92583   3          5.53     1.843 s                     432.7
    vi-mean-field   10000   92583   4 (2+2)    6.42     1.604 s       1.459 s       377.5
    vi-structured   10000   92583   5 (2+3)    23.24    4.648 s       4.859 s       732.1
    gauss-newton    100000  926596  3          43.71    14.57 s                     2810.8
    vi-mean-field   100000  926596  5 (2+3)    79.97    15.99 s       17.11 s       2673.0
    vi-structured   100000  926596  4 (2+2)    170.26   42.57 s       51.03 s       4769.7

    exponent        p (largest two)  p (a + bT^p)  total CPU  phase-2 iter  memory
    gauss-newton    0.90             0.91          0.90                     0.81
    vi-mean-field   1.00             1.02          1.10       1.07          0.85
    vi-structured   0.96             0.97          0.86       1.02          0.81

The machine's speed moved by half within the hour, so the targets are judged side by side
(``benchmarks/bench_long_run.py --before 7b6d3e9``, before / after one after the other, each in its own
process): the mean field 131.61 -> 57.48 s CPU (0.44; in two earlier pairs 119.70 -> 44.87 and 220.96 -> 82.87 s,
0.37), structured VI 128.42 -> 94.33 s (0.73; 184.19 -> 123.70 s earlier), its pose RMSE 7.42 -> 2.40 m.

Memory is linear in T (exponents 0.83-0.92). Before the chunked V, at T = 10^4: one factorisation of the
information matrix 2.91 -> 0.48 s CPU and its marginal blocks 4.67 -> 1.25 s, the memory they add 1,241 ->
254 MB (498 MB at T = 30,000; the dense V alone would be 4.8 GB at T = 10^5); at 5000 x 200, where a lap is 80
steps and every column is carried, Gauss-Newton from the EKF takes the same 0.60 s as before.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402
import torch  # noqa: E402

from slamedu.estimators import registry  # noqa: E402
from slamedu.estimators.registry import Options  # noqa: E402
from slamedu.experiments.bench import TIMING_MMAP_THRESHOLD, cost_quantity, fit_power_with_floor, fit_slope, measure, prepare, t_exponents  # noqa: E402

torch.set_num_threads(1)

METHODS = ("ekf", "fastslam", "fixed-lag", "gauss-newton", "vi-mean-field", "vi-structured")
WHOLE_RUN = ("gauss-newton", "vi-mean-field", "vi-structured")  # iterate over the whole run


def _sizes(text):
    return tuple(int(v) for v in text.split(","))


def _row_in_child(method, n_steps, landmarks, start, incremental):
    """One row measured in a fresh Python process (``--row``): its peak memory is the run's own, not what
    an earlier run in the same process left mapped (glibc reuses freed heap, so a reused process reads low)."""
    command = [sys.executable, os.path.abspath(__file__), "--row", method, str(n_steps), "--landmarks", str(landmarks),
               "--start", start, "--incremental", str(incremental)]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _one_row(method, n_steps, landmarks, options, start):
    """``--row``: warm up on a small world, then measure one (method, T) and print it as JSON."""
    warm = prepare(min(200, n_steps), landmarks, options, start=registry.get(method).is_smoother and start == "ekf")
    measure(method, warm[0].n_steps, landmarks, options, prepared=warm, mmap_threshold=TIMING_MMAP_THRESHOLD)
    prepared = prepare(n_steps, landmarks, options, start=registry.get(method).is_smoother and start == "ekf")
    row = measure(method, n_steps, landmarks, options, prepared=prepared, mmap_threshold=TIMING_MMAP_THRESHOLD)
    print(json.dumps({k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="T = 500, 1000, 2000 at M = 50")
    parser.add_argument("--full", action="store_true", help="T = 1000, 10000, 100000 at M = 1000")
    parser.add_argument("--steps", type=_sizes, help="T values, e.g. 1000,10000")
    parser.add_argument("--landmarks", type=int, help="M (default 100; 50 with --quick, 1000 with --full)")
    parser.add_argument("--methods", default=",".join(METHODS), help="registry names, comma-separated")
    parser.add_argument("--start", choices=("ekf", "dead-reckoning"), help="the smoothers' start")
    parser.add_argument("--incremental", type=int, help="the smoothers' stretch from dead reckoning (default 400; 50 at M > 200)")
    parser.add_argument("--fresh", action="store_true", help="each row in a fresh process (default with --full)")
    parser.add_argument("--row", nargs=2, metavar=("METHOD", "T"), help=argparse.SUPPRESS)
    parser.add_argument("--budget", type=float, default=300.0, help="skip a filter predicted to take longer [s]")
    args = parser.parse_args(argv)
    steps = args.steps or ((500, 1000, 2000) if args.quick else (1000, 10_000, 100_000) if args.full else (1000, 10_000))
    landmarks = args.landmarks or (50 if args.quick else 1000 if args.full else 100)
    start = args.start or ("ekf" if landmarks <= 200 else "dead-reckoning")
    methods = registry.parse_methods(args.methods)
    fresh = args.fresh or args.full
    incremental = args.incremental or (400 if landmarks <= 200 else 50)
    options = Options(n_particles=100, progress=False, initial=start, incremental=incremental)
    if args.row:
        return _one_row(args.row[0], int(args.row[1]), landmarks, options, start)
    print(f"circuits of M = {landmarks}, T = {', '.join(map(str, steps))}; smoothers from "
          f"{'the EKF-SLAM estimate' if start == 'ekf' else f'dead reckoning (stretches of {incremental} steps)'}; CPU time of this process "
          f"(wall beside it), one thread; torch {torch.__version__}, numpy {np.__version__}")
    print(f"command: python {' '.join(sys.argv)}")

    if fresh:
        print("each row in a fresh process (--fresh), after a warm-up run on 200 steps in it")
    else:
        warm = prepare(min(200, min(steps)), landmarks, options)  # one-time costs (imports, first calls) off the clock
        for method in methods:
            measure(method, warm[0].n_steps, landmarks, options, prepared=warm, mmap_threshold=TIMING_MMAP_THRESHOLD)

    rows, per_step_cpu = [], {}
    header = (f"| {'method':14s} | {'T':>7s} | {'K':>8s} | {'iters':>10s} | {'CPU [s]':>8s} | {'wall [s]':>8s} | "
              f"{'CPU per iter/step':>17s} | {'phase-2 iter':>12s} | {'peak [MB]':>9s} |")
    print("\n" + header + "\n|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    for n_steps in sorted(steps):
        smoothers = [m for m in methods if registry.get(m).is_smoother]
        prepared = None if fresh else prepare(n_steps, landmarks, options, start=bool(smoothers) and start == "ekf")
        for method in methods:
            if method not in WHOLE_RUN and method in per_step_cpu:
                predicted = per_step_cpu[method] * n_steps
                if predicted > args.budget:
                    print(f"| {method:14s} | {n_steps:7d} | skipped: predicted {predicted:.0f} s CPU > --budget {args.budget:.0f} s |")
                    continue
            if fresh:
                row = {"sweep": "T", **_row_in_child(method, n_steps, landmarks, start, incremental)}
            else:
                row = {"sweep": "T", **measure(method, n_steps, landmarks, options, prepared=prepared,
                                               mmap_threshold=TIMING_MMAP_THRESHOLD)}
            whole = method in WHOLE_RUN
            row["unit_cpu_s"] = row["cpu_per_iteration_s"] if whole else row["cpu_s"] / n_steps
            per_step_cpu.setdefault(method, row["cpu_s"] / n_steps)
            rows.append(row)
            unit = f"{row['unit_cpu_s']:.4g} s/iter" if whole else f"{1e3 * row['unit_cpu_s']:.4g} ms/step"
            iters = f"{row['iterations']}" + (f" ({row['phase1_iterations']}+{row['iterations'] - row['phase1_iterations']})"
                                             if row["phase1_iterations"] != "" else "")
            print(f"| {method:14s} | {n_steps:7d} | {row['n_obs']:8d} | {iters:>10s} | {row['cpu_s']:8.2f} | "
                  f"{row['time_s']:8.2f} | {unit:>17s} | {row['cpu_per_phase2_iteration_s']:10.4g} s | "
                  f"{row['peak_mb']:9.1f} |", flush=True)

    print(f"\n| {'method':14s} | {'p (largest two)':>15s} | {'p (a + bT^p)':>12s} | {'a [s]':>8s} | "
          f"{'total CPU ~T^':>13s} | {'phase-2 iter ~T^':>16s} | {'memory ~T^':>10s} |")
    print("|---|---|---|---|---|---|---|")
    exponents = t_exponents(rows)  # what `slamedu bench` prints as cost~T^
    for method in methods:
        mine = sorted((r for r in rows if r["method"] == method), key=lambda r: r["n_steps"])
        if len(mine) < 2:
            continue
        sizes = [r["n_steps"] for r in mine]
        last = slice(-2, None)
        cost = [r[cost_quantity(r)] for r in mine]  # an iteration's CPU time, or the whole run's: linear in T is 1
        a, _, p = fit_power_with_floor(sizes, cost)
        print(f"| {method:14s} | {exponents[method]:15.2f} | {p:12.2f} | "
              f"{a:8.3g} | {fit_slope(sizes[last], [r['cpu_s'] for r in mine][last]):13.2f} | "
              f"{fit_slope(sizes[last], [r['cpu_per_phase2_iteration_s'] for r in mine][last]):16.2f} | "
              f"{fit_slope(sizes[last], [r['peak_mb'] for r in mine][last]):10.2f} |")
    return rows


if __name__ == "__main__":
    main()
