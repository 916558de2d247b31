"""se.experiments.study serially: one result per world, in order, with per-world seeds (the engines'
equality is main's concern; this is the serial path the lessons use)."""
import numpy as np

import slamedu as se


def test_a_serial_study_runs_and_repeats():
    world = se.scenarios.circuit(40, 10, seed=2)
    first = se.experiments.study(world, ["ekf"], 2, seed=1, progress=False)
    again = se.experiments.study(world, ["ekf"], 2, seed=1, progress=False)
    assert [r.index for r in first] == [0, 1]
    assert first[0].data_seed != first[1].data_seed
    for a, b in zip(first, again):
        assert a.pose_nees["ekf"].shape == (40,)
        np.testing.assert_allclose(a.pose_nees["ekf"], b.pose_nees["ekf"], rtol=1e-12)
    assert se.experiments.montecarlo.table(first, "pose_rmse")["ekf"]["worlds"] == 2
