"""The ``slamedu`` command: ``simulate``, ``compare``, ``study``, ``bench`` and ``lessons``.

``slamedu simulate`` writes a world to .npz (and a figure); ``slamedu compare`` runs every
registered estimator on one world (simulated, a saved ``.npz`` or a recorded run) and prints
the table (``make demo``); ``slamedu study`` runs them over many simulated worlds, on every core
(``--jobs``) or on a dask cluster (``--scheduler``); ``slamedu bench`` measures how their cost
scales; ``slamedu lessons DIR`` copies the lessons and their worked solutions into a folder of the
student's. Every error is one line on stderr and exit status 2, before any long computation starts.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from . import __version__, scenarios
from .estimators import registry
from .association import STRATEGIES
from .estimators.registry import FASTSLAM_VERSIONS, INITIALS, Options

CIRCUIT_ONLY = ("steps", "landmarks", "motion", "world_seed")


class CliError(Exception):
    """A mistake in the command line or its files: printed as one line, exit status 2."""


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that pick a simulated world (defaults None: given or not is checked)."""
    parser.add_argument("--scenario", choices=sorted(scenarios.SCENARIOS), default="seed",
                        help="seed: the 2017 notebook's world; circuit: a generated closed route (default: seed)")
    parser.add_argument("--steps", type=int, help="circuit only: number of steps T (default 500)")
    parser.add_argument("--landmarks", type=int, help="circuit only: number of landmarks M (default 50)")
    parser.add_argument("--motion", choices=("car", "velocity"),
                        help="circuit only: car (speed, steering; default) or velocity (speed, turn rate) controls")
    parser.add_argument("--world-seed", type=int, help="circuit only: seed of the landmark layout (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation noise and the estimators (default 0)")


def _scenario(args) -> scenarios.Scenario:
    given = [name for name in CIRCUIT_ONLY if getattr(args, name, None) is not None]
    if args.scenario != "circuit":
        if given:
            flags = ", ".join("--" + name.replace("_", "-") for name in given)
            raise CliError(f"{flags}: only for --scenario circuit (the {args.scenario} world is fixed)")
        return scenarios.get(args.scenario)
    return scenarios.get("circuit", n_steps=args.steps or 500, n_landmarks=args.landmarks or 50,
                         seed=args.world_seed or 0, motion=args.motion or "car")


