"""Execute a lesson once per test session, in the environment `make lab` gives its kernels.

``make lab-env`` prints that environment (the Makefile's exports, without the shell's
MPLBACKEND: a student's shell has none, and the test process sets Agg for itself). The
kernel gets it plus ``SLAMEDU_FAST=1``, the documented fast mode. Several tests read the
same executed notebook (it runs, it shows figures, its text quotes only printed numbers),
so each lesson executes once: ``executed(path)`` caches the result.
"""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import jupytext
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
LESSONS = sorted((ROOT / "lessons").glob("[0-9][0-9]_*.py"))

_CACHE: dict[Path, tuple] = {}


def lab_environment() -> dict[str, str]:
    """What ``make lab`` exports to JupyterLab (and so to every kernel it starts)."""
    shell = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    out = subprocess.run(["make", "-s", "--no-print-directory", "lab-env"], cwd=ROOT, env=shell,
                         capture_output=True, text=True, check=True).stdout
    env = {}
    for line in out.splitlines():
        key, sep, value = line.partition("=")
        if sep and key.isidentifier():
            env[key] = value
    return env


def executed(path: Path):
    """``(notebook, seconds)``: the lesson executed top to bottom in fast mode, under make lab's environment."""
    path = Path(path)
    if path not in _CACHE:
        notebook = jupytext.read(path)
        env = dict(lab_environment(), SLAMEDU_FAST="1")
        start = time.perf_counter()
        client = NotebookClient(notebook, timeout=600, kernel_name="python3", allow_errors=True,
                                resources={"metadata": {"path": str(path.parent)}})
        client.execute(env=env)
        _CACHE[path] = (notebook, time.perf_counter() - start)
    return _CACHE[path]


def outputs(notebook):
    """Every output of every code cell."""
    return [out for cell in notebook.cells if cell.cell_type == "code" for out in cell.get("outputs", [])]


def count_figures(notebook) -> int:
    return sum("image/png" in out.get("data", {}) for out in outputs(notebook))


def errors(notebook) -> list[str]:
    return [f"{out.get('ename')}: {out.get('evalue')}" for out in outputs(notebook) if out.get("output_type") == "error"]
