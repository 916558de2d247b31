"""Scaling experiments: time and peak memory of each estimator against T and M.

``sweep`` runs every method on circuit worlds of growing length T (map size
fixed) and growing map size M (length fixed), about ten landmarks in view per
step, and ``fit_slopes`` fits the exponent of ``cost ~ size^slope`` on a
log-log scale. ``slamedu bench`` writes the rows as CSV and the figure.
"""
from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..estimators import registry
from ..estimators.registry import Options
from ..scenarios import circuit
from ..simulate import simulate
from ..validation import positive_int
from .comparison import start_estimate
from .memory import MMAP_THRESHOLD, TIMING_MMAP_THRESHOLD, PeakMemory


@dataclass(frozen=True)
class SweepSizes:
    """The sizes of a sweep: T values at ``fixed_landmarks``, M values at ``fixed_steps``."""

    steps: tuple = (250, 500, 1000, 2000, 4000)
    landmarks: tuple = (50, 100, 200, 400, 800)
    fixed_steps: int = 200
    fixed_landmarks: int = 50

    def __post_init__(self):
        for name in ("steps", "landmarks"):
            values = tuple(getattr(self, name))
            if not values:
                raise ValueError(f"{name}: need at least one size")
            for value in values:
                positive_int(name, value)
            object.__setattr__(self, name, values)
        positive_int("fixed_steps", self.fixed_steps)
        positive_int("fixed_landmarks", self.fixed_landmarks)


QUICK = SweepSizes(steps=(100, 200, 400), landmarks=(20, 40, 80), fixed_steps=100, fixed_landmarks=20)


def prepare(n_steps: int, n_landmarks: int, options: Options, seed: int = 0, start: bool = True):
    """``(world, data, initial)`` of a circuit of ``n_steps`` x ``n_landmarks``, what :func:`measure` runs on;
    ``initial`` is the smoothers' start (``options.initial``; None for dead reckoning or ``start=False``)."""
    world = circuit(n_steps, n_landmarks, seed=seed)
    data = simulate(world, seed=seed)
    return world, data, start_estimate(data, world.model(), options) if start else None


def measure(method: str, n_steps: int, n_landmarks: int, options: Options, seed: int = 0,
            prepared=None, mmap_threshold: int = MMAP_THRESHOLD) -> dict:
    """Run ``method`` once on a circuit of ``n_steps`` x ``n_landmarks``: time, peak memory, error.

    Smoothers start from an EKF-SLAM estimate of the same data (``options.initial``, a filter's name),
    computed before the clock starts, as ``slamedu compare`` does (``prepared``: the
    ``(world, data, initial)`` of :func:`prepare`, to share one world and start between methods;
    ``mmap_threshold``: :class:`PeakMemory`'s, see :data:`TIMING_MMAP_THRESHOLD`). The run uses one BLAS
    and OpenMP thread: these are scaling experiments, and on a small machine two threads
    competing with other work make small matrix operations erratically slow.

    ``time_s`` is wall time, ``cpu_s`` the CPU time of this process (``time.process_time``: all its
    threads, the memory sampler's included, about 1%; less sensitive than the wall clock to other
    jobs on a shared machine). ``cpu_per_iteration_s`` is ``cpu_s / iterations`` for the smoothers
    that iterate over the whole run (NaN for the filters and the fixed-lag smoother, whose
    ``iterations`` are per step). ``phase1_iterations``: of a variational smoother's ``iterations``,
    those of its first phase (Gauss-Newton steps evaluated at the mean, several times cheaper than
    the sampled or cubature iterations that follow); ``cpu_per_phase2_iteration_s`` the CPU time
    of one of those (the variational smoothers only).
    """
    from threadpoolctl import threadpool_limits

    from ..metrics import position_errors, rmse

    spec = registry.get(method)
    if prepared is None:
        prepared = prepare(n_steps, n_landmarks, options, seed, start=spec.is_smoother)
    world, data, initial = prepared
    if world.n_steps != n_steps or world.n_landmarks != n_landmarks:
        raise ValueError(f"prepared: a world of {n_steps} x {n_landmarks} was asked for, "
                         f"got {world.n_steps} x {world.n_landmarks}")
    initial = initial if spec.is_smoother else None
    estimator = spec.build(world.model(), options)
    with threadpool_limits(limits=1), PeakMemory(mmap_threshold) as memory:
        start, start_cpu = time.perf_counter(), time.process_time()
        estimate = estimator.run(data, initial=initial)
        elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    iterations = estimate.info.get("iterations", "")
    if np.ndim(iterations):  # per-step iterations (a fixed-lag window): their total
        iterations = int(np.sum(iterations))
    per_iteration = spec.is_smoother and isinstance(iterations, (int, np.integer)) and iterations > 0
    sampled_from = estimate.info.get("sampled_from")  # variational: phase 1's iterations are cheaper (at the mean)
    return {"method": method, "n_steps": n_steps, "n_landmarks": n_landmarks, "n_obs": data.n_obs,
            "iterations": iterations, "time_s": elapsed, "cpu_s": cpu, "time_per_step_ms": 1e3 * elapsed / n_steps,
            "cpu_per_iteration_s": cpu / iterations if per_iteration else float("nan"),
            "phase1_iterations": sampled_from - 1 if sampled_from and sampled_from <= iterations else "",
            "cpu_per_phase2_iteration_s": _per_phase2_iteration(estimate.info, iterations, sampled_from),
            "peak_mb": memory.megabytes, "pose_rmse": rmse(position_errors(estimate, data))}


