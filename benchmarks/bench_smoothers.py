"""The smoothers on the seed world and on long circuits: time, iterations, error, memory.

    .venv/bin/python benchmarks/bench_smoothers.py            # everything (a few minutes)
    .venv/bin/python benchmarks/bench_smoothers.py --quick    # smaller long runs
    .venv/bin/python benchmarks/bench_smoothers.py --solver   # only section 0 (old and new solver)

Sections (each a function returning rows, so other scripts and lessons can import them):

0. ``solver_rows`` / ``factorisation_rows``: the solver before the shared core (``legacy_*.py``,
   commit b84cd86) and the new one side by side, with issue 13's targets: 5000x200 circuit, matched
   model, from the EKF estimate (< 0.9 s) and from dead reckoning (< 2 s, same optimum); the seed
   world (< 5 ms); Laplace marginals at 5000x200 (< 0.3 s); the structured VI's factorisation and
   marginal blocks at 5000x200 (< 0.3 s); and the candidate factorisations of that matrix
   (SuperLU, the banded-chain + landmark Schur core, cholespy when importable).

1. ``seed_rows``: Gauss-Newton on the seed world, with the seed's model and the matched one
   (best of ``repeat`` runs; the issue's target is about 20 ms). The small-problem path before and
   after, beside GTSAM, is ``benchmarks/bench_small.py``.
2. ``scaling_rows``: Gauss-Newton on circuits of T = 1000, 2000, 5000 steps with 200 landmarks and
   the matched model, from dead reckoning: time (MAP and Laplace marginals separately),
   iterations, RMSE and peak resident memory above the start (``slamedu.bench.PeakMemory``),
   to show that memory grows linearly in T (target for T = 5000: under 2 s); for T = 5000 also
   with ``FAST_DAMPING`` and started from an EKF-SLAM estimate.
3. ``wrap_rows``: wrapped against unwrapped heading residuals on circuits that cross +-pi.
4. ``stall_rows``: the seed's noise (motion sd 0.1 simulated, 0.01 assumed; observations sd 0.01)
   on a long circuit: Levenberg-Marquardt from dead reckoning stalls far from the truth, started
   from an EKF-SLAM estimate it converges.
5. ``variational_rows``: the place for the variational smoother's mean-field and structured rows.

BLAS runs single-threaded by default (``--threads N`` to change): on a shared machine threads
competing for cores make the dense products slower, not faster. Times are wall clock
(``time.perf_counter``) and vary by tens of percent with the load; the CPU column
(``time.process_time``, this process only) is what to compare across a busy machine.
"""
from __future__ import annotations

import argparse
import os
import sys

if __name__ == "__main__":
    _threads = sys.argv[sys.argv.index("--threads") + 1] if "--threads" in sys.argv else "1"
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _threads

import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu.experiments.bench import PeakMemory  # noqa: E402
from slamedu.linalg import SlamStructure  # noqa: E402
from slamedu.estimators.variational.expectations import marginal_blocks as vi_marginal_blocks  # noqa: E402
from slamedu.estimators.variational.families import make_family  # noqa: E402
from slamedu.factors import FactorGraph  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import legacy_gauss_newton  # noqa: E402
import legacy_laplace  # noqa: E402
import legacy_sparse_gaussian  # noqa: E402

#: A cautious start of the damping that is let go quickly: fewer iterations on long runs.
FAST_DAMPING = dict(initial_lambda=0.1, max_lambda_decrease=10.0)
#: The seed notebook's noise on a long circuit (see ``stall_rows``).
SEED_NOISE = dict(motion_std=(0.1, 0.1, 0.1), obs_std=(0.01, 0.01), assumed_motion_std=(0.01, 0.01, 0.01))


