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


# --- mistakes are one line and exit status 2, found before any long work -------------------------------
def _fails(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err


def test_out_that_is_a_file_fails_before_the_work(tmp_path, capsys, monkeypatch):
    existing = tmp_path / "table.txt"
    existing.write_text("keep me")
    calls = []
    monkeypatch.setattr("slamedu.experiments.comparison.compare", lambda *a, **k: calls.append(a))
    assert "--out" in _fails(["compare", "--out", str(existing), "--quiet"], capsys)
    assert "--out" in _fails(["bench", "--quick", "--out", str(existing), "--quiet"], capsys)
    assert not calls and existing.read_text() == "keep me"


def test_unwritable_out_is_one_line(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "file").write_text("")
    err = _fails(["compare", "--out", str(locked / "file" / "sub"), "--quiet"], capsys)
    assert "--out" in err and err.count("\n") == 1


def test_circuit_options_are_refused_on_the_seed_world(capsys):
    err = _fails(["compare", "--scenario", "seed", "--steps", "1000", "--quiet"], capsys)
    assert "--steps" in err and "circuit" in err


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--version"])
    assert stop.value.code == 0 and se.__version__ in capsys.readouterr().out


def test_help_lists_every_registered_estimator():
    text = cli.build_parser().format_help()
    for spec in se.estimators.specs():
        assert spec.name in text and spec.summary in text


def test_compare_reads_a_saved_dataset_with_its_model(tmp_path, capsys):
    world_file = tmp_path / "world.npz"
    assert cli.main(["simulate", "--scenario", "circuit", "--steps", "40", "--landmarks", "6", "--out",
                     str(world_file)]) == 0
    capsys.readouterr()
    assert cli.main(["compare", "--data", str(world_file), "--methods", "ekf,gauss-newton", "--out",
                     str(tmp_path / "out"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "Gauss-Newton" in printed and "FastSLAM" not in printed


@pytest.mark.parametrize("content, message", [
    (b"not a zip archive", "not an .npz archive"),
    (None, "no such file"),
])
def test_compare_bad_data_file(tmp_path, capsys, content, message):
    path = tmp_path / "broken.npz"
    if content is not None:
        path.write_bytes(content)
    err = _fails(["compare", "--data", str(path), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert message in err and "pickle" not in err


def test_compare_data_without_a_model_or_of_the_wrong_kind(tmp_path, capsys, seed_data):
    bare = seed_data.save(tmp_path / "bare.npz")
    assert "no model" in _fails(["compare", "--data", str(bare), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    np.savez(tmp_path / "other.npz", weights=np.ones(3))
    err = _fails(["compare", "--data", str(tmp_path / "other.npz"), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert "not a slamedu dataset" in err


def test_pasted_model_repr_is_the_same_model():
    model = se.scenarios.seed().model().replace(gate=0.999, obs_loss="huber")
    names = {"np": np, **{n: getattr(se, n) for n in ("SlamModel", "CarMotion", "VelocityMotion", "RangeBearingSensor")}}
    again = eval(repr(model), names)  # what `slamedu compare` prints must paste back
    assert repr(again) == repr(model)
    np.testing.assert_array_equal(again.motion_noise, model.motion_noise)
    assert again.gate == 0.999 and again.obs_loss == "huber"


def test_quiet_prints_no_warnings(tmp_path):
    result = subprocess.run([sys.executable, "-W", "default", "-m", "slamedu.cli", "compare", "--scenario", "circuit",
                             "--steps", "30", "--landmarks", "40", "--methods", "ekf", "--out", str(tmp_path),
                             "--quiet"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""


def test_compare_on_a_recorded_run(tmp_path, capsys):
    assert cli.main(["compare", "--dataset", "mrclam6:2", "--methods", "ekf", "--out", str(tmp_path), "--quiet"]) == 0
    assert "EKF-SLAM" in capsys.readouterr().out
    assert "mrclam6:2" in _fails(["compare", "--dataset", "mrclam6:9", "--out", str(tmp_path), "--quiet"], capsys)
    assert "--matched" in _fails(["compare", "--dataset", "mrclam6:2", "--matched", "--out", str(tmp_path)], capsys)


def test_compare_with_unknown_association(tmp_path, capsys):
    """--association jcbb withholds the identities; the table adds the association's columns."""
    argv = ["compare", "--scenario", "circuit", "--steps", "120", "--landmarks", "20", "--world-seed", "2",
            "--association", "jcbb", "--detection", "0.9", "--clutter", "0.5", "--out", str(tmp_path), "--quiet"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "EKF-SLAM" in out and "precision" in out and "spurious" in out and "FastSLAM" not in out
    assert "Gauss-Newton" in out  # the smoother re-associates: it takes the option too
    assert "fixed-lag smoother" in out  # it re-associates inside its window
    assert "clutter" in _fails(["compare", "--scenario", "circuit", "--steps", "50", "--clutter", "0.5",
                                "--out", str(tmp_path), "--quiet"], capsys)
    err = _fails(["compare", "--association", "nn", "--methods", "ekf,iekf", "--out", str(tmp_path),
                  "--quiet"], capsys)
    assert "--association" in err and "iekf" in err and "use ekf" in err
