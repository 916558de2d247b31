"""What each ``slamedu`` command does, once its arguments are parsed (``parser.py`` builds them).

Each function takes the parsed arguments and returns the exit status; heavy imports happen
inside, so that ``slamedu --help`` stays quick.
"""
from __future__ import annotations

from pathlib import Path

from ..estimators.registry import Options
from .options import CIRCUIT_ONLY, CliError, output_file, output_folder, parse_methods, scenario


def simulate_command(args) -> int:
    import numpy as np

    from ..simulate import simulate

    world = scenario(args)
    out, plot = output_file(args.out, "--out"), output_file(args.plot, "--plot")
    data = simulate(world, seed=args.seed)
    if out:
        print(f"wrote {data.save(out, model=world.model(matched=True))}")
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..plotting import plot_world

        fig, ax = plt.subplots(figsize=(8, 7))
        plot_world(data, ax, title=data.name)
        fig.savefig(plot, dpi=120, bbox_inches="tight")
        print(f"wrote {plot}")
    print(data)
    if data.has_truth:
        drift = np.linalg.norm(data.dead_reckoning[-1, :2] - data.true_poses[-1, :2])
        print(f"dead reckoning ends {drift:.2f} m from the true final position")
    return 0


def recorded(args):
    """``(data, model, title)`` of ``--data FILE`` or ``--dataset NAME``."""
    from ..data import Dataset, DatasetFileError

    if args.data:
        try:
            data, model = Dataset.load(args.data, with_model=True)
        except DatasetFileError as error:
            raise CliError(f"--data: {error}") from None
        if model is None:
            raise CliError(f"--data: {args.data} holds no model (files written by 'slamedu simulate --out' do); "
                           "load it in Python and pass a SlamModel to se.compare")
        return data, model, data.name or Path(args.data).name
    from .. import datasets

    try:
        run = datasets.by_name(args.dataset)
    except ValueError as error:
        raise CliError(f"--dataset: {error}") from None
    return run.data, run.model(), run.data.name


def compare_command(args) -> int:
    import json

    import matplotlib

    matplotlib.use("Agg")

    from .. import metrics
    from ..experiments.comparison import compare
    from ..plotting import plot_comparison
    from ..simulate import simulate

    methods = parse_methods(args.methods)
    if args.data or args.dataset:
        if args.data and args.dataset:
            raise CliError("--data, --dataset: give one of them")
        if args.scenario != "seed" or any(getattr(args, n) is not None for n in CIRCUIT_ONLY) or args.matched:
            raise CliError("--scenario, --steps, --landmarks, --motion, --world-seed, --matched: only for simulated "
                           "worlds, not with --data or --dataset")
        data, model, title = recorded(args)
        if args.detection is not None or args.clutter is not None:
            raise CliError("--detection, --clutter: only for simulated worlds, not with --data or --dataset")
        if args.association != "known" and data.has_identities:
            data = data.without_identities()  # the run's own identities withheld, kept for the metrics
    else:
        world = scenario(args)
        data = simulate(world, seed=args.seed, identities=args.association == "known",
                        detection_probability=1.0 if args.detection is None else args.detection,
                        clutter_rate=0.0 if args.clutter is None else args.clutter)
        if args.association == "known" and not data.has_identities:
            raise CliError("--clutter: clutter returns have no landmark; give --association nn or jcbb with it")
        model = world.model(matched=args.matched)
        title = f"{data.name}, {'matched' if args.matched else 'assumed'} model"
    out = output_folder(args.out)
    json_path = output_file(args.json, "--json")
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


def study_command(args) -> int:
    import json

    from ..experiments.montecarlo import SUMMARY, format_summary, study, table

    methods = parse_methods(args.methods)
    world = scenario(args)
    model = world.model(matched=args.matched)
    json_path = output_file(args.json, "--json")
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


def bench_command(args) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from ..experiments.bench import QUICK, TIMING_MMAP_THRESHOLD, SweepSizes, fit_slopes, sweep, t_exponents, write_csv
    from ..plotting import plot_scaling

    methods = parse_methods(args.methods)
    out = output_folder(args.out)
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


def lessons_command(args) -> int:
    from .. import course

    folder = output_folder(args.dir, "DIR")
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