def _row(label, estimate, data, memory=None, **extra):
    summary = se.metrics.summary(estimate, data)
    row = {
        "label": label, "method": estimate.method, "n_steps": data.n_steps, "n_landmarks": data.n_landmarks,
        "n_obs": data.n_obs, "time_s": estimate.runtime_s,
        "optimise_s": estimate.info.get("optimise_s", float("nan")),
        "laplace_s": estimate.info.get("laplace_s", float("nan")),
        "iterations": estimate.info.get("iterations", ""), "converged": estimate.info.get("converged", ""),
        "pose_rmse": summary["pose_rmse"], "landmark_rmse": summary["landmark_rmse"],
        "dead_reckoning_rmse": se.metrics.dead_reckoning_summary(data)["pose_rmse"],
        "peak_mb": float("nan") if memory is None else memory.megabytes, "cpu_s": float("nan"),
    }
    row.update(extra)
    return row


def gauss_newton_rows(cases, repeat: int = 1, measure_memory: bool = True, **options) -> list[dict]:
    """Run ``GaussNewtonSmoother(model, **options)`` on each ``(label, model, data)`` of ``cases``.

    The fastest of ``repeat`` runs is kept; peak memory is measured on the first.
    The variational smoother's rows may call this for the Gauss-Newton reference.
    """
    rows = []
    initial = options.pop("initial", None)
    for label, model, data in cases:
        smoother = se.GaussNewtonSmoother(model, progress=False, **options)
        runs, cpu = [], []
        for i in range(repeat):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a stall is what some cases show
                start = time.process_time()
                if measure_memory and i == 0:
                    with PeakMemory() as memory:
                        runs.append(smoother.run(data, initial=initial))
                else:
                    runs.append(smoother.run(data, initial=initial))
                cpu.append(time.process_time() - start)
        best = int(np.argmin([est.runtime_s for est in runs]))
        rows.append(_row(label, runs[best], data, memory if measure_memory else None, cpu_s=cpu[best]))
    return rows


def seed_rows(repeat: int = 20) -> list[dict]:
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    se.GaussNewtonSmoother(world.model(), progress=False).run(data)  # warm-up: imports, first allocations
    cases = [("seed world, seed model", world.model(), data),
             ("seed world, matched model", world.model(matched=True), data)]
    return gauss_newton_rows(cases, repeat=repeat, measure_memory=False)


def scaling_rows(steps=(1000, 2000, 5000), n_landmarks: int = 200, repeat: int = 1,
                 from_ekf: bool = True) -> list[dict]:
    """From dead reckoning at every T; with ``from_ekf`` also the longest run started from an
    EKF-SLAM estimate (the EKF's own time is not counted; it is in the row's label)."""
    cases = []
    for n_steps in steps:
        world = se.scenarios.circuit(n_steps, n_landmarks, seed=0)
        cases.append((f"circuit T={n_steps} M={n_landmarks}, matched", world.model(), se.simulate(world, seed=0)))
    small = se.scenarios.circuit(200, 30, seed=0)
    gauss_newton_rows([("warm-up", small.model(), se.simulate(small, seed=0))], measure_memory=False)
    rows = gauss_newton_rows(cases, repeat=repeat)
    label, model, data = cases[-1]
    rows += gauss_newton_rows([(f"{label}, initial_lambda=0.1, max_lambda_decrease=10", model, data)],
                              measure_memory=False, **FAST_DAMPING)
    if from_ekf:
        ekf = se.EKFSLAM(model, progress=False).run(data)
        rows += gauss_newton_rows([(f"{label}, from EKF-SLAM (EKF {ekf.runtime_s:.1f} s)", model, data)],
                                  measure_memory=False, initial=ekf)
    return rows


def wrap_rows(sizes=((200, 30), (400, 40), (1000, 60))) -> list[dict]:
    rows = []
    for n_steps, n_landmarks in sizes:
        world = se.scenarios.circuit(n_steps, n_landmarks, seed=1)
        data = se.simulate(world, seed=1)
        crossings = int(np.sum(np.abs(np.diff(data.true_poses[:, 2])) > np.pi))
        for wrap in (True, False):
            label = f"circuit T={n_steps} M={n_landmarks} ({crossings} crossings of +-pi), " + \
                    ("wrapped" if wrap else "unwrapped") + " heading residual"
            row = gauss_newton_rows([(label, world.model(), data)], measure_memory=False,
                                    wrap_residuals=wrap, max_iterations=300)[0]
            rows.append(row)
    return rows


