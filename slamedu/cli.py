"""The ``slamedu`` command.

``slamedu simulate`` writes a world to .npz (and a figure); more subcommands
register themselves in ``COMMANDS``.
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
    for register in COMMANDS:
        register(sub)
    return parser


#: Functions ``register(subparsers)`` that add more subcommands (compare, bench).
COMMANDS: list = []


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
