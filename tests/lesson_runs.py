"""Execute a lesson once, as a student runs it, and share the run with every test that reads it.

A lesson executes in the environment `make lab` gives its kernels (``make lab-env`` prints it: the
Makefile's exports, without the shell's MPLBACKEND; a student's shell has none, and the test process
sets Agg for itself). There is one mode, the student's: no fast mode, so the numbers the tests check
are the numbers a student sees.

Several tests read the same executed notebook (it runs, it shows figures, its text quotes only
printed numbers, its claims hold), and so does the site's build (``tests/site/test_site.py``), so
each lesson executes once: :func:`executed` keeps the executed notebook in
``.cache/executed-lessons/``, keyed on the lesson's text and the package's sources, with a lock so
that parallel test workers wait for one run instead of making two.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import re
import subprocess
import time
from pathlib import Path

import jupytext
import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
LESSONS = sorted((ROOT / "lessons").glob("[0-9][0-9]_*.py"))
CACHE = ROOT / ".cache" / "executed-lessons"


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


def _key(path: Path) -> str:
    """A hash of the lesson and of everything in the package it runs (code and bundled data)."""
    digest = hashlib.sha256(path.read_bytes())
    for source in sorted((ROOT / "slamedu").rglob("*")):
        if source.is_file() and source.suffix in (".py", ".npz"):
            digest.update(str(source.relative_to(ROOT)).encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()


def executed(path):
    """``(notebook, seconds)``: the lesson executed top to bottom under make lab's environment (cached)."""
    path = Path(path)
    CACHE.mkdir(parents=True, exist_ok=True)
    target, key = CACHE / f"{path.stem}.ipynb", _key(path)
    with open(CACHE / f"{path.stem}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another worker executing this lesson: wait for its run
        if target.exists():
            cached = nbformat.read(target, as_version=4)
            meta = cached.metadata.get("slamedu", {})
            if meta.get("key") == key:
                return cached, meta["seconds"]
        notebook = jupytext.read(path)
        env = lab_environment()
        env.pop("SLAMEDU_FAST", None)
        start = time.perf_counter()
        client = NotebookClient(notebook, timeout=1200, kernel_name="python3", allow_errors=True,
                                resources={"metadata": {"path": str(path.parent)}})
        client.execute(env=env)
        seconds = time.perf_counter() - start
        notebook.metadata["slamedu"] = {"key": key, "seconds": seconds}
        nbformat.write(notebook, target)
        return notebook, seconds


def executed_dir() -> Path:
    """Every lesson executed (see :func:`executed`): the folder that holds the executed notebooks."""
    for path in LESSONS:
        executed(path)
    return CACHE


def outputs(notebook):
    """Every output of every code cell."""
    return [out for cell in notebook.cells if cell.cell_type == "code" for out in cell.get("outputs", [])]


def printed(notebook) -> str:
    """Everything the lesson printed (streams and plain-text results), in order, as one text."""
    parts = []
    for out in outputs(notebook):
        if out.get("output_type") == "stream":
            parts.append(out.get("text", ""))
        elif "text/plain" in out.get("data", {}):
            parts.append(out["data"]["text/plain"])
    return "\n".join(parts)


def number(notebook, pattern: str, group: int = 1) -> float:
    """The number a regular expression finds in what the lesson printed (its ``group``-th group);
    fails naming the pattern when the lesson did not print it."""
    found = re.search(pattern, printed(notebook))
    assert found, f"the lesson printed nothing matching {pattern!r}"
    return float(found.group(group).replace(",", ""))


def count_figures(notebook) -> int:
    return sum("image/png" in out.get("data", {}) for out in outputs(notebook))


def errors(notebook) -> list[str]:
    return [f"{out.get('ename')}: {out.get('evalue')}" for out in outputs(notebook) if out.get("output_type") == "error"]