def stall_rows(n_steps: int = 1000, n_landmarks: int = 50, max_iterations: int = 100) -> list[dict]:
    """Levenberg-Marquardt from dead reckoning and from an EKF-SLAM estimate, under the seed's noise."""
    world = se.scenarios.circuit(n_steps, n_landmarks, seed=0, **SEED_NOISE)
    data = se.simulate(world, seed=0)
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    rows = [_row(f"seed noise T={n_steps} M={n_landmarks}: EKF-SLAM", ekf, data)]
    for label, initial in (("LM from dead reckoning", "dead-reckoning"), ("LM from the EKF estimate", ekf)):
        rows += gauss_newton_rows([(f"seed noise T={n_steps} M={n_landmarks}: {label}", model, data)],
                                  measure_memory=False, initial=initial, max_iterations=max_iterations)
    return rows


def variational_rows(quick: bool = False) -> list[dict]:
    """VARIATIONAL SMOOTHER ROWS GO HERE (issue 5): mean-field and structured families on the seed
    world and on ``circuit(5000, 200)``, in the same row format (``_row``). Empty until written."""
    return []


def _best(fn, repeat):
    """``((wall s, CPU s), result)``: the fastest of ``repeat`` calls and its result (CPU: this process only)."""
    best = None
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn()
        run = (time.perf_counter() - start, time.process_time() - cpu, out)
        best = run if best is None or run[0] < best[0] else best
        del out, run  # only the fastest result is kept: the others' memory is free for the next run
    return best[:2], best[2]


def _seconds(label, t):
    return f"{label:<66} {t[0]:>8.4f} s wall {t[1]:>8.4f} s CPU"


def solver_rows(n_steps: int = 5000, n_landmarks: int = 200, seed_repeat: int = 40, repeat: int = 3) -> list[str]:
    """Old and new Gauss-Newton, side by side (lines of text: case, solver, seconds, iterations, objective)."""
    lines = [f"{'case':<54} {'solver':<40} {'wall s':>8} {'CPU s':>7} {'MAP s':>7} {'iter':>5} {'fact':>5} "
             f"{'CG':>4} {'conv':>5} {'objective':>16}"]
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    seed_models = (("seed's model", world.model()), ("matched", world.model(matched=True)))
    solvers = {
        # each: (model, data, initial) -> Estimate; the old solver took initial= in its constructor
        "old LM (SuperLU, b84cd86)": lambda m, d, initial=None: legacy_gauss_newton.GaussNewtonSmoother(
            m, progress=False, **({} if initial is None else {"initial": initial})).run(d),
        "new LM (core)": lambda m, d, initial=None: se.GaussNewtonSmoother(
            m, strategy="levenberg-marquardt", progress=False).run(d, initial=initial),
        "new dogleg, factorised every iteration": lambda m, d, initial=None: se.GaussNewtonSmoother(
            m, reuse_factorisation=False, progress=False).run(d, initial=initial),
        "new dogleg (default: CG on last factor)": lambda m, d, initial=None: se.GaussNewtonSmoother(
            m, progress=False).run(d, initial=initial),
    }

    def line(case, name, est, seconds):
        i = est.info  # MAP s: the optimisation alone (the rest is the Laplace marginals)
        return (f"{case:<54} {name:<40} {seconds[0]:>8.4f} {seconds[1]:>7.3f} {i.get('optimise_s', np.nan):>7.4f} "
                f"{i['iterations']:>5} {i.get('n_factorisations', '-'):>5} {i.get('n_cg_steps', '-'):>4} "
                f"{str(i['converged']):>5} {i['objective']:>16.6f}")

    for case, model in seed_models:
        for name, make in solvers.items():
            make(model, data)  # warm-up
            seconds, est = _best(lambda: make(model, data), seed_repeat)
            lines.append(line(f"seed world, {case} (best of {seed_repeat})", name, est, seconds))
    world = se.scenarios.circuit(n_steps, n_landmarks, seed=0)
    data = se.simulate(world, seed=0)
    model = world.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    # Best of ``repeat``: on a virtual machine the first run in a process can pay more for the first
    # touch of its memory (kernel time, page faults) than for its arithmetic.
    label = f"circuit T={n_steps} M={n_landmarks} (best of {repeat})"
    objectives = {}
    for name, make in solvers.items():
        for start, initial in (("EKF", ekf), ("dead reckoning", "dead-reckoning")):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                seconds, est = _best(lambda: make(model, data, initial), repeat)
            objectives[name, start] = est.info["objective"]
            lines.append(line(f"{label}, from {start}", name, est, seconds))
    for name in solvers:
        a, b = objectives[name, "EKF"], objectives[name, "dead reckoning"]
        lines.append(f"{name}: relative objective difference, dead reckoning vs EKF start: {abs(a - b) / b:.2e}")
    return lines


