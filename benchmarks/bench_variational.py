"""Variational smoother performance: the seed world (both models), the mean field's time against
T up to 10^5 steps (CPU, and GPU when torch sees one), a 5,000-step circuit with the matched
model, and peak memory against the length of the run. The issue-12 targets are printed beside
the measured numbers.

    python benchmarks/bench_variational.py            # the full table (several minutes)
    python benchmarks/bench_variational.py --quick    # smaller circuit and T, fewer memory points

Times are wall clock (``time.perf_counter``) and CPU time of this process
(``time.process_time``; less sensitive to other jobs on a shared machine). BLAS runs on one
thread (``OPENBLAS_NUM_THREADS=1``, set below unless already set): the dense blocks here are
small, and on a busy two-core machine BLAS threads fight each other and cost ten times more.

Reference (not run: PyMC is not installed): the seed notebook's PyMC3 mean-field ADVI ran
200,000 iterations in 425 s and ended at a loss of 1,879 nats (an ELBO of -1,879).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import slamedu as se  # noqa: E402

SEED_ADVI = {"iterations": 200_000, "seconds": 425.0, "elbo": -1879.0}


def timed(estimator, data, initial=None):
    wall, cpu = time.perf_counter(), time.process_time()
    est = estimator.run(data, initial=initial)
    return est, time.perf_counter() - wall, time.process_time() - cpu


def distance_to_map(est, reference):
    poses = np.linalg.norm(est.poses[:, :2] - reference.poses[:, :2], axis=1).max()
    landmarks = np.linalg.norm(est.landmarks - reference.landmarks, axis=1).max()
    return max(poses, landmarks)


def row(name, est, wall, cpu, reference, best=None):
    info = est.info
    elbo = info.get("elbo", np.nan)
    history = info["elbo_history"]
    final_phase = history[info.get("sampled_from", 0):]  # the sampled ELBO when there is a phase 2
    final_phase = final_phase if len(final_phase) else history
    gap = np.max(final_phase) - elbo
    to_best = (best - elbo) if best is not None and np.isfinite(elbo) else np.nan
    iterations = info.get("iterations", "")
    print(f"| {name:38s} | {wall:8.3f} | {cpu:8.3f} | {iterations!s:>6} | {elbo:12.2f} | {gap:8.2g} | "
          f"{to_best:9.3g} | {100 * distance_to_map(est, reference):9.2f} |")


def header(title):
    print(f"\n### {title}\n")
    print("| method                                 | wall [s] | CPU [s]  | iters  | ELBO [nats]  | "
          "gap [n] | below opt | to MAP [cm] |")
    print("|---|---|---|---|---|---|---|---|")


def bench_seed(adam_steps):
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    model = world.model()
    gn, wall, cpu = timed(se.GaussNewtonSmoother(model, progress=False), data)
    header("seed world, the seed's model (T=40, M=4)")
    print(f"| {'Gauss-Newton MAP + Laplace':38s} | {wall:8.3f} | {cpu:8.3f} | {gn.info['iterations']:>6} | "
          f"{'':12s} | {'':8s} | {'':9s} | {0.0:9.2f} |")
    results = {}
    for family in ("mean-field", "structured", "full-rank"):
        results[family] = timed(se.VariationalSmoother(model, family=family, progress=False), data)
    best = results["mean-field"][0].info["elbo"]
    for family, (est, wall, cpu) in results.items():
        row(f"VI {family}, natural", est, wall, cpu, gn, best if family == "mean-field" else None)
    for start, initial in (("dead reckoning", "dead-reckoning"), ("the MAP", gn)):
        est, wall, cpu = timed(se.VariationalSmoother(model, optimizer="adam", max_iterations=adam_steps,
                                                      progress=False), data, initial)
        row(f"VI mean-field, Adam from {start}", est, wall, cpu, gn, best)
    print(f"| {'seed: PyMC3 ADVI (quoted, not run)':38s} | {SEED_ADVI['seconds']:8.0f} | {'':8s} | "
          f"{SEED_ADVI['iterations']:>6} | {SEED_ADVI['elbo']:12.2f} | {'':8s} | {'':9s} | {'':9s} |")
    print("\ngap: best ELBO of the run's last phase minus its final ELBO; below opt: the natural mean-field "
          "optimum minus this run's ELBO (Adam: its noisy last step; mean-field runs only). The seed's ELBO is "
          "on the unwrapped model, whose optimum (from the MAP) is the same -1,608.4.")
    print(f"\ntargets: structured VI (true VI, cubature) under 0.2 s: {results['structured'][1]:.3f} s wall, "
          f"{results['structured'][2]:.3f} s CPU; mean field under 0.05 s: {results['mean-field'][1]:.3f} s wall, "
          f"{results['mean-field'][2]:.3f} s CPU")

    print("\n### seed world, matched model: structured VI against the Laplace Gaussian\n")
    matched = world.model(matched=True)
    gn_matched = se.GaussNewtonSmoother(matched, progress=False).run(data)
    est, wall, cpu = timed(se.VariationalSmoother(matched, family="structured", progress=False), data)
    ours, ours_se = est.posterior.sampled_elbo(20000, seed=1)
    theirs, theirs_se = gn_matched.posterior.sampled_elbo(20000, seed=1)
    moved = np.linalg.norm(est.poses[:, :2] - gn_matched.poses[:, :2], axis=1)
    print(f"structured VI: {wall:.3f} s, {est.info['iterations']} iterations, converged {est.info['converged']}; "
          f"sampled ELBO {ours:.2f} +- {ours_se:.2f} nats, Laplace Gaussian {theirs:.1f} +- {theirs_se:.1f} "
          f"(target: at least 1 nat above: {ours - theirs:.1f} above)")
    print(f"its mean moves from the MAP by {moved.max():.3f} m at most, {moved.mean():.3f} m on average (poses)")


def bench_mean_field_scaling(lengths, n_landmarks):
    """The mean field's cost against T, started from an EKF-SLAM estimate (as ``compare`` does: on long
    runs a start from dead reckoning costs many more iterations, see lesson 6); the EKF's time is not counted."""
    import torch

    print(f"\n### mean-field VI (natural) against T (circuit, M={n_landmarks}, matched model, from the EKF)\n")
    print("| T | observations | iterations | converged | CPU wall [s] | CPU time [s] | wall per iteration [s] | "
          "GPU wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    gpu = torch.cuda.is_available()
    for n_steps in lengths:
        world = se.scenarios.circuit(n_steps, n_landmarks)
        data = se.simulate(world, seed=0)
        model = world.model(matched=True)
        start = se.EKFSLAM(model, progress=False).run(data)
        est, wall, cpu = timed(se.VariationalSmoother(model, family="mean-field", progress=False), data, start)
        gpu_wall = "skipped"
        if gpu:
            smoother = se.VariationalSmoother(model, family="mean-field", progress=False, device="cuda")
            gpu_wall = f"{timed(smoother, data, start)[1]:.3f}"  # (the first CUDA call includes its start-up)
        iterations = est.info["iterations"]
        print(f"| {n_steps} | {data.n_obs} | {iterations} | {est.info['converged']} | {wall:.3f} | {cpu:.3f} | "
              f"{wall / iterations:.4f} | {gpu_wall} |", flush=True)
    if not gpu:
        print("\nGPU: skipped (torch.cuda.is_available() is False on this machine)")


def bench_circuit(n_steps, n_landmarks):
    world = se.scenarios.circuit(n_steps, n_landmarks)
    data = se.simulate(world, seed=0)
    model = world.model(matched=True)
    gn, wall, cpu = timed(se.GaussNewtonSmoother(model, progress=False), data)
    header(f"circuit T={n_steps}, M={n_landmarks}, matched model ({data.n_obs} observations)")
    print(f"| {'Gauss-Newton MAP + Laplace':38s} | {wall:8.3f} | {cpu:8.3f} | {gn.info['iterations']:>6} | "
          f"{'':12s} | {'':8s} | {'':9s} | {0.0:9.2f} |")
    for family in ("structured", "mean-field"):
        est, wall, cpu = timed(se.VariationalSmoother(model, family=family, progress=False), data)
        row(f"VI {family}, natural", est, wall, cpu, gn)
        if family == "structured":
            print(f"\ntarget: structured VI under 10 s: {wall:.1f} s wall, {cpu:.1f} s CPU\n")
        print(f"|   pose RMSE {se.metrics.summary(est, data)['pose_rmse']:.3f} m "
              f"(MAP {se.metrics.summary(gn, data)['pose_rmse']:.3f} m) | | | | | | | |")


def memory_child(n_steps, n_landmarks, family):
    """Run one fit; print the process's peak RSS (MiB) and the fit's peak numpy/scipy heap (tracemalloc)."""
    import resource
    import tracemalloc

    world = se.scenarios.circuit(n_steps, n_landmarks)
    data = se.simulate(world, seed=0)
    smoother = se.VariationalSmoother(world.model(matched=True), family=family, progress=False)
    tracemalloc.start()
    smoother.run(data)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    print(f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} {peak:.1f}")


def bench_memory(lengths, n_landmarks):
    print(f"\n### peak memory of one fit (fresh process each; M={n_landmarks}, matched model)\n")
    print("| T | family | process peak RSS [MiB] | fit's peak numpy heap [MiB] (tracemalloc) |")
    print("|---|---|---|---|")
    for family in ("structured", "mean-field"):
        for n_steps in lengths:
            out = subprocess.run([sys.executable, __file__, "--memory-child", str(n_steps), str(n_landmarks), family],
                                 capture_output=True, text=True, check=True).stdout.split()
            rss, heap = float(out[-2]), float(out[-1])
            print(f"| {n_steps} | {family} | {rss:.0f} | {heap:.1f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a 1,000-step circuit and fewer memory points")
    parser.add_argument("--scaling-only", action="store_true", help="only the mean field's time against T")
    parser.add_argument("--memory-child", nargs=3, metavar=("T", "M", "FAMILY"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_child:
        memory_child(int(args.memory_child[0]), int(args.memory_child[1]), args.memory_child[2])
        return
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, torch threads "
          f"{__import__('torch').get_num_threads()}, {os.cpu_count()} CPUs")
    if args.scaling_only:
        bench_mean_field_scaling((1000, 10_000) if args.quick else (1000, 10_000, 100_000), 50)
        return
    bench_seed(adam_steps=5000 if args.quick else 40000)
    bench_mean_field_scaling((1000, 10_000) if args.quick else (1000, 10_000, 100_000), 50)
    bench_circuit(*((1000, 50) if args.quick else (5000, 200)))
    bench_memory((500, 1000) if args.quick else (1000, 2000, 4000), 100 if not args.quick else 50)


if __name__ == "__main__":
    main()
