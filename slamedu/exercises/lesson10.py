"""Exercises of lesson 10, "Who is who": the chi-square gate, one pruning test of JCBB, and the Cauchy loss's weight."""
from __future__ import annotations

import numpy as np

from ..association.compatibility import chi2_threshold
from . import call_student, checker, describe, failed, passed


def _gate_cases():
    """``(innovation (2,), S (2, 2), probability)``: some inside the gate, some outside, some where
    the usual mistakes give the other answer."""
    s_range = np.array([[0.04, 0.0], [0.0, 0.0004]])  # range sd 0.2 m, bearing sd 0.02 rad
    s_tilted = np.array([[0.05, 0.004], [0.004, 0.0009]])
    s_wide = np.array([[4.0, 0.0], [0.0, 1.0]])
    return [
        (np.array([0.1, 0.01]), s_range, 0.99),     # D^2 = 0.5: inside
        (np.array([0.7, 0.0]), s_range, 0.99),      # D^2 = 12.25: outside
        (np.array([0.5, 0.03]), s_range, 0.99),     # D^2 = 8.5: inside 9.21, outside chi2_1 (6.63)
        (np.array([0.3, -0.05]), s_tilted, 0.99),   # correlated S
        (np.array([0.0, 0.02]), s_tilted, 0.95),
        (np.array([2.5, 2.5]), s_wide, 0.99),       # D^2 = 7.8: inside; D = 2.8; y'Sy = 31
        (np.array([4.5, 0.0]), s_wide, 0.99),       # D^2 = 5.06: inside; y'Sy = 81
        (np.array([0.05, 0.0]), s_range, 0.99),     # D^2 = 0.0625, D = 0.25
        (np.array([1.5, 0.9]), s_wide, 0.99),       # D^2 = 1.37, D = 1.17
        (np.array([2.0, 0.0]), np.array([[0.2, 0.0], [0.0, 0.2]]), 0.99),  # D^2 = 20, y'Sy = 0.8
        (np.array([0.2, 0.0]), np.array([[0.01, 0.0], [0.0, 0.01]]), 0.99),  # D^2 = 4, D = 2 < 9.21 too
        (np.array([0.4, 0.0]), np.array([[0.01, 0.0], [0.0, 0.01]]), 0.99),  # D^2 = 16, D = 4 < 9.21
    ]


def mahalanobis2(innovation, s) -> float:
    r""":math:`D^2 = y^\top S^{-1} y`."""
    y = np.asarray(innovation, float)
    return float(y @ np.linalg.solve(np.asarray(s, float), y))


def reference_gate(innovation, s, probability=0.99) -> bool:
    r"""Whether the pairing passes the gate: :math:`y^\top S^{-1} y < \chi^2_2(\alpha)`."""
    return mahalanobis2(innovation, s) < chi2_threshold(probability, 2)


#: the mistakes the gate checker names: (verdict on a case, what to say)
_GATE_MISTAKES = (
    (lambda y, s, p: float(y @ s @ y) < chi2_threshold(p, 2),
     "you computed y' S y; the Mahalanobis distance divides by the covariance: y' S^-1 y "
     "(np.linalg.solve(S, y))"),
    (lambda y, s, p: np.sqrt(mahalanobis2(y, s)) < chi2_threshold(p, 2),
     "you compared the distance D with the gate; the chi-square gate is for its square, "
     "D^2 = y' S^-1 y"),
    (lambda y, s, p: mahalanobis2(y, s) < chi2_threshold(p, 1),
     "the gate has the wrong degrees of freedom: an innovation (range, bearing) has 2, "
     "so the gate is chi2.ppf(probability, 2)"),
    (lambda y, s, p: float(y @ y) < chi2_threshold(p, 2),
     "you left S out: the squared length of y in metres and radians mixes units; weigh it by S^-1"),
)


@checker
def check_gate(student_gate):
    """``student_gate(innovation (2,), S (2, 2), probability) -> bool``: does the pairing pass the gate?"""
    name = "the chi-square gate"
    cases = _gate_cases()
    answers = []
    for y, s, probability in cases:
        got, error = call_student(name, student_gate, y.copy(), s.copy(), probability)
        if error is not None:
            return error
        if not isinstance(got, (bool, np.bool_)):
            return failed(name, f"return True or False (whether the pairing passes), got {describe(got)}")
        answers.append(bool(got))
    expected = [reference_gate(y, s, p) for y, s, p in cases]
    if answers == expected:
        return passed(name, f"right on all {len(cases)} pairings, inside and outside the gate")
    for mistake, message in _GATE_MISTAKES:
        if answers == [bool(mistake(y, s, p)) for y, s, p in cases]:
            return failed(name, message)
    first = int(np.flatnonzero(np.array(answers) != np.array(expected))[0])
    y, s, probability = cases[first]
    verdict = "passes" if expected[first] else "fails"
    return failed(name, f"innovation {np.round(y, 4).tolist()} with S = {np.round(s, 4).tolist()} (probability "
                        f"{probability}): D^2 = {mahalanobis2(y, s):.2f} against the gate "
                        f"{chi2_threshold(probability, 2):.2f}, so it {verdict}; you said the opposite")


def reference_can_prune(paired: int, decided: int, n_measurements: int, best_paired: int) -> bool:
    r"""JCBB's bound: a partial hypothesis with ``paired`` pairings, having decided the first ``decided``
    of ``n_measurements`` measurements, can be pruned when even pairing every measurement still to
    decide cannot reach the best hypothesis found so far: ``paired + (n_measurements - decided) < best_paired``.
    A tie is kept: it can still win on a lower joint distance."""
    return paired + (n_measurements - decided) < best_paired