def factorisation_rows(n_steps: int = 5000, n_landmarks: int = 200, repeat: int = 3) -> list[str]:
    """Seconds for each candidate factorisation of one 5000x200 information matrix, and the marginals."""
    from scipy.sparse import linalg as sparse_linalg

    world = se.scenarios.circuit(n_steps, n_landmarks, seed=0)
    data = se.simulate(world, seed=0)
    graph = FactorGraph(world.model(), data)
    information = graph.information(graph.initial_guess()).tocsc()
    rhs = np.ones(information.shape[0])
    structure = SlamStructure(data.n_steps, data.n_landmarks, data.obs_step, data.obs_landmark)
    lines = [f"n = {information.shape[0]}, non-zeros = {information.nnz}; best of {repeat}"]
    options = dict(SymmetricMode=True)
    t, lu = _best(lambda: sparse_linalg.splu(information, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                             options=options), repeat)
    lines.append(_seconds("SuperLU, minimum-degree ordering + factorisation", t))
    order = np.argsort(lu.perm_c)
    permuted = information[order][:, order].tocsc()
    t, _ = _best(lambda: sparse_linalg.splu(permuted, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                            options=options), repeat)
    lines.append(_seconds("SuperLU, ordering reused (numeric factorisation only)", t))
    t, factor = _best(lambda: structure.factorize(information, method="schur"), repeat)
    lines.append(_seconds("core: banded pose chain + landmark Schur (factorisation)", t))
    t, _ = _best(lambda: factor.solve(rhs), repeat)
    lines.append(_seconds("core: one solve", t))
    try:
        from cholespy import CholeskySolverD, MatrixType

        coo = information.tocoo()
        t, _ = _best(lambda: CholeskySolverD(coo.shape[0], coo.row.astype(np.int32), coo.col.astype(np.int32),
                                             coo.data, MatrixType.COO), repeat)
        lines.append(_seconds("cholespy (analysis + factorisation; no reuse in its API)", t))
    except ImportError:
        lines.append("cholespy: not installed (optional; pip install cholespy to include it)")
    t, _ = _best(lambda: legacy_laplace.laplace_marginals(information, data.n_steps, data.n_landmarks), repeat)
    lines.append(_seconds("Laplace marginals, old (chain recursion, b84cd86)", t))
    t, _ = _best(lambda: structure.factorize(information, method="schur").marginals(), repeat)
    lines.append(_seconds("Laplace marginals, core (factorisation + selected inversion)", t))
    t, _ = _best(lambda: factor.marginals(), repeat)
    lines.append(_seconds("Laplace marginals, core, on the factorisation Gauss-Newton made", t))
    t, _ = _best(lambda: legacy_sparse_gaussian.SlamPrecision(information, data.n_steps, data.n_landmarks).marginals(),
                 repeat)
    lines.append(_seconds("structured VI per iteration, old: SlamPrecision + marginals", t))
    # What one structured-VI iteration does with its new precision (CSR, as the family keeps it):
    # the family factorises it, and the expectations take every marginal block from that factor.
    family = make_family("structured", data.n_steps, data.n_landmarks)
    family.structure = structure
    precision = information.tocsr()

    def vi_iteration():
        family.set_precision(precision)
        return vi_marginal_blocks(family, data.obs_step, data.obs_landmark, structure)

    vi_iteration()  # warm-up: the first call also computes where the CSR pattern's entries go
    t, _ = _best(vi_iteration, max(repeat, 5))
    lines.append(_seconds(f"structured VI per iteration, core: factorise + all blocks (best of {max(repeat, 5)})", t))
    return lines