def _per_phase2_iteration(info, iterations, sampled_from) -> float:
    """CPU seconds per iteration of a variational smoother's second phase (NaN for the others)."""
    phase2 = info.get("phase2_cpu_s") if sampled_from else None
    done = iterations - (sampled_from - 1) if phase2 is not None else 0
    return phase2 / done if done > 0 else float("nan")


def sweep(methods=None, sizes: SweepSizes = SweepSizes(), options: Options = Options(progress=False),
          progress: bool = True, mmap_threshold: int = MMAP_THRESHOLD) -> list[dict]:
    """Measure every method over ``sizes``; each row says which sweep (``"T"`` or ``"M"``) it belongs to.

    Each method first runs once, unmeasured, on the smallest world, so that
    one-time costs (imports, first allocations) do not count against the first size.
    """
    from tqdm import tqdm

    methods = registry.parse_methods(methods)
    for method in methods:
        measure(method, min(sizes.steps), min(sizes.landmarks), options, mmap_threshold=mmap_threshold)
    jobs = [(m, "T", t, sizes.fixed_landmarks) for m in methods for t in sizes.steps]
    jobs += [(m, "M", sizes.fixed_steps, n) for m in methods for n in sizes.landmarks]
    rows = []
    for method, axis, n_steps, n_landmarks in tqdm(jobs, desc="bench", disable=not progress):
        rows.append({"sweep": axis, **measure(method, n_steps, n_landmarks, options, mmap_threshold=mmap_threshold)})
    return rows


def time_per_observation(method: str, n_landmarks: int, n_steps: int = 40, repeats: int = 3,
                         **world_options) -> float:
    """Best-of-``repeats`` wall time per observation of ``method`` (a registry name such as ``ekf``) on a circuit.

    A filter that records ``info["step_times_s"]`` is timed by its steps alone (no set-up).
    One BLAS thread: the updates are small matrix operations, and two threads competing with
    other work on a 2-core machine make the timings erratic. ``world_options`` go to
    :func:`slamedu.scenarios.circuit`.
    """
    from threadpoolctl import threadpool_limits

    world = circuit(n_steps, n_landmarks, seed=1, **world_options)
    data = simulate(world, seed=1)
    spec = registry.get(method)
    best = float("inf")
    with threadpool_limits(limits=1):
        for _ in range(positive_int("repeats", repeats)):
            estimate = spec.build(world.model(), Options(progress=False)).run(data)
            steps = estimate.info.get("step_times_s")
            elapsed = float(np.sum(steps)) if steps is not None else estimate.runtime_s
            best = min(best, elapsed / max(data.n_obs, 1))
    return best


def _ekf_update_problem(n_landmarks: int, in_view: int, seed: int):
    """One step's ``in_view`` re-sightings on a state of ``n_landmarks`` landmarks: a random consistent
    covariance (correlated, like a filter's), landmarks 5-15 m ahead, noisy range-bearing measurements."""
    from ..models import RangeBearingSensor

    n_landmarks, in_view = positive_int("n_landmarks", n_landmarks), positive_int("in_view", in_view)
    if in_view > n_landmarks:
        raise ValueError(f"in_view: at most n_landmarks ({n_landmarks}), got {in_view}")
    rng = np.random.default_rng(seed)
    dim = 3 + 2 * n_landmarks
    ranges, bearings = rng.uniform(5.0, 15.0, n_landmarks), rng.uniform(-1.0, 1.0, n_landmarks)
    mean = np.concatenate([[0.0, 0.0, 0.0], np.column_stack([ranges * np.cos(bearings),
                                                             ranges * np.sin(bearings)]).ravel()])
    root = rng.normal(size=(dim, 8)) * 0.05
    cov = np.asfortranarray(root @ root.T + 0.01 * np.eye(dim))
    sensor, noise = RangeBearingSensor(), np.diag([0.1, 0.02]) ** 2
    landmarks = rng.choice(n_landmarks, in_view, replace=False)
    zs = sensor.h(mean[:3], mean[3:].reshape(-1, 2)[landmarks]) + rng.normal(size=(in_view, 2)) * [0.1, 0.02]
    return mean, cov, landmarks, zs, sensor, noise


