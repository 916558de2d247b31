"""The ``slamedu`` command: ``simulate``, ``compare`` and ``bench``.

``slamedu simulate`` writes a world to .npz (and a figure); ``slamedu compare``
runs every estimator on one world and prints the table (``make demo``);
``slamedu bench`` measures how their cost scales.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import scenarios


def _scenario_from_args(args) -> "scenarios.Scenario":
    if args.scenario == "seed":
        return scenarios.seed()
    return scenarios.circuit(args.steps, args.landmarks, seed=args.world_seed, motion=args.motion)


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that pick a world, shared by every subcommand."""
    parser.add_argument("--scenario", choices=sorted(scenarios.SCENARIOS), default="seed",
                        help="seed: the 2017 notebook's world; circuit: a generated closed route (default: seed)")
    parser.add_argument("--steps", type=int, default=500, help="circuit only: number of steps T (default 500)")
    parser.add_argument("--landmarks", type=int, default=50, help="circuit only: number of landmarks M (default 50)")
    parser.add_argument("--motion", choices=("car", "velocity"), default="car",
                        help="circuit only: car (speed, steering) or velocity (speed, turn rate) controls")
    parser.add_argument("--world-seed", type=int, default=0, help="circuit only: seed of the landmark layout")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation noise (default 0)")


def _simulate(args) -> int:
    import numpy as np

    from .simulate import simulate

    data = simulate(_scenario_from_args(args), seed=args.seed)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        written = data.save(args.out)
        print(f"wrote {written}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .plotting import plot_world

        fig, ax = plt.subplots(figsize=(8, 7))
        plot_world(data, ax, title=data.name)
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"wrote {args.plot}")
    print(data)
    if data.has_truth:
        drift = np.linalg.norm(data.dead_reckoning[-1, :2] - data.true_poses[-1, :2])
        print(f"dead reckoning ends {drift:.2f} m from the true final position")
    return 0


def _compare(args) -> int:
    import json

    import matplotlib

    matplotlib.use("Agg")

    from . import metrics
    from .comparison import compare, parse_methods, plot_comparison
    from .simulate import simulate

    methods = parse_methods(args.methods)
    world = _scenario_from_args(args)
    data = simulate(world, seed=args.seed)
    model = world.model(matched=args.matched)
    if not args.quiet:
        print(f"{data}\nmodel: {model}")
    estimates, rows = compare(data, model, methods, n_particles=args.particles, seed=args.seed,
                              progress=not args.quiet, initial=args.initial)
    print(metrics.format_table(rows))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_comparison(data, estimates, title=f"{data.name}, {'matched' if args.matched else 'assumed'} model")
    fig.savefig(out / "compare.png", dpi=110, bbox_inches="tight")
    data.save(out / "dataset.npz")
    for method, estimate in estimates.items():
        estimate.save(out / f"estimate_{method}.npz")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=2))
    if not args.quiet:
        print(f"wrote {out / 'compare.png'}, the dataset and one estimate per method into {out}/")
    return 0


def _bench(args) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from .bench import QUICK, SweepSizes, fit_slopes, plot_scaling, sweep, write_csv
    from .comparison import CompareOptions

    sizes = QUICK if args.quick else SweepSizes()
    if args.steps_list or args.landmarks_list:
        sizes = SweepSizes(steps=tuple(args.steps_list or sizes.steps), landmarks=tuple(args.landmarks_list or sizes.landmarks),
                           fixed_steps=sizes.fixed_steps, fixed_landmarks=sizes.fixed_landmarks)
    rows = sweep(args.methods, sizes, CompareOptions(n_particles=args.particles, progress=False), progress=not args.quiet)
    out = Path(args.out)
    write_csv(rows, out / "bench.csv")
    plot_scaling(rows).savefig(out / "bench.png", dpi=110, bbox_inches="tight")
    print(f"{'method':<15} {'time~T^':>8} {'time~M^':>8} {'mem~T^':>7} {'mem~M^':>7}")
    time_slopes, memory_slopes = fit_slopes(rows, "time_s"), fit_slopes(rows, "peak_mb")
    for method in dict.fromkeys(r["method"] for r in rows):
        print(f"{method:<15} {time_slopes[(method, 'T')]:>8.2f} {time_slopes[(method, 'M')]:>8.2f} "
              f"{memory_slopes[(method, 'T')]:>7.2f} {memory_slopes[(method, 'M')]:>7.2f}")
    print(f"wrote {out / 'bench.csv'} and {out / 'bench.png'}")
    return 0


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
    if getattr(args, "seed", 0) < 0:
        parser.error(f"--seed must be non-negative, got {args.seed}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slamedu", description="Filtering versus smoothing in 2-D landmark SLAM.")
    sub = parser.add_subparsers(dest="command", required=True)
    simulate = sub.add_parser("simulate", help="simulate a world and save it (.npz) and its figure",
                              description="Simulate a world: the truth, the controls, the range-bearing "
                                          "observations and dead reckoning.")
    add_scenario_arguments(simulate)
    simulate.add_argument("--out", help="write the dataset here (.npz)")
    simulate.add_argument("--plot", help="write the world figure here (.png, .pdf, .svg)")
    simulate.set_defaults(run=_simulate, positive=("steps", "landmarks"))

    from .comparison import METHODS

    methods_help = f"comma-separated subset of {','.join(METHODS)} (default: all)"
    compare = sub.add_parser("compare", help="run every estimator on one world and print the table",
                             description="Run EKF-SLAM, FastSLAM, the variational smoother (both families) and "
                                         "Gauss-Newton on the same data; print pose/heading/map RMSE, NEES and "
                                         "run time, and write one figure of every estimate over the truth.")
    add_scenario_arguments(compare)
    compare.add_argument("--methods", default="all", help=methods_help)
    compare.add_argument("--matched", action="store_true",
                         help="assume the simulation's own noise (default: the scenario's assumed model)")
    compare.add_argument("--particles", type=int, default=200, help="FastSLAM particles (default 200)")
    compare.add_argument("--initial", choices=("ekf", "dead-reckoning"), default="ekf",
                         help="where the smoothers start: an EKF-SLAM estimate (default) or dead reckoning")
    compare.add_argument("--out", default="out", help="folder for the figure and the estimates (default out/)")
    compare.add_argument("--json", help="also write the table as JSON here")
    compare.add_argument("--quiet", action="store_true", help="no progress bars or chatter; the table only")
    compare.set_defaults(run=_compare, positive=("steps", "landmarks", "particles"))

    bench = sub.add_parser("bench", help="time and memory of each estimator against T and M",
                           description="Sweep the number of steps T and of landmarks M on circuit worlds; write "
                                       "bench.csv and a log-log figure with fitted slopes into --out.")
    bench.add_argument("--methods", default="all", help=methods_help)
    bench.add_argument("--quick", action="store_true", help="small sizes: under a minute")
    bench.add_argument("--steps-list", type=_size_list, help="T values of the T sweep, e.g. 250,500,1000")
    bench.add_argument("--landmarks-list", type=_size_list, help="M values of the M sweep, e.g. 50,100,200")
    bench.add_argument("--particles", type=int, default=100, help="FastSLAM particles (default 100)")
    bench.add_argument("--out", default="out/bench", help="folder for bench.csv and bench.png")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.set_defaults(run=_bench, positive=("particles",), seed=0)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _positive(parser, args, *getattr(args, "positive", ()))
    try:
        return args.run(args)
    except (ValueError, TypeError) as error:
        print(f"slamedu {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
