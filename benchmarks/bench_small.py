"""Small problems: Gauss-Newton on the seed world, before and after the small-problem path, and GTSAM.

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_small.py
    ... benchmarks/bench_small.py --before e0d47a5 --rounds 5 --repeat 200
    ... benchmarks/bench_small.py --numba-path /tmp/numba_pkgs   # also the compiled kernels

The whole ``GaussNewtonSmoother(model, progress=False).run(data)`` of the seed world (T = 40, M = 4,
48 observations, 128 unknowns), graph built inside and Laplace marginals included, with the seed's
model and with the matched one. "before" is the package at commit ``--before`` (extracted with
``git archive`` into a temporary folder), "after" the working tree; each runs in its own child
process, and the rounds alternate before / after / GTSAM so that the machine's load falls on all
alike. "after" is the fused numpy path (numba absent); with ``--numba-path`` (or numba installed:
then both "after" rows use it) also the compiled kernels of
:mod:`slamedu.estimators.smoothers.small_kernels`. Each child times ``--repeat`` runs after a warm-up and reports the best CPU time
(``time.process_time``) and the best and median wall time; the table shows the best over rounds.

GTSAM (``pip install gtsam``; skipped when it does not import) solves a problem of the same size and
structure: ``BetweenFactorPose2`` odometry from the same controls, ``BearingRangeFactor2D`` for the
same measurements, the same landmark prior and start, from the same dead-reckoned initial values,
default ``LevenbergMarquardtParams``. Its motion factor is GTSAM's own (noise in the pose's frame),
so its optimum is close to, not the same as, slamedu's. Its graph building and its LM
(``optimize()``) are timed apart; the issue's target compares slamedu's whole run with GTSAM's LM
alone. One BLAS thread throughout.

Printed by ``bench_small.py --rounds 3 --repeat 100 --numba-path /tmp/numba_pkgs`` (numba 0.68.1,
gtsam 4.3.0, numpy 2.4.6), Dec 2026, on the shared 2-core machine under load (load average about 10,
hence wall medians far above the CPU bests; compare the CPU column)::

    Seed world, one BLAS thread; best of 3 rounds x 100 runs (ms); before = e0d47a5, after = working tree
    model          what                               iterations  CPU best wall best wall median
    seed model     slamedu GN run (before)                     9      2.75      2.75        7.21
    seed model     slamedu GN run (after)                      9      1.69      1.68        3.96
    seed model     slamedu GN run (after, numba)               9      0.97      0.97        1.15
    seed model     GTSAM LM optimize() alone                   5      1.11      1.11        1.23
    seed model     GTSAM graph building (CPU)                         0.34
    seed model     max |x_after - x_before| = 4.4e-14
    matched model  slamedu GN run (before)                    16      4.60      4.60        9.08
    matched model  slamedu GN run (after)                     16      2.74      2.73        7.36
    matched model  slamedu GN run (after, numba)              16      1.49      1.48        1.79
    matched model  GTSAM LM optimize() alone                   6      1.32      1.32        1.47
    matched model  GTSAM graph building (CPU)                         0.34
    matched model  max |x_after - x_before| = 3.3e-12
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _times(function, repeat):
    function()
    cpu, wall = [], []
    for _ in range(repeat):
        c, w = time.process_time(), time.perf_counter()
        function()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return {"cpu": min(cpu), "wall": min(wall), "wall_median": float(np.median(wall))}


def child_slamedu(repeat):
    import warnings

    import slamedu as se

    warnings.simplefilter("ignore")
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    out = {}
    for name, matched in (("seed model", False), ("matched model", True)):
        smoother = se.GaussNewtonSmoother(world.model(matched=matched), progress=False)
        estimate = smoother.run(data)
        out[name] = {**_times(lambda: smoother.run(data), repeat), "iterations": estimate.info["iterations"],
                     "objective": estimate.info["objective"], "x": estimate.info["x"].tolist()}
    return out


def _gtsam_problem(model, data, x0=None):
    """A function that builds GTSAM's graph and initial values of ``data`` (from ``x0``, 3T + 2M
    numbers; default the dead-reckoned start slamedu's Gauss-Newton takes)."""
    import gtsam

    from slamedu.factors import FactorGraph

    x0 = FactorGraph(model, data).initial_guess() if x0 is None else np.asarray(x0, float)
    T, M = data.n_steps, data.n_landmarks
    motion_sigmas = np.sqrt(np.diag(model.motion_noise))
    obs_sigmas = np.sqrt(np.diag(model.obs_noise))[::-1]  # GTSAM's order: bearing, range
    distance, direction = model.motion.move(np.zeros(T), data.controls)
    turn = model.motion.turn(data.controls)
    first = model.motion.f(data.start_pose, data.controls[0])

    def build():
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        pose, point = (lambda t: gtsam.symbol("x", t)), (lambda j: gtsam.symbol("l", j))
        motion_noise = gtsam.noiseModel.Diagonal.Sigmas(motion_sigmas)
        obs_noise = gtsam.noiseModel.Diagonal.Sigmas(obs_sigmas)
        prior_noise = gtsam.noiseModel.Isotropic.Sigma(2, model.landmark_prior_std)
        graph.add(gtsam.PriorFactorPose2(pose(0), gtsam.Pose2(*first), motion_noise))
        for t in range(1, T):
            step = gtsam.Pose2(distance[t] * np.cos(direction[t]), distance[t] * np.sin(direction[t]), turn[t])
            graph.add(gtsam.BetweenFactorPose2(pose(t - 1), pose(t), step, motion_noise))
        for k in range(data.n_obs):
            graph.add(gtsam.BearingRangeFactor2D(pose(int(data.obs_step[k])), point(int(data.obs_landmark[k])),
                                                 gtsam.Rot2.fromAngle(data.obs_z[k, 1]), data.obs_z[k, 0], obs_noise))
        for j in range(M):
            graph.add(gtsam.PriorFactorPoint2(point(j), np.asarray(model.landmark_prior_mean, float), prior_noise))
        for t in range(T):
            values.insert(pose(t), gtsam.Pose2(*x0[3 * t: 3 * t + 3]))
        for j in range(M):
            values.insert(point(j), x0[3 * T + 2 * j: 3 * T + 2 * j + 2])
        return graph, values

    return build