def _prune_cases():
    cases = []
    for k in (3, 5, 8):
        for decided in range(k + 1):
            for paired in range(decided + 1):
                for best in range(k + 1):
                    cases.append((paired, decided, k, best))
    return cases


_PRUNE_MISTAKES = (
    (lambda p, d, k, b: p + (k - d) <= b,
     "you prune ties as well (or count one measurement too few still to decide): a hypothesis that can at "
     "best equal the best's number of pairings can still win on a lower joint distance D^2; prune only when "
     "it cannot reach it, paired + (n_measurements - decided) < best_paired"),
    (lambda p, d, k, b: p < b,
     "you left out the measurements still to decide: each of them could still add a pairing"),
    (lambda p, d, k, b: p + (k - d) > b,
     "the test is the wrong way round: prune when the hypothesis can NOT reach the best"),
)


@checker
def check_can_prune(student_can_prune):
    """``student_can_prune(paired, decided, n_measurements, best_paired) -> bool``: can JCBB drop this branch?"""
    name = "JCBB's pruning test"
    cases = _prune_cases()
    answers = []
    for case in cases:
        got, error = call_student(name, student_can_prune, *case)
        if error is not None:
            return error
        if not isinstance(got, (bool, np.bool_)):
            return failed(name, f"return True (prune) or False (keep searching), got {describe(got)}")
        answers.append(bool(got))
    expected = [reference_can_prune(*case) for case in cases]
    if answers == expected:
        return passed(name, f"right on all {len(cases)} partial hypotheses")
    for mistake, message in _PRUNE_MISTAKES:
        if answers == [bool(mistake(*case)) for case in cases]:
            return failed(name, message)
    first = int(np.flatnonzero(np.array(answers) != np.array(expected))[0])
    paired, decided, k, best = cases[first]
    verdict = "can" if expected[first] else "cannot"
    return failed(name, f"{paired} pairings after deciding {decided} of {k} measurements, the best so far has "
                        f"{best}: at most {paired + k - decided} pairings are still possible, so it {verdict} "
                        "be pruned; you said the opposite")


def reference_cauchy_weight(e2, c):
    r"""The weight the Cauchy loss gives a residual in iteratively reweighted least squares:
    :math:`w = \rho'(e^2) = 1 / (1 + e^2 / c^2)`, with :math:`\rho(s) = c^2 \log(1 + s / c^2)`
    and :math:`e^2` the whitened squared residual."""
    return 1.0 / (1.0 + np.asarray(e2, float) / c**2)


#: (whitened squared residual e^2, scale c): small and large residuals, c above and below 1
_CAUCHY_CASES = [(0.0, 2.3849), (0.25, 2.3849), (1.0, 2.3849), (4.0, 2.3849), (9.0, 2.3849), (100.0, 2.3849),
                 (4.0e4, 2.3849), (2.0, 0.5), (0.5, 0.5), (30.0, 5.0)]

#: the mistakes the Cauchy checker names: (what the mistake returns, what to say)
_CAUCHY_MISTAKES = (
    (lambda e2, c: 1.0 / (1.0 + e2 / c),
     "the scale enters squared: w = 1 / (1 + e^2 / c^2), e^2 and c^2 both in squared standard deviations"),
    (lambda e2, c: c**2 * np.log1p(e2 / c**2),
     "that is the loss rho(e^2) itself; the weight is its derivative, rho'(e^2) = 1 / (1 + e^2 / c^2)"),
    (lambda e2, c: 1.0 / (1.0 + e2**2 / c**2),
     "e2 is already the squared residual e^2: do not square it again"),
    (lambda e2, c: 1.0 + 0.0 * e2,
     "a weight of 1 for every residual is the Gaussian loss; the Cauchy weight falls as the residual grows"),
)


@checker
def check_cauchy_weight(student_weight):
    """``student_weight(e2, c) -> float``: the Cauchy loss's weight for a whitened squared residual ``e2``."""
    name = "the Cauchy weight"
    answers = []
    for e2, c in _CAUCHY_CASES:
        got, error = call_student(name, student_weight, e2, c)
        if error is not None:
            return error
        try:
            value = float(got)
        except (TypeError, ValueError):
            return failed(name, f"return one number (the weight), got {describe(got)}")
        answers.append(value)
    expected = [float(reference_cauchy_weight(e2, c)) for e2, c in _CAUCHY_CASES]
    if np.allclose(answers, expected, rtol=1e-6, atol=1e-12):
        return passed(name, f"right on all {len(expected)} residuals: the weight of a residual of 200 standard "
                            f"deviations (e^2 = 40000, c = 2.3849) is {expected[6]:.1e}")
    for mistake, message in _CAUCHY_MISTAKES:
        if np.allclose(answers, [float(mistake(e2, c)) for e2, c in _CAUCHY_CASES], rtol=1e-6, atol=1e-12):
            return failed(name, message)
    first = int(np.flatnonzero(~np.isclose(answers, expected, rtol=1e-6, atol=1e-12))[0])
    e2, c = _CAUCHY_CASES[first]
    return failed(name, f"for e^2 = {e2}, c = {c} the weight is 1 / (1 + e^2 / c^2) = {expected[first]:.6g}; "
                        f"you returned {answers[first]:.6g}")