def ekf_update_time(n_landmarks: int, in_view: int = 10, repeats: int = 5, seed: int = 0) -> float:
    """Best-of-``repeats`` seconds of EKF-SLAM's update alone: one step's ``in_view`` re-sightings on a
    state of ``n_landmarks`` landmarks (a random consistent covariance, landmarks 5-15 m ahead), by
    :func:`~slamedu.estimators.filters.ekf.sequential_updates`, with no prediction and no loop over steps.
    Its cost is the O(k M^2) covariance product plus the k model evaluations. One BLAS thread."""
    from threadpoolctl import threadpool_limits

    from ..estimators.filters.ekf import sequential_updates

    mean, cov, landmarks, zs, sensor, noise = _ekf_update_problem(n_landmarks, in_view, seed)
    best = float("inf")
    with threadpool_limits(limits=1):
        for _ in range(positive_int("repeats", repeats)):
            m, c = mean.copy(), cov.copy(order="F")  # the update is in place: a fresh state each time
            start = time.perf_counter()
            sequential_updates(m, c, landmarks, zs, sensor, noise)
            best = min(best, time.perf_counter() - start)
    return best


def ekf_update_entries(n_landmarks: int, in_view: int = 1, seed: int = 0) -> int:
    """How many entries of the joint covariance EKF-SLAM's update changes: the same problem as
    :func:`ekf_update_time`, counted instead of timed. Every entry changes, (3 + 2M)^2 of them, which is
    why the update's cost is O(M^2) per observation: the exponent without a clock."""
    from ..estimators.filters.ekf import sequential_updates

    mean, cov, landmarks, zs, sensor, noise = _ekf_update_problem(n_landmarks, in_view, seed)
    before = cov.copy()
    sequential_updates(mean, cov, landmarks, zs, sensor, noise)
    return int(np.count_nonzero(cov != before))


def fit_slope(sizes, values) -> float:
    """Exponent b of ``value ~ a size^b``, by least squares on log-log (NaN with fewer than 2 points)."""
    sizes, values = np.asarray(sizes, float), np.asarray(values, float)
    keep = (sizes > 0) & (values > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(sizes[keep]), np.log(values[keep]), 1)[0])


#: Resident memory is counted in pages and malloc keeps small blocks: below this many MB a
#: peak is at the resolution of the measurement, and it is left out of the memory fits.
MEMORY_RESOLUTION_MB = 0.1


def fit_slopes(rows, quantity: str = "time_s", largest: bool = False) -> dict:
    """``{(method, "T" or "M"): slope}`` of ``quantity`` against the swept size (NaN if under 2 points).

    ``largest=True``: the slope between the two largest sizes only, where fixed costs (per call,
    per step) weigh least; otherwise the least-squares line through every size."""
    slopes = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        for axis, size in (("T", "n_steps"), ("M", "n_landmarks")):
            chosen = [r for r in rows if r["method"] == method and r["sweep"] == axis
                      and (quantity != "peak_mb" or r[quantity] >= MEMORY_RESOLUTION_MB)]
            if largest:
                chosen = sorted(chosen, key=lambda r: r[size])[-2:]
            slopes[(method, axis)] = fit_slope([r[size] for r in chosen], [r[quantity] for r in chosen])
    return slopes


def cost_quantity(row) -> str:
    """What a row's cost against T is: ``"cpu_per_iteration_s"`` for a smoother that iterates over the
    whole run (an iteration costs O(T) in theory), ``"cpu_s"`` otherwise (a filter's or the fixed-lag
    smoother's T steps cost the same each). Either way, linear in T is an exponent of 1."""
    value = row.get("cpu_per_iteration_s", float("nan"))
    return "cpu_per_iteration_s" if np.isfinite(value) else "cpu_s"


def t_exponents(rows) -> dict:
    """``{method: exponent}`` against T of each method's :func:`cost_quantity` (CPU time), the log-log
    slope between the two largest T of the T sweep, where fixed costs weigh least. ``slamedu bench``
    and ``benchmarks/bench_linear_t.py`` print these."""
    exponents = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = sorted((r for r in rows if r["method"] == method and r.get("sweep", "T") == "T"),
                      key=lambda r: r["n_steps"])[-2:]
        exponents[method] = fit_slope([r["n_steps"] for r in mine], [r[cost_quantity(r)] for r in mine]) \
            if len(mine) == 2 else float("nan")
    return exponents


def fit_power_with_floor(sizes, values) -> tuple:
    """``(a, b, p)`` of ``value = a + b size^p`` (a >= 0, the fixed cost), by least squares on the
    relative error; NaNs with fewer than 3 points (three points fit it exactly, when a >= 0 can)."""
    from scipy.optimize import least_squares

    sizes, values = np.asarray(sizes, float), np.asarray(values, float)
    keep = (sizes > 0) & (values > 0)
    sizes, values = sizes[keep], values[keep]
    if len(sizes) < 3:
        return float("nan"), float("nan"), float("nan")
    order = np.argsort(sizes)
    sizes, values = sizes[order], values[order]
    p0 = float(np.clip(np.log(values[-1] / values[-2]) / np.log(sizes[-1] / sizes[-2]), 0.1, 3.9))
    scale = values[-1] / sizes[-1] ** p0

    def misfit(theta):
        a, log_b, p = theta
        return (a + np.exp(log_b) * sizes**p) / values - 1.0

    fit = least_squares(misfit, [0.0, np.log(scale), p0], bounds=([0.0, -np.inf, 0.0], [values.min(), np.inf, 4.0]))
    a, log_b, p = fit.x
    return float(a), float(np.exp(log_b)), float(p)


def write_csv(rows, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path