def child_gtsam(repeat):
    import gtsam

    import slamedu as se

    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    out = {}
    for name, matched in (("seed model", False), ("matched model", True)):
        build = _gtsam_problem(world.model(matched=matched), data)
        graph, values = build()
        optimiser = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
        optimiser.optimize()
        lm = _times(lambda: gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
                    .optimize(), repeat)
        out[name] = {**lm, "build": _times(build, repeat)["cpu"], "iterations": optimiser.iterations()}
    return out


def _child(which, path, repeat, extra=None):
    env = {**os.environ, "PYTHONPATH": path if extra is None else path + os.pathsep + extra}
    result = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", which, "--repeat", str(repeat)],
                            env=env, capture_output=True, text=True, check=True, cwd=path)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="e0d47a5", help="commit of the 'before' package")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=100)
    parser.add_argument("--numba-path", help="a folder holding numba (pip install --target DIR numba llvmlite) "
                        "when the environment has none: adds the row 'after, numba kernels'")
    parser.add_argument("--child", choices=("slamedu", "gtsam"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps((child_slamedu if args.child == "slamedu" else child_gtsam)(args.repeat)))
        return
    try:
        import gtsam  # noqa: F401
        have_gtsam = True
    except ImportError:
        have_gtsam = False
    with tempfile.TemporaryDirectory() as before_root:
        archive = subprocess.run(["git", "archive", args.before, "slamedu"], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", before_root], input=archive.stdout, check=True)
        runs = {"before": [], "after": [], "numba": [], "gtsam": []}
        for _ in range(args.rounds):
            runs["before"].append(_child("slamedu", before_root, args.repeat))
            runs["after"].append(_child("slamedu", ROOT, args.repeat))
            if args.numba_path:
                runs["numba"].append(_child("slamedu", ROOT, args.repeat, args.numba_path))
            if have_gtsam:
                runs["gtsam"].append(_child("gtsam", ROOT, args.repeat))
    print(f"Seed world, one BLAS thread; best of {args.rounds} rounds x {args.repeat} runs (ms); "
          f"before = {args.before}, after = working tree")
    print(f"{'model':14s} {'what':34s} {'iterations':>10s} {'CPU best':>9s} {'wall best':>9s} {'wall median':>11s}")
    for name in ("seed model", "matched model"):
        rows = [("before", "slamedu GN run (before)"), ("after", "slamedu GN run (after)")]
        if args.numba_path:
            rows.append(("numba", "slamedu GN run (after, numba)"))
        if have_gtsam:
            rows.append(("gtsam", "GTSAM LM optimize() alone"))
        for key, label in rows:
            best = lambda field: 1e3 * min(r[name][field] for r in runs[key])  # noqa: E731
            print(f"{name:14s} {label:34s} {runs[key][0][name]['iterations']:10d} {best('cpu'):9.2f} "
                  f"{best('wall'):9.2f} {best('wall_median'):11.2f}")
        if have_gtsam:
            print(f"{name:14s} {'GTSAM graph building (CPU)':34s} {'':10s} "
                  f"{1e3 * min(r[name]['build'] for r in runs['gtsam']):9.2f}")
        gap = max(float(np.abs(np.subtract(r[name]["x"], runs["before"][0][name]["x"])).max())
                  for r in runs["after"] + runs["numba"])
        print(f"{name:14s} max |x_after - x_before| = {gap:.2g}")
    if not have_gtsam:
        print("GTSAM not importable: the issue's number for its LM is 1.6 ms (not measured here)")


if __name__ == "__main__":
    main()
