"""Shared test set-up: a headless matplotlib, tools' home folders in a temp dir, small worlds."""
import os
import tempfile

import numpy as np
import pytest

_HOME = tempfile.mkdtemp(prefix="slamedu-test-home-")
for var, sub in (("IPYTHONDIR", "ipython"), ("MPLCONFIGDIR", "matplotlib"), ("JUPYTER_CONFIG_DIR", "jupyter"),
                 ("JUPYTER_RUNTIME_DIR", "jupyter-runtime")):
    os.environ.setdefault(var, os.path.join(_HOME, sub))
os.environ["MPLBACKEND"] = "Agg"

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import slamedu as se  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="session")
def seed_world():
    return se.scenarios.seed()


@pytest.fixture(scope="session")
def seed_data(seed_world):
    return se.simulate(seed_world, seed=0)


@pytest.fixture(scope="session")
def small_circuit():
    """A 200-step circuit with 30 landmarks: quick for every estimator."""
    world = se.scenarios.circuit(200, 30, seed=1)
    return world, se.simulate(world, seed=1)


@pytest.fixture(scope="session")
def clutter_circuit():
    """``(model, data)``: a 300-step circuit of 20 landmarks without identities, p_D = 0.9 and 0.5 clutter
    returns a step (seed 0). EKF-SLAM with JCBB takes wrong pairings there (precision 0.97) that the
    smoothers' re-association repairs."""
    scenario = se.scenarios.circuit(300, 20, seed=0)
    data = se.simulate(scenario, seed=0, identities=False, detection_probability=0.9, clutter_rate=0.5)
    return scenario.model(), data


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# The tests import their helpers (lesson_runs, linear_world, ...) from this folder.
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
