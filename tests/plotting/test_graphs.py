"""Factor graphs drawn: every unknown and factor inside the axes, bad factors refused by name."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

import slamedu as se
from slamedu.plotting import chain_graph, plot_factor_graph, slam_graph


def test_a_chain_has_one_prior_a_motion_factor_per_step_and_the_measured_fixes():
    variables, factors = chain_graph(5, [True, False, True, True, False])
    kinds = [k for k, _ in factors]
    assert len(variables) == 5 and kinds.count("prior") == 1
    assert kinds.count("motion") == 4 and kinds.count("measurement") == 3


def test_the_slam_graph_has_a_factor_per_measurement_of_the_first_steps():
    data = se.simulate(se.scenarios.seed(), seed=0)
    variables, factors = slam_graph(data, 6)
    assert sum(k == "measurement" for k, _ in factors) == int(np.sum(data.obs_step < 6))
    assert all(name in variables for _, names in factors for name in names)


def test_everything_drawn_lies_inside_the_axes():
    fig, ax = plt.subplots()
    variables, factors = chain_graph(4, [True] * 4)
    plot_factor_graph(variables, factors, ax=ax)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for line in ax.lines:
        for x, y in zip(line.get_xdata(), line.get_ydata()):
            assert x0 < x < x1 and y0 < y < y1
    plt.close(fig)


@pytest.mark.parametrize("factors, message", [
    ([("odometry", ["a"])], "unknown kind 'odometry'"),
    ([("motion", ["a", "b"])], r"not in variables: \['b'\]"),
])
def test_bad_factors_are_refused_by_name(factors, message):
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match=message):
        plot_factor_graph({"a": (0.0, 0.0)}, factors, ax=ax)
    plt.close(fig)
