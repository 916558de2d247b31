"""Lesson 7's checkers: the references pass, typical mistakes fail with a useful message."""
import numpy as np

from slamedu.exercises import lesson07

from slamedu.exercises.solutions import lesson07 as solution


def test_reference_solutions_pass():
    assert lesson07.check_loglog_slope(solution.loglog_slope)
    assert lesson07.check_information_sparsity(solution.information_pattern)
    assert lesson07.check_ekf_memory(solution.ekf_memory)


def test_reference_pattern_matches_the_factor_graph():
    """The exercise's reference is what slamedu.factors really builds."""
    import slamedu as se
    from slamedu.factors import FactorGraph

    data = se.simulate(se.scenarios.circuit(30, 6, seed=2), seed=2)
    graph = FactorGraph(se.scenarios.circuit(30, 6, seed=2).model(), data)
    jac = graph.jacobian(graph.initial_guess())
    jac.data[:] = 1.0  # structure, not values: some Jacobian entries are zero at this point
    nonzero = (jac.T @ jac).toarray() > 0
    block = np.concatenate([np.repeat(np.arange(30), 3), 30 + np.repeat(np.arange(6), 2)])
    blocks = np.zeros((36, 36), bool)
    blocks[block[np.nonzero(nonzero)[0]], block[np.nonzero(nonzero)[1]]] = True
    assert np.array_equal(blocks[block][:, block], solution.information_pattern(30, 6, data.obs_step, data.obs_landmark))


def test_typical_mistakes():
    raw = lambda s, t: float(np.polyfit(s, t, 1)[0])  # noqa: E731
    assert "log(time)" in lesson07.check_loglog_slope(raw).message

    def no_chain(n_steps, n_landmarks, steps, landmarks):
        mask = solution.information_pattern(n_steps, n_landmarks, steps, landmarks)
        mask[0:3, 3:6] = mask[3:6, 0:3] = False
        return mask

    feedback = lesson07.check_information_sparsity(no_chain)
    assert not feedback and "linking pose 0 and pose 1" in feedback.message and "non-zero" in feedback.message
    assert "two numbers" in lesson07.check_ekf_memory(lambda m: 8 * (3 + m) ** 2).message
    assert "8 bytes" in lesson07.check_ekf_memory(lambda m: (3 + 2 * m) ** 2).message
    assert "expected 200, got 201" in lesson07.check_ekf_memory(lambda m: 8 * (3 + 2 * m) ** 2 + 1).message


def test_apparent_slope_checker():
    """The reference passes; each hint fires on its own mistake only."""
    assert lesson07.check_apparent_slope(solution.apparent_slope)
    assert "growing part b*T alone" in lesson07.check_apparent_slope(lambda a, b, s: 1.0).message
    local = lambda a, b, s: float(b * s[-1] / (a + b * s[-1]))  # noqa: E731
    message = lesson07.check_apparent_slope(local).message
    assert "local slope" in message and "growing part" not in message
    raw = lambda a, b, s: float(np.polyfit(s, a + b * np.asarray(s), 1)[0])  # noqa: E731
    message = lesson07.check_apparent_slope(raw).message
    assert "log(time)" in message and "local slope" not in message
    off = lambda a, b, s: solution.apparent_slope(a, b, s) + 0.1  # noqa: E731
    message = lesson07.check_apparent_slope(off).message
    assert "log(time)" not in message and "local slope" not in message and "growing part" not in message