def format_rows(rows) -> str:
    header = (f"{'case':<72} {'time s':>8} {'CPU s':>7} {'MAP s':>7} {'Lapl. s':>7} {'iter':>5} {'conv':>5} "
              f"{'RMSE m':>8} {'DR m':>7} {'peak MB':>8}")
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(f"{r['label']:<72} {r['time_s']:>8.3f} {r['cpu_s']:>7.3f} {r['optimise_s']:>7.3f} {r['laplace_s']:>7.3f} "
                     f"{str(r['iterations']):>5} {str(r['converged']):>5} {r['pose_rmse']:>8.3f} "
                     f"{r['dead_reckoning_rmse']:>7.2f} {r['peak_mb']:>8.1f}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="T = 500, 1000, 2000 and a shorter stall run")
    parser.add_argument("--threads", default=None, help="BLAS threads (set before numpy loads)")
    parser.add_argument("--solver", action="store_true", help="only section 0: old and new solver")
    args = parser.parse_args(argv)
    with threadpool_limits(limits=int(args.threads or 1)):
        _sections(args)


def _sections(args):
    steps = (500, 1000, 2000) if args.quick else (1000, 2000, 5000)
    size = (2000, 100) if args.quick else (5000, 200)
    print(f"Factorisations of the {size[0]}x{size[1]} circuit's information matrix (one BLAS thread)")
    print("\n".join(factorisation_rows(*size)))
    print("\nOld and new Gauss-Newton side by side (issue 13 targets: < 0.9 s from the EKF, < 2 s from dead "
          "reckoning, seed < 5 ms)")
    print("\n".join(solver_rows(*size)), flush=True)
    if args.solver:
        return

    print("\nGauss-Newton on the seed world (best of 20)")
    print(format_rows(seed_rows()))
    print("\nGauss-Newton on circuits with 200 landmarks, matched model, from dead reckoning")
    rows = scaling_rows(steps)
    print(format_rows(rows))
    rows = [r for r in rows if np.isfinite(r["peak_mb"])]
    t, mb = np.array([r["n_steps"] for r in rows]), np.array([r["peak_mb"] for r in rows])
    print(f"peak memory per step: {', '.join(f'{m / n * 1e3:.1f} kB' for m, n in zip(mb, t))} "
          f"(log-log slope of memory against T: {np.polyfit(np.log(t), np.log(mb), 1)[0]:.2f})")
    print("\nWrapped against unwrapped heading residuals")
    print(format_rows(wrap_rows(((200, 30), (400, 40)) if args.quick else ((200, 30), (400, 40), (1000, 60)))))
    print("\nThe stall: the seed's noise (motion sd 0.1 simulated, 0.01 assumed) on a long circuit")
    print(format_rows(stall_rows(500 if args.quick else 1000)))
    rows = variational_rows(args.quick)
    if rows:
        print("\nVariational smoother")
        print(format_rows(rows))


if __name__ == "__main__":
    main()
