"""Lesson 10's checkers pass the worked solutions and name each typical mistake (and only it)."""
import numpy as np
from scipy import stats

from slamedu.exercises import lesson10, solution
from slamedu.exercises.solutions import lesson10 as worked


def test_the_worked_solutions_pass():
    assert lesson10.check_gate(worked.passes_gate)
    assert lesson10.check_can_prune(worked.can_prune)
    assert "solve" in solution(10, "passes_gate").code
    assert "best_paired" in solution(10, "can_prune").code
    assert lesson10.check_cauchy_weight(worked.cauchy_weight)
    assert "c**2" in solution(10, "cauchy_weight").code


def test_the_gate_cases_tell_the_mistakes_apart():
    cases = lesson10._gate_cases()
    right = [lesson10.reference_gate(*case) for case in cases]
    assert any(right) and not all(right)
    verdicts = [[bool(m(*case)) for case in cases] for m, _ in lesson10._GATE_MISTAKES]
    for verdict in verdicts:
        assert verdict != right
    assert len({tuple(v) for v in verdicts}) == len(verdicts)


def test_each_gate_mistake_gets_its_hint():
    s_times = lambda y, s, p=0.99: bool(y @ s @ y < stats.chi2.ppf(p, 2))  # noqa: E731
    assert "S^-1" in lesson10.check_gate(s_times).message
    root = lambda y, s, p=0.99: bool(np.sqrt(y @ np.linalg.solve(s, y)) < stats.chi2.ppf(p, 2))  # noqa: E731
    assert "square" in lesson10.check_gate(root).message
    one_dof = lambda y, s, p=0.99: bool(y @ np.linalg.solve(s, y) < stats.chi2.ppf(p, 1))  # noqa: E731
    assert "degrees of freedom" in lesson10.check_gate(one_dof).message
    no_s = lambda y, s, p=0.99: bool(y @ y < stats.chi2.ppf(p, 2))  # noqa: E731
    assert "left S out" in lesson10.check_gate(no_s).message
    never = lambda y, s, p=0.99: False  # noqa: E731
    feedback = lesson10.check_gate(never)
    assert not feedback and "you said the opposite" in feedback.message
    for hint in ("S^-1 (np.linalg", "its square", "degrees of freedom", "left S out"):
        assert hint not in feedback.message


def test_the_gate_checker_guards_its_input():
    assert "True or False" in lesson10.check_gate(lambda y, s, p=0.99: 3.0).message
    def unsolved(y, s, p=0.99):
        raise NotImplementedError
    assert "not implemented" in lesson10.check_gate(unsolved).message


def test_each_pruning_mistake_gets_its_hint():
    assert "ties" in lesson10.check_can_prune(lambda p, d, k, b: p + (k - d) <= b).message
    assert "still to decide" in lesson10.check_can_prune(lambda p, d, k, b: p < b).message
    assert "ties" in lesson10.check_can_prune(lambda p, d, k, b: p + (k - d - 1) < b).message  # the same on integers
    assert "wrong way round" in lesson10.check_can_prune(lambda p, d, k, b: p + (k - d) > b).message
    feedback = lesson10.check_can_prune(lambda p, d, k, b: False)
    assert not feedback and "you said the opposite" in feedback.message
    for hint in ("ties", "left out", "wrong way round"):
        assert hint not in feedback.message
    assert "True (prune)" in lesson10.check_can_prune(lambda p, d, k, b: 1).message


def test_the_pruning_rule_is_the_one_jcbb_uses():
    """slamedu.association.search.jcbb follows a pairing branch while paired + (k - i) >= best: the
    same bound, kept on a tie."""
    assert not lesson10.reference_can_prune(2, 3, 5, 4)  # 2 + 2 = 4: a tie, kept
    assert lesson10.reference_can_prune(1, 3, 5, 4)
    assert not lesson10.reference_can_prune(0, 0, 3, 3)


def test_each_cauchy_mistake_gets_its_hint():
    assert "enters squared" in lesson10.check_cauchy_weight(lambda e2, c: 1 / (1 + e2 / c)).message
    assert "the loss rho" in lesson10.check_cauchy_weight(lambda e2, c: c**2 * np.log1p(e2 / c**2)).message
    assert "do not square it" in lesson10.check_cauchy_weight(lambda e2, c: 1 / (1 + e2**2 / c**2)).message
    assert "Gaussian loss" in lesson10.check_cauchy_weight(lambda e2, c: 1.0).message
    feedback = lesson10.check_cauchy_weight(lambda e2, c: 1 / (1 + e2 / c**2) + (0.1 if e2 > 50 else 0.0))
    assert not feedback and "you returned" in feedback.message
    for hint in ("enters squared", "the loss rho", "do not square", "Gaussian loss"):
        assert hint not in feedback.message
    assert "one number" in lesson10.check_cauchy_weight(lambda e2, c: "heavy").message


def test_the_cauchy_weight_is_the_one_the_smoothers_use():
    """slamedu.factors's IRLS weight of the Cauchy loss, 1 / (1 + e^2 / c^2), at the package's default scale."""
    from slamedu.models.slam_model import DEFAULT_LOSS_SCALE
    c = DEFAULT_LOSS_SCALE["cauchy"]
    assert lesson10.reference_cauchy_weight(c**2, c) == 0.5
    assert lesson10.reference_cauchy_weight(4.0e4, c) < 2e-4
    assert all(c == DEFAULT_LOSS_SCALE["cauchy"] for e2, c in lesson10._CAUCHY_CASES[:7])
