"""The ``slamedu`` parser and its entry point, ``main``."""
from __future__ import annotations

import argparse
import sys
import warnings

from .. import __version__
from ..association import STRATEGIES
from ..estimators import registry
from ..estimators.registry import INITIALS, Options
from .commands import (bench_command, compare_command, lessons_command, simulate_command, study_command)
from .options import (CliError, add_estimator_arguments, add_scenario_arguments, check_positive, methods_help,
                      size_list)


def build_parser() -> argparse.ArgumentParser:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(prog="slamedu", description="Filtering versus smoothing in 2-D landmark SLAM.",
                                     epilog=methods_help(), formatter_class=formatter)
    parser.add_argument("--version", action="version", version=f"slamedu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    simulate = sub.add_parser("simulate", help="simulate a world and save it (.npz) and its figure",
                              description="Simulate a world: the truth, the controls, the range-bearing "
                                          "observations and dead reckoning.")
    add_scenario_arguments(simulate)
    simulate.add_argument("--out", help="write the dataset (and the simulation's own model) here (.npz)")
    simulate.add_argument("--plot", help="write the world figure here (.png, .pdf, .svg)")
    simulate.set_defaults(run=simulate_command, positive=("steps", "landmarks"))

    compare = sub.add_parser("compare", help="run every estimator on one world and print the table",
                             description="Run every registered estimator on the same data; print pose/heading/map "
                                         "RMSE, NEES and run time, and write one figure of every estimate over "
                                         "the truth.", epilog=methods_help(), formatter_class=formatter)
    add_scenario_arguments(compare)
    compare.add_argument("--data", help="a saved dataset (.npz from 'slamedu simulate --out') instead of a scenario")
    compare.add_argument("--dataset", help="a recorded run bundled with slamedu, e.g. mrclam6:2 (MR.CLAM dataset 6, "
                                           "robot 2), with its calibrated model")
    add_estimator_arguments(compare, particles=200)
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
    compare.set_defaults(run=compare_command, positive=("steps", "landmarks", "particles"))

    study = sub.add_parser("study", help="every estimator over many simulated worlds, on every core or a cluster",
                           description="Simulate --worlds noise draws of one scenario (per-world seeds from --seed, "
                                       "the same whatever the engine), run the estimators on each, and print the "
                                       "median and 10-90th percentiles of their errors and NEES.",
                           epilog=methods_help(), formatter_class=formatter)
    add_scenario_arguments(study)
    add_estimator_arguments(study, particles=100)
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
    study.set_defaults(run=study_command, positive=("steps", "landmarks", "particles", "worlds"))

    bench = sub.add_parser("bench", help="time and memory of each estimator against T and M",
                           description="Sweep the number of steps T and of landmarks M on circuit worlds; write "
                                       "bench.csv and a log-log figure with fitted slopes into --out.",
                           epilog=methods_help(), formatter_class=formatter)
    add_estimator_arguments(bench, particles=100)
    bench.add_argument("--quick", action="store_true", help="small sizes: under a minute")
    bench.add_argument("--steps-list", type=size_list, help="T values of the T sweep, e.g. 250,500,1000")
    bench.add_argument("--landmarks-list", type=size_list, help="M values of the M sweep, e.g. 50,100,200")
    bench.add_argument("--fixed-landmarks", type=int, help="M of the T sweep (default 50; 20 with --quick)")
    bench.add_argument("--out", default="out/bench", help="folder for bench.csv and bench.png")
    bench.add_argument("--quiet", action="store_true", help="no progress bar or warnings")
    bench.set_defaults(run=bench_command, positive=("particles",), seed=0)

    lessons = sub.add_parser("lessons", help="copy the lessons (notebooks) and their worked solutions into a folder",
                             description="Copy the lessons (each a jupytext .py file and its .ipynb notebook) into "
                                         "DIR and the exercises' worked solutions into DIR/solutions/. Files that "
                                         "exist already are not overwritten unless --force is given.")
    lessons.add_argument("dir", metavar="DIR", help="the folder to copy into (made if missing)")
    lessons.add_argument("--force", action="store_true", help="overwrite files that exist already in DIR")
    lessons.set_defaults(run=lessons_command)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_positive(parser, args, *getattr(args, "positive", ()))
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