def _output_folder(path: str, flag: str = "--out") -> Path:
    """A folder that can be written, made now (so a mistake is found before the work)."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise CliError(f"{flag}: {folder} exists and is a file; give a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CliError(f"{flag}: cannot create the folder {folder} ({error.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise CliError(f"{flag}: the folder {folder} is not writable")
    return folder


def _output_file(path: str | None, flag: str) -> Path | None:
    """A file path whose folder exists (or can be made) and can be written; None stays None."""
    if path is None:
        return None
    file = Path(path)
    if file.is_dir():
        raise CliError(f"{flag}: {file} is a folder; give a file name")
    _output_folder(str(file.parent) if str(file.parent) else ".", flag)
    return file


def _simulate(args) -> int:
    import numpy as np

    from .simulate import simulate

    world = _scenario(args)
    out, plot = _output_file(args.out, "--out"), _output_file(args.plot, "--plot")
    data = simulate(world, seed=args.seed)
    if out:
        print(f"wrote {data.save(out, model=world.model(matched=True))}")
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .plotting import plot_world

        fig, ax = plt.subplots(figsize=(8, 7))
        plot_world(data, ax, title=data.name)
        fig.savefig(plot, dpi=120, bbox_inches="tight")
        print(f"wrote {plot}")
    print(data)
    if data.has_truth:
        drift = np.linalg.norm(data.dead_reckoning[-1, :2] - data.true_poses[-1, :2])
        print(f"dead reckoning ends {drift:.2f} m from the true final position")
    return 0


def _recorded(args):
    """``(data, model, title)`` of ``--data FILE`` or ``--dataset NAME``."""
    from .data import Dataset, DatasetFileError

    if args.data:
        try:
            data, model = Dataset.load(args.data, with_model=True)
        except DatasetFileError as error:
            raise CliError(f"--data: {error}") from None
        if model is None:
            raise CliError(f"--data: {args.data} holds no model (files written by 'slamedu simulate --out' do); "
                           "load it in Python and pass a SlamModel to se.compare")
        return data, model, data.name or Path(args.data).name
    from . import datasets

    try:
        run = datasets.by_name(args.dataset)
    except ValueError as error:
        raise CliError(f"--dataset: {error}") from None
    return run.data, run.model(), run.data.name


def _compare(args) -> int:
    import json

    import matplotlib

    matplotlib.use("Agg")

    from . import metrics
    from .experiments.comparison import compare
    from .plotting import plot_comparison
    from .simulate import simulate

    methods = _methods(args.methods)
    if args.data or args.dataset:
        if args.data and args.dataset:
            raise CliError("--data, --dataset: give one of them")
        if args.scenario != "seed" or any(getattr(args, n) is not None for n in CIRCUIT_ONLY) or args.matched:
            raise CliError("--scenario, --steps, --landmarks, --motion, --world-seed, --matched: only for simulated "
                           "worlds, not with --data or --dataset")
        data, model, title = _recorded(args)
        if args.detection is not None or args.clutter is not None:
            raise CliError("--detection, --clutter: only for simulated worlds, not with --data or --dataset")
        if args.association != "known" and data.has_identities:
            data = data.without_identities()  # the run's own identities withheld, kept for the metrics
    else:
        world = _scenario(args)
        data = simulate(world, seed=args.seed, identities=args.association == "known",
                        detection_probability=1.0 if args.detection is None else args.detection,
                        clutter_rate=0.0 if args.clutter is None else args.clutter)
        if args.association == "known" and not data.has_identities:
            raise CliError("--clutter: clutter returns have no landmark; give --association nn or jcbb with it")
        model = world.model(matched=args.matched)
        title = f"{data.name}, {'matched' if args.matched else 'assumed'} model"
    out = _output_folder(args.out)
    json_path = _output_file(args.json, "--json")
    options = Options(n_particles=args.particles, fastslam_version=args.fastslam_version, seed=args.seed,
                      progress=not args.quiet, initial=args.initial, association=args.association)
    if not args.quiet:
        print(f"{data}\nmodel: {model!r}")
    # the table, the figure and the files read the marginals and info: no posterior kept
    try:
        estimates, rows = compare(data, model, None if args.methods == "all" and args.association != "known"
                                  else methods, options=options, keep_posteriors=False)
    except ValueError as error:
        if str(error).startswith("association:"):
            raise CliError("--association, --methods: " + str(error).removeprefix("association: ")) from None
        raise
    print(metrics.format_table(rows))
    fig = plot_comparison(data, estimates, title=title)
    fig.savefig(out / "compare.png", dpi=110, bbox_inches="tight")
    data.save(out / "dataset.npz", model=model)
    for method, estimate in estimates.items():
        estimate.save(out / f"estimate_{method}.npz")
    if json_path:
        json_path.write_text(json.dumps(rows, indent=2))
    if not args.quiet:
        print(f"wrote {out / 'compare.png'}, the dataset and one estimate per method into {out}/")
    return 0


def _study(args) -> int:
    import json

    from .experiments.montecarlo import SUMMARY, format_summary, study, table

    methods = _methods(args.methods)
    world = _scenario(args)
    model = world.model(matched=args.matched)
    json_path = _output_file(args.json, "--json")
    if args.jobs == 0 or args.jobs < -1:
        raise CliError(f"--jobs: a positive number of processes or -1 for every core, got {args.jobs}")
    client = None
    if args.scheduler:
        if args.jobs != 1:
            raise CliError("--jobs, --scheduler: give one of them (the cluster decides how many workers)")
        try:
            from dask.distributed import Client
        except ImportError:
            raise CliError("--scheduler: needs dask.distributed (pip install 'slamedu[cluster]')") from None
        try:
            client = Client(args.scheduler, timeout="20s")
        except (OSError, TimeoutError) as error:
            raise CliError(f"--scheduler: cannot reach the dask scheduler at {args.scheduler} ({error})") from None
    options = Options(n_particles=args.particles, fastslam_version=args.fastslam_version, progress=False,
                      initial=args.initial)
    try:
        results = study(world, methods, args.worlds, seed=args.seed, model=model, options=options,
                        n_jobs=args.jobs, client=client, progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    print(f"{args.worlds} worlds of {world.name} ({'matched' if args.matched else 'assumed'} model), "
          f"seed {args.seed}: median [10th, 90th percentile]")
    print(format_summary(results))
    if json_path:
        json_path.write_text(json.dumps({"worlds": [{"index": r.index, "data_seed": r.data_seed,
                                                     "estimator_seed": r.estimator_seed, "rows": r.rows}
                                                    for r in results], "summary": {q: table(results, q) for q in SUMMARY}}, indent=2))
        if not args.quiet:
            print(f"wrote {json_path}")
    return 0


def _bench(args) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from .experiments.bench import QUICK, TIMING_MMAP_THRESHOLD, SweepSizes, fit_slopes, sweep, t_exponents, write_csv
    from .plotting import plot_scaling

    methods = _methods(args.methods)
    out = _output_folder(args.out)
    sizes = QUICK if args.quick else SweepSizes()
    if args.steps_list or args.landmarks_list or args.fixed_landmarks:
        sizes = SweepSizes(steps=tuple(args.steps_list or sizes.steps), landmarks=tuple(args.landmarks_list or sizes.landmarks),
                           fixed_steps=sizes.fixed_steps, fixed_landmarks=args.fixed_landmarks or sizes.fixed_landmarks)
    options = Options(n_particles=args.particles, fastslam_version=args.fastslam_version, progress=False)
    rows = sweep(methods, sizes, options, progress=not args.quiet, mmap_threshold=TIMING_MMAP_THRESHOLD)
    write_csv(rows, out / "bench.csv")
    plot_scaling(rows).savefig(out / "bench.png", dpi=110, bbox_inches="tight")
    print(f"{'method':<15} {'time~T^':>8} {'time~M^':>8} {'mem~T^':>7} {'mem~M^':>7} {'cost~T^':>8}")
    time_slopes, memory_slopes = fit_slopes(rows, "time_s"), fit_slopes(rows, "peak_mb")
    cost_slopes = t_exponents(rows)
    for method in dict.fromkeys(r["method"] for r in rows):
        print(f"{method:<15} {time_slopes[(method, 'T')]:>8.2f} {time_slopes[(method, 'M')]:>8.2f} "
              f"{memory_slopes[(method, 'T')]:>7.2f} {memory_slopes[(method, 'M')]:>7.2f} {cost_slopes[method]:>8.2f}")
    print("time~: wall time, least-squares over every size; cost~T^: CPU time of an iteration (the smoothers "
          "over the whole run) or of the run (the others) between the two largest T, as benchmarks/bench_linear_t.py")
    print(f"wrote {out / 'bench.csv'} and {out / 'bench.png'}")
    return 0


def _lessons(args) -> int:
    from . import course

    folder = _output_folder(args.dir, "DIR")
    try:
        written = course.copy_lessons(folder, force=args.force)
    except course.LessonsExistError as error:
        raise CliError(f"DIR: {folder} already holds other versions of {error.shown} (edited?); "
                       "give --force to overwrite them") from None
    except course.LessonsMissingError as error:
        raise CliError(str(error)) from None
    except OSError as error:
        raise CliError(f"DIR: cannot write the lessons into {folder} ({error})") from None
    for path in written:
        print(f"wrote {path}")
    n_solutions = sum(path.parent.name == "solutions" for path in written)
    names = course.course_files()
    first = folder / min(name for name in names if name.endswith(".ipynb"))
    same = f" ({len(names) - len(written)} there already, unchanged)" if len(written) < len(names) else ""
    print(f"{len(written) - n_solutions} lesson files and {n_solutions} worked solutions written in {folder}/"
          f"{same}; open {first} in Jupyter to begin")
    return 0


def _methods(text: str) -> list[str]:
    try:
        return registry.parse_methods(text)
    except ValueError as error:
        raise CliError(f"--{error}") from None


def _size_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"sizes must be positive, got {text!r}")
    return values


def _positive(parser, args, *names):
    for name in names:
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive, got {value}")
    for name in ("seed", "world_seed"):
        value = getattr(args, name, None)
        if value is not None and value < 0:
            parser.error(f"--{name.replace('_', '-')} must be non-negative, got {value}")


def _methods_help() -> str:
    lines = [f"  {spec.name:<15} {spec.kind:<9} {spec.summary}" for spec in registry.specs()]
    return "estimators (--methods):\n" + "\n".join(lines)


def _add_estimator_arguments(parser, particles: int) -> None:
    parser.add_argument("--methods", default="all",
                        help=f"comma-separated subset of {','.join(registry.names())} (default: all)")
    parser.add_argument("--particles", type=int, default=particles, help=f"FastSLAM particles (default {particles})")
    parser.add_argument("--fastslam-version", type=int, choices=FASTSLAM_VERSIONS, default=Options().fastslam_version,
                        help="FastSLAM 1.0 (motion-model proposal) or 2.0 (proposal that uses the measurements; "
                             "default: ahead of 1.0 where 1.0's particles collapse, e.g. the seed world and a "
                             "sensor much more precise than the motion, and tied elsewhere; lesson 4)")


def build_parser() -> argparse.ArgumentParser:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(prog="slamedu", description="Filtering versus smoothing in 2-D landmark SLAM.",
                                     epilog=_methods_help(), formatter_class=formatter)
    parser.add_argument("--version", action="version", version=f"slamedu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    simulate = sub.add_parser("simulate", help="simulate a world and save it (.npz) and its figure",
                              description="Simulate a world: the truth, the controls, the range-bearing "
                                          "observations and dead reckoning.")
    add_scenario_arguments(simulate)
    simulate.add_argument("--out", help="write the dataset (and the simulation's own model) here (.npz)")
    simulate.add_argument("--plot", help="write the world figure here (.png, .pdf, .svg)")
    simulate.set_defaults(run=_simulate, positive=("steps", "landmarks"))

    compare = sub.add_parser("compare", help="run every estimator on one world and print the table",
                             description="Run every registered estimator on the same data; print pose/heading/map "
                                         "RMSE, NEES and run time, and write one figure of every estimate over "
                                         "the truth.", epilog=_methods_help(), formatter_class=formatter)
    add_scenario_arguments(compare)
    compare.add_argument("--data", help="a saved dataset (.npz from 'slamedu simulate --out') instead of a scenario")
    compare.add_argument("--dataset", help="a recorded run bundled with slamedu, e.g. mrclam6:2 (MR.CLAM dataset 6, "
                                           "robot 2), with its calibrated model")
    _add_estimator_arguments(compare, particles=200)
    compare.add_argument("--matched", action="store_true",
                         help="assume the simulation's own noise (default: the scenario's assumed model)")
    compare.add_argument("--initial", choices=INITIALS, default=Options().initial,
                         help=f"where the smoothers start: a filter's estimate or dead reckoning (default "
                              f"{Options().initial})")
    compare.add_argument("--association", choices=STRATEGIES, default="known",
                         help="known: the data say who is who (default); nn (nearest neighbour) or jcbb (joint "
                              "compatibility): the identities are withheld and the estimators that associate on "
                              f"their own run ({', '.join(registry.names_for('jcbb'))})")
    compare.add_argument("--detection", type=float, help="simulated worlds: detection probability in (0, 1] (default 1)")
    compare.add_argument("--clutter", type=float,
                         help="simulated worlds: spurious returns per step (default 0; needs --association nn or jcbb)")
    compare.add_argument("--out", default="out", help="folder for the figure and the estimates (default out/)")
    compare.add_argument("--json", help="also write the table as JSON here")
    compare.add_argument("--quiet", action="store_true", help="no progress bars, warnings or chatter; the table only")
    compare.set_defaults(run=_compare, positive=("steps", "landmarks", "particles"))

    study = sub.add_parser("study", help="every estimator over many simulated worlds, on every core or a cluster",
                           description="Simulate --worlds noise draws of one scenario (per-world seeds from --seed, "
                                       "the same whatever the engine), run the estimators on each, and print the "
                                       "median and 10-90th percentiles of their errors and NEES.",
                           epilog=_methods_help(), formatter_class=formatter)
    add_scenario_arguments(study)
    _add_estimator_arguments(study, particles=100)
    study.add_argument("--worlds", type=int, default=20, help="number of simulated worlds (default 20)")
    study.add_argument("--jobs", type=int, default=1,
                       help="processes on this machine (default 1; -1: every core), one BLAS thread each")
    study.add_argument("--scheduler", help="address of a dask scheduler (e.g. tcp://10.0.0.5:8786): run the worlds "
                                           "on that cluster instead (needs slamedu[cluster])")
    study.add_argument("--matched", action="store_true",
                       help="assume the simulation's own noise (default: the scenario's assumed model)")
    study.add_argument("--initial", choices=INITIALS, default=Options().initial,
                       help=f"where the smoothers start (default {Options().initial})")
    study.add_argument("--json", help="also write every world's rows and the summary as JSON here")
    study.add_argument("--quiet", action="store_true", help="no progress bar or warnings; the table only")
    study.set_defaults(run=_study, positive=("steps", "landmarks", "particles", "worlds"))

    bench = sub.add_parser("bench", help="time and memory of each estimator against T and M",
                           description="Sweep the number of steps T and of landmarks M on circuit worlds; write "
                                       "bench.csv and a log-log figure with fitted slopes into --out.",
                           epilog=_methods_help(), formatter_class=formatter)
    _add_estimator_arguments(bench, particles=100)
    bench.add_argument("--quick", action="store_true", help="small sizes: under a minute")
    bench.add_argument("--steps-list", type=_size_list, help="T values of the T sweep, e.g. 250,500,1000")
    bench.add_argument("--landmarks-list", type=_size_list, help="M values of the M sweep, e.g. 50,100,200")
    bench.add_argument("--fixed-landmarks", type=int, help="M of the T sweep (default 50; 20 with --quick)")
    bench.add_argument("--out", default="out/bench", help="folder for bench.csv and bench.png")
    bench.add_argument("--quiet", action="store_true", help="no progress bar or warnings")
    bench.set_defaults(run=_bench, positive=("particles",), seed=0)

    lessons = sub.add_parser("lessons", help="copy the lessons (notebooks) and their worked solutions into a folder",
                             description="Copy the lessons (each a jupytext .py file and its .ipynb notebook) into "
                                         "DIR and the exercises' worked solutions into DIR/solutions/. Files that "
                                         "exist already are not overwritten unless --force is given.")
    lessons.add_argument("dir", metavar="DIR", help="the folder to copy into (made if missing)")
    lessons.add_argument("--force", action="store_true", help="overwrite files that exist already in DIR")
    lessons.set_defaults(run=_lessons)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _positive(parser, args, *getattr(args, "positive", ()))
    with warnings.catch_warnings():
        if getattr(args, "quiet", False):
            warnings.simplefilter("ignore")
        try:
            return args.run(args)
        except CliError as error:
            print(f"slamedu {args.command}: error: {error}", file=sys.stderr)
            return 2
        except (ValueError, TypeError) as error:
            print(f"slamedu {args.command}: error: {error}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    sys.exit(main())
