"""`make lab` hands its kernels an environment in which figures show, and the kernel for
another Jupyter is installed where that Jupyter looks.

The lessons themselves execute under `make lab`'s environment in tests/lessons/test_lessons.py
(and must show figures there); here: the environment has no headless backend, the check
has teeth (the same lesson under MPLBACKEND=Agg shows none), and ``make kernel`` writes a
per-user kernelspec that starts the venv's python by its absolute path.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest
from nbclient import NotebookClient

from lesson_runs import LESSONS, ROOT, count_figures, lab_environment


def test_make_lab_gives_no_headless_backend():
    env = lab_environment()
    assert "PATH" in env, "make lab-env printed no environment"
    assert env.get("MPLBACKEND", "").lower() not in ("agg", "pdf", "svg", "cairo", "template"), \
        f"make lab exports MPLBACKEND={env['MPLBACKEND']}: the lessons' figures would not show in JupyterLab"


def test_headless_jobs_still_draw_headless():
    """demo and bench write PNGs from the shell, where there may be no display."""
    for target in ("demo", "bench"):
        commands = subprocess.run(["make", "-n", "-p", target], cwd=ROOT, capture_output=True, text=True).stdout
        assert f"{target}: MPLBACKEND = Agg" in commands, f"make {target} lost its headless backend"


@pytest.mark.slow
def test_the_figure_count_has_teeth():
    """The first lesson under MPLBACKEND=Agg (what `make lab` used to export) shows no figure."""
    notebook = jupytext.read(LESSONS[0])
    env = dict(lab_environment(), MPLBACKEND="Agg")
    NotebookClient(notebook, timeout=600, kernel_name="python3", allow_errors=True,
                   resources={"metadata": {"path": str(LESSONS[0].parent)}}).execute(env=env)
    assert count_figures(notebook) == 0


def test_make_kernel_installs_a_kernel_other_jupyters_find(tmp_path):
    """``make kernel`` installs per user (``--user``), not into .venv where another Jupyter does not look."""
    data_dir = tmp_path / "jupyter-data"
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    env.update(JUPYTER_DATA_DIR=str(data_dir), PY=sys.executable)
    result = subprocess.run(["make", "-s", "--no-print-directory", "kernel", f"PY={sys.executable}"], cwd=ROOT,
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    spec_file = data_dir / "kernels" / "slamedu" / "kernel.json"
    assert spec_file.exists(), f"no per-user kernelspec under {data_dir}: {result.stdout} {result.stderr}"
    spec = json.loads(spec_file.read_text())
    assert spec["display_name"] == "Python 3 (slamedu)"
    python = Path(spec["argv"][0])
    assert python.is_absolute() and python.exists(), spec["argv"]
    # the kernel's python has the package and ipykernel, whichever Jupyter starts it
    check = subprocess.run([str(python), "-c", "import slamedu, ipykernel"], capture_output=True, text=True,
                           env={k: v for k, v in env.items() if k != "PYTHONPATH"}, timeout=120)
    assert check.returncode == 0, check.stderr
    readme = (ROOT / "README.md").read_text()
    assert "Python 3 (slamedu)" in readme and "make kernel" in readme
