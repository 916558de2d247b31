"""The command line's shared parts: its error, the options several commands take, and their checks.

Every check here raises :class:`CliError` (one line on stderr, exit status 2) before any long
computation starts, naming the flag at fault.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from .. import scenarios
from ..estimators import registry
from ..estimators.registry import FASTSLAM_VERSIONS, Options

#: the options that only a generated circuit takes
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


def scenario(args) -> scenarios.Scenario:
    given = [name for name in CIRCUIT_ONLY if getattr(args, name, None) is not None]
    if args.scenario != "circuit":
        if given:
            flags = ", ".join("--" + name.replace("_", "-") for name in given)
            raise CliError(f"{flags}: only for --scenario circuit (the {args.scenario} world is fixed)")
        return scenarios.get(args.scenario)
    return scenarios.get("circuit", n_steps=args.steps or 500, n_landmarks=args.landmarks or 50,
                         seed=args.world_seed or 0, motion=args.motion or "car")


def output_folder(path: str, flag: str = "--out") -> Path:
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


def output_file(path: str | None, flag: str) -> Path | None:
    """A file path whose folder exists (or can be made) and can be written; None stays None."""
    if path is None:
        return None
    file = Path(path)
    if file.is_dir():
        raise CliError(f"{flag}: {file} is a folder; give a file name")
    output_folder(str(file.parent) if str(file.parent) else ".", flag)
    return file


def parse_methods(text: str) -> list[str]:
    try:
        return registry.parse_methods(text)
    except ValueError as error:
        raise CliError(f"--{error}") from None


def size_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"sizes must be positive, got {text!r}")
    return values


def check_positive(parser, args, *names):
    for name in names:
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive, got {value}")
    for name in ("seed", "world_seed"):
        value = getattr(args, name, None)
        if value is not None and value < 0:
            parser.error(f"--{name.replace('_', '-')} must be non-negative, got {value}")


def methods_help() -> str:
    lines = [f"  {spec.name:<15} {spec.kind:<9} {spec.summary}" for spec in registry.specs()]
    return "estimators (--methods):\n" + "\n".join(lines)


def add_estimator_arguments(parser, particles: int) -> None:
    parser.add_argument("--methods", default="all",
                        help=f"comma-separated subset of {','.join(registry.names())} (default: all)")
    parser.add_argument("--particles", type=int, default=particles, help=f"FastSLAM particles (default {particles})")
    parser.add_argument("--fastslam-version", type=int, choices=FASTSLAM_VERSIONS, default=Options().fastslam_version,
                        help="FastSLAM 1.0 (motion-model proposal) or 2.0 (proposal that uses the measurements; "
                             "default: ahead of 1.0 where 1.0's particles collapse, e.g. the seed world and a "
                             "sensor much more precise than the motion, and tied elsewhere; lesson 4)")
