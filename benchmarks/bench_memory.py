"""Peak resident memory of ``slamedu compare`` on a recorded run, each method alone and all together.

    .venv/bin/python benchmarks/bench_memory.py                        # mrclam6:2, this checkout
    .venv/bin/python benchmarks/bench_memory.py --before e0d47a5       # and a commit's package beside it
    .venv/bin/python benchmarks/bench_memory.py --methods ekf,gauss-newton --dataset mrclam6:2

Every measurement is a fresh ``python -m slamedu.cli compare --dataset D --quiet --out TMP``
child process (``--methods X`` for one method, none for all of them); its peak resident set
size (``ru_maxrss`` of that child, from ``os.wait4``) is what ``/usr/bin/time -f %M`` reports.
``--before REV`` extracts ``slamedu/`` of a git revision (``git archive``) into a temporary
folder and runs the same commands against it, the two side by side.

The floors are what no compare run with the variational smoothers can go under: the interpreter,
``import torch`` (the variational smoothers need it; since the registry reads its modules' sources, only
a run that builds one of them imports it), torch with matplotlib's pyplot and slamedu, and those with
the dataset loaded.

One BLAS thread (set here). Peak RSS moves by a few tens of MB between runs of the same code
(the before column's "all" read 790, 811 and 823 MB in three runs), so read differences of that
size as noise.

Measured 24 Dec 2026 (2-core shared machine, ``--before f8db489``: the registry's walk imported every
estimator module, and so torch and numba, for every run; now only the modules that register, and the
variational smoother's imports torch when it runs; ``compare`` hands freed pages back after each
estimator):

    run                  before    now [MB]
    ekf                     389    132
    iekf                    390    133
    fastslam                396    158   (filterpy, which it needs, imports scipy.stats)
    fixed-lag               390    132
    vi-mean-field           446    367
    vi-structured           464    380
    gauss-newton            393    133
    all (default list)      471    408
    floors: python 16, import torch 218, torch + pyplot + slamedu 288, ... + dataset loaded 298

The session before (``--before e0d47a5``): all 790 -> 511 MB (the fixed-lag windows no longer chained to every
predecessor, the structured VI's cubature a few factors at a time).

The issue's target, 300 MB for the whole default list, is at the floor of ``import torch`` with pyplot,
slamedu and the dataset (298 MB) and leaves no room for a run: unreachable while the variational smoothers,
in the default list, use torch. A compare of the filters and Gauss-Newton stays at 132-158 MB.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("ekf", "iekf", "fastslam", "fixed-lag", "vi-mean-field", "vi-structured", "gauss-newton")
FLOORS = {
    "python": "pass",
    "import torch": "import torch",
    "torch + pyplot + slamedu": "import torch, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot, slamedu",
    "... + dataset loaded": "import torch, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot, slamedu; "
                            "slamedu.datasets.by_name({dataset!r}).data",
}


def peak_mb(args, source: Path) -> float:
    """Peak resident memory (MB, 2^20 bytes) of ``python ARGS`` run with ``source`` first on the path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(source), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    child = subprocess.Popen([sys.executable, *args], env=env, cwd=source, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    error = child.stderr.read().decode(errors="replace")
    if child.returncode:
        raise RuntimeError(f"{' '.join(args)} failed ({child.returncode}): {error.strip()[-400:]}")
    return usage.ru_maxrss / 1024  # kilobytes on Linux


def compare_peak(source: Path, dataset: str, methods: str | None) -> float:
    with tempfile.TemporaryDirectory() as out:
        args = ["-m", "slamedu.cli", "compare", "--dataset", dataset, "--quiet", "--out", out]
        return peak_mb(args + (["--methods", methods] if methods else []), source)


def checkout(revision: str, into: Path) -> Path:
    """``slamedu/`` of ``revision`` extracted under ``into`` (the package a compare run imports)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "slamedu"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default="mrclam6:2", help="a recorded run (default mrclam6:2)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated registry names, each alone")
    parser.add_argument("--before", help="a git revision to measure beside this checkout")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        sources = {"now": ROOT}
        if args.before:
            sources = {f"before ({args.before})": checkout(args.before, Path(tmp)), **sources}
        print(f"peak resident memory [MB] of `slamedu compare --dataset {args.dataset} --quiet`, one process each")
        rows = [(name, name) for name in args.methods.split(",")] + [("all (default list)", None)]
        print(f"{'run':<26}" + "".join(f"{name:>22}" for name in sources))
        for label, methods in rows:
            cells = [compare_peak(source, args.dataset, methods) for source in sources.values()]
            print(f"{label:<26}" + "".join(f"{cell:>22.0f}" for cell in cells), flush=True)
        print("\nfloors [MB] (this checkout)")
        for label, code in FLOORS.items():
            print(f"{label:<26}{peak_mb(['-c', code.format(dataset=args.dataset)], ROOT):>22.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
