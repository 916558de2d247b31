"""The slamedu command, end to end, and the world figure."""
import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pytest

import slamedu as se
from slamedu import cli
from slamedu.plotting import plot_world


def test_simulate_writes_dataset_and_figure(tmp_path, capsys):
    out, png = tmp_path / "world.npz", tmp_path / "world.png"
    assert cli.main(["simulate", "--scenario", "seed", "--out", str(out), "--plot", str(png)]) == 0
    data = se.Dataset.load(out)
    assert data.n_steps == 40 and data.n_obs == 48
    assert png.stat().st_size > 10_000
    assert "dead reckoning ends" in capsys.readouterr().out


def test_simulate_circuit_options(tmp_path):
    out = tmp_path / "c.npz"
    assert cli.main(["simulate", "--scenario", "circuit", "--steps", "50", "--landmarks", "7",
                     "--motion", "velocity", "--seed", "3", "--out", str(out)]) == 0
    data = se.Dataset.load(out)
    assert data.n_steps == 50 and data.n_landmarks == 7


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--scenario", "moon"], "invalid choice"),
    (["simulate", "--scenario", "circuit", "--steps", "-5"], "--steps must be positive"),
    (["simulate", "--seed", "-1"], "--seed must be non-negative"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_options_fail_clearly(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_console_script_help():
    result = subprocess.run([sys.executable, "-m", "slamedu.cli", "simulate", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "--scenario" in result.stdout and "--plot" in result.stdout


def test_world_figure_is_labelled_and_equal_aspect(seed_data):
    fig, ax = plt.subplots()
    assert plot_world(seed_data, ax) is ax
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_aspect() == 1.0
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"true path", "dead reckoning (controls only)", "range-bearing measurements", "landmarks (true)"} <= set(labels)
    # One ray per observation, ending where the measurement puts the landmark.
    rays = [c for c in ax.collections if c.get_label() == "range-bearing measurements"][0]
    segments = np.array(rays.get_segments())
    assert len(segments) == seed_data.n_obs
    ends = segments[:, 1]
    assert np.allclose(ends, seed_data.true_landmarks[seed_data.obs_landmark], atol=1.5)
