"""Monte Carlo studies: every estimator over many simulated worlds, on every core or on a cluster.

A study draws ``n_worlds`` noise realisations of one scenario, runs the chosen estimators on each
(:func:`~slamedu.experiments.comparison.compare`) and keeps, per world, what the lessons' studies
read: the summary rows (errors, NEES) and the per-step pose NEES and pose errors.

**Seeds.** World ``i`` gets its own seeds from :class:`numpy.random.SeedSequence`: one for the
simulation's noise, one for the estimators (FastSLAM's particles). They depend on the study's
``seed`` and on ``i`` only, never on which worker runs the world or in what order, so a study gives
the same numbers serially, on ``n_jobs`` processes, or on a dask cluster.

**Engines.** ``n_jobs`` > 1 runs the worlds on that many processes of this machine (joblib's loky
backend; ``n_jobs=-1`` takes every core). ``client=`` a ``dask.distributed.Client`` runs the same
code on that cluster, through joblib's dask backend. Each world runs with one BLAS thread, in every
engine: the workers do not oversubscribe the cores, and the arithmetic is the same everywhere.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from .. import metrics
from ..simulate import simulate
from ..estimators.registry import Options, parse_methods
from ..validation import positive_int
from .comparison import compare


def world_seeds(seed: int, n_worlds: int) -> list[tuple[int, int]]:
    """``(data_seed, estimator_seed)`` of each world: children of ``SeedSequence(seed)``, one per world."""
    n_worlds = positive_int("n_worlds", n_worlds)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: a non-negative integer, got {seed!r}")
    children = np.random.SeedSequence(int(seed)).spawn(n_worlds)
    return [tuple(int(s) for s in child.generate_state(2)) for child in children]


def _one_thread(task, item):
    """``task(item)`` with one BLAS and one torch thread (inside a worker or in this process)."""
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            return task(item)
    finally:
        torch.set_num_threads(threads)


def run_worlds(task, items, *, n_jobs: int = 1, client=None, progress: bool = True, desc: str = "worlds") -> list:
    """``[task(item) for item in items]``, in order, serially, on ``n_jobs`` processes or on a dask
    ``client``. ``task`` must be picklable (a module-level function or a ``functools.partial`` of one)
    when it runs elsewhere. Shows a progress bar unless ``progress=False``."""
    if progress:
        from tqdm.auto import tqdm
    else:  # tqdm.auto warns in a notebook without ipywidgets, even for a bar that is never shown
        from tqdm import tqdm

    items = list(items)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"n_jobs: a positive number of processes or -1 for every core, got {n_jobs!r}")
    bar = partial(tqdm, total=len(items), desc=desc, disable=not progress, leave=False)
    work = partial(_one_thread, task)
    if client is None and n_jobs == 1:
        return [work(item) for item in bar(items)]
    import joblib

    if client is not None:
        if not hasattr(client, "scheduler_info"):
            raise ValueError(f"client: a dask.distributed.Client, got {type(client).__name__}")
        config = joblib.parallel_config(backend="dask", wait_for_workers_timeout=60)
    else:
        config = joblib.parallel_config(backend="loky", n_jobs=int(n_jobs))
    with config:
        parallel = joblib.Parallel(return_as="generator", n_jobs=None if client is not None else int(n_jobs))
        return list(bar(parallel(joblib.delayed(work)(item) for item in items)))


@dataclass(frozen=True)
class WorldResult:
    """One world of a study: its index and seeds, the summary rows (dead reckoning first, then each
    method, as :func:`~slamedu.experiments.comparison.compare` gives them), and per method the
    pose NEES and the pose error (metres) at every step."""

    index: int
    data_seed: int
    estimator_seed: int
    rows: list
    pose_nees: dict = field(repr=False)
    pose_errors: dict = field(repr=False)


def _study_world(item, world, model, methods, options):
    index, (data_seed, estimator_seed) = item
    data = simulate(world, seed=data_seed)
    estimates, rows = compare(data, model, methods, options=replace(options, seed=estimator_seed, progress=False))
    nees = {m: metrics.pose_nees(e, data) for m, e in estimates.items()}
    errors = {m: np.hypot(*(e.poses[:, :2] - data.true_poses[:, :2]).T) for m, e in estimates.items()}
    return WorldResult(index, data_seed, estimator_seed, rows, nees, errors)


def study(world, methods=None, n_worlds: int = 20, *, seed: int = 0, model=None, options: Options | None = None,
          n_jobs: int = 1, client=None, progress: bool = True) -> list[WorldResult]:
    """Every estimator in ``methods`` (registry names; default all) on ``n_worlds`` simulations of
    ``world`` (a :class:`~slamedu.scenarios.Scenario`), with ``model`` (default the world's matched
    model, ``world.model(matched=True)``: a consistency study asks whether the estimators are right
    about the noise they are told) and the shared ``options``. Returns one :class:`WorldResult` per
    world, in world order, the same whatever ``n_jobs`` or ``client`` (run times aside)."""
    methods = parse_methods(methods)
    model = world.model(matched=True) if model is None else model
    options = Options(progress=False) if options is None else options
    seeds = world_seeds(seed, n_worlds)
    task = partial(_study_world, world=world, model=model, methods=methods, options=options)
    return run_worlds(task, list(enumerate(seeds)), n_jobs=n_jobs, client=client, progress=progress,
                      desc=f"{len(seeds)} worlds")


def table(results: list[WorldResult], quantity: str = "pose_rmse") -> dict:
    """Per method (the rows' ``method``) that reports ``quantity``: the median, 10th and 90th percentile
    over the worlds, and the number of worlds. Rows without it (dead reckoning has no map, no NEES)
    are left out."""
    if not results:
        raise ValueError("results: an empty study")
    values: dict = {}
    columns: set = set()
    for result in results:
        for row in result.rows:
            columns.update(row)
            if quantity in row:
                values.setdefault(row["method"], []).append(row[quantity])
    if not values:
        raise ValueError(f"quantity: {quantity!r} is not a column of the rows ({sorted(columns)})")
    return {m: {"median": float(np.median(v)), "p10": float(np.percentile(v, 10)),
                "p90": float(np.percentile(v, 90)), "worlds": len(v)} for m, v in values.items()}


SUMMARY = ("pose_rmse", "ate", "landmark_rmse", "nees", "nees_in_band")


def format_summary(results: list[WorldResult], quantities=SUMMARY) -> str:
    """A text table, a row per method (its label) and a column per quantity: "median [p10, p90]"."""
    tables = {q: table(results, q) for q in quantities}
    labels = {row["method"]: row.get("label", row["method"]) for row in results[0].rows}
    lines = [f"{'method':<28}" + "".join(f"{q:>24}" for q in quantities)]
    for method, label in labels.items():
        cells = [("-" if method not in tables[q] else
                  f"{tables[q][method]['median']:.3f} [{tables[q][method]['p10']:.3f}, {tables[q][method]['p90']:.3f}]")
                 for q in quantities]
        lines.append(f"{label:<28}" + "".join(f"{c:>24}" for c in cells))
    return "\n".join(lines)
