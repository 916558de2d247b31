r"""Who is who in one step: nearest neighbour and joint compatibility branch and bound (JCBB).

Both take a :class:`~slamedu.association.compatibility.StepProblem` (k measurements, n candidate
landmarks, linearised at the belief's mean) and return an **assignment** ``a`` (k,) int: ``a[i]``
the landmark of measurement ``i``, or -1 (not associated: a new landmark or clutter, decided
by :func:`slamedu.association.lifecycle.new_landmarks`). A landmark takes at most one measurement
of a step.

**Nearest neighbour** (greedy): the individually compatible pairings :math:`D^2_{ij} < \chi^2_2(\alpha)`
are taken in increasing :math:`D^2_{ij}`, each as long as its measurement and its landmark are
free. Each pairing is judged on its own: two measurements that each fit some landmark are both
accepted even when together they would need the pose to be in two places.

**JCBB** (Neira and Tardós 2001) searches the tree of hypotheses: level i decides measurement i,
paired with one of its individually compatible landmarks (nearest first) or with none (the star
branch). A branch is followed only while its hypothesis :math:`\mathcal H` stays **jointly**
compatible,

.. math:: D^2_{\mathcal H} = y_{\mathcal H}^\top S_{\mathcal H}^{-1} y_{\mathcal H} < \chi^2_{2p}(\alpha),
          \qquad p = |\mathcal H|,

and the star branch only while it can still reach the best hypothesis found so far,
:math:`p(\mathcal H) + (k - i - 1) \ge p(\text{best})` (the bound). The answer has the most
pairings, and of those the lowest :math:`D^2_{\mathcal H}`.

The pruning of a jointly incompatible branch is a rule, not a theorem: :math:`D^2` never falls when
a pairing is added (a sub-vector's Mahalanobis distance is at most the vector's), but the gate
:math:`\chi^2_{2p}` rises with p, so a hypothesis could pass its gate where a prefix failed. JCBB
finds, exactly, the best hypothesis among those whose pairings are each individually compatible and
whose every prefix (in measurement order) is jointly compatible: :func:`best_by_enumeration`
enumerates every hypothesis to check it (tests/association/test_search.py).
"""
from __future__ import annotations

import itertools

import numpy as np

from .compatibility import StepProblem, chi2_threshold, gate_probability, joint_nis

#: ``assignment[i]`` of a measurement associated with no landmark.
NONE = -1


def _individual(problem: StepProblem, gate: float, d2=None) -> tuple[np.ndarray, float]:
    gate = gate_probability("gate", gate)
    d2 = problem.individual() if d2 is None else np.asarray(d2, float)
    return d2, chi2_threshold(gate, 2)


def nearest_neighbour(problem: StepProblem, gate: float = 0.99, d2=None) -> np.ndarray:
    r"""(k,) the greedy nearest-neighbour assignment (module docstring); ``d2`` (k, n): the
    :math:`D^2_{ij}` if already computed."""
    d2, threshold = _individual(problem, gate, d2)
    k, n = d2.shape
    assignment = np.full(k, NONE)
    taken = np.zeros(n, dtype=bool)
    rows, cols = np.nonzero(d2 < threshold)
    for flat in np.argsort(d2[rows, cols], kind="stable"):
        i, j = rows[flat], cols[flat]
        if assignment[i] == NONE and not taken[j]:
            assignment[i], taken[j] = j, True
    return assignment


def jcbb(problem: StepProblem, gate: float = 0.99, d2=None) -> tuple[np.ndarray, dict]:
    r"""``(assignment (k,), stats)``: the JCBB hypothesis (module docstring). ``stats``: ``nodes``, the
    branch-and-bound nodes visited; ``joint_nis``, its :math:`D^2_{\mathcal H}`; ``pairings``."""
    d2, threshold = _individual(problem, gate, d2)
    k = d2.shape[0]
    candidates = []
    for i in range(k):
        js = np.flatnonzero(d2[i] < threshold)
        candidates.append(js[np.argsort(d2[i, js], kind="stable")])
    best = {"pairs": [], "nis": 0.0}
    nodes = 0

    def visit(i, pairs, used, nis):
        nonlocal nodes
        nodes += 1
        if i == k:
            if (len(pairs), -nis) > (len(best["pairs"]), -best["nis"]):
                best["pairs"], best["nis"] = list(pairs), nis
            return
        if len(pairs) + (k - i) >= len(best["pairs"]):  # a pairing here can still reach the best
            for j in candidates[i]:
                if j in used:
                    continue
                trial = pairs + [(i, int(j))]
                trial_nis = joint_nis(problem, trial)
                if trial_nis < chi2_threshold(gate, 2 * len(trial)):
                    visit(i + 1, trial, used | {int(j)}, trial_nis)
        if len(pairs) + (k - i - 1) >= len(best["pairs"]):  # the star branch: i left unpaired
            visit(i + 1, pairs, used, nis)

    visit(0, [], frozenset(), 0.0)
    assignment = np.full(k, NONE)
    for i, j in best["pairs"]:
        assignment[i] = j
    return assignment, {"nodes": nodes, "joint_nis": best["nis"], "pairings": len(best["pairs"])}


def associate(problem: StepProblem, strategy: str, gate: float = 0.99, new_landmark_gate: float = 0.999,
              drop_ambiguous: bool = True, d2=None) -> tuple[np.ndarray, np.ndarray, int]:
    r"""One step's association as the estimators make it: ``(assignment (k,), d2 (k, n), nodes)``.

    ``strategy`` ``"jcbb"`` or ``"nn"`` is run on the landmarks with a measurement inside the gate
    :math:`\chi^2_2(\alpha)` (``gate``) only; with ``drop_ambiguous`` the ambiguous pairings are then
    dropped (:func:`unambiguous` against the new-landmark gate ``new_landmark_gate``). ``assignment[i]``
    indexes the problem's landmarks (-1: none); ``d2`` the :math:`D^2_{ij}` of every pairing (for the
    new-landmark rule); ``nodes`` JCBB's branch-and-bound nodes (0 for nearest neighbour)."""
    d2 = problem.individual() if d2 is None else np.asarray(d2, float)
    threshold = chi2_threshold(gate_probability("gate", gate), 2)
    assignment = np.full(d2.shape[0], NONE)
    nodes = 0
    candidates = np.flatnonzero(np.any(d2 < threshold, axis=0))
    if len(candidates):
        sub = problem.subset(candidates)
        if strategy == "jcbb":
            chosen, stats = jcbb(sub, gate, d2[:, candidates])
            nodes = stats["nodes"]
        elif strategy == "nn":
            chosen = nearest_neighbour(sub, gate, d2[:, candidates])
        else:
            raise ValueError(f"association: expected 'nn' or 'jcbb', got {strategy!r}")
        if drop_ambiguous:
            chosen = unambiguous(chosen, d2[:, candidates], chi2_threshold(new_landmark_gate, 2))
        paired = chosen >= 0
        assignment[paired] = candidates[chosen[paired]]
    return assignment, d2, nodes


def pairs_of(assignment) -> np.ndarray:
    """(p, 2) the ``(measurement, landmark)`` rows of an assignment, in measurement order."""
    assignment = np.asarray(assignment)
    i = np.flatnonzero(assignment != NONE)
    return np.stack([i, assignment[i]], 1).astype(int) if len(i) else np.zeros((0, 2), int)


def jointly_compatible(problem: StepProblem, assignment, gate: float = 0.99) -> bool:
    r"""Whether the hypothesis passes its gate, :math:`D^2_{\mathcal H} < \chi^2_{2p}(\alpha)` (True when empty)."""
    pairs = pairs_of(assignment)
    return not len(pairs) or joint_nis(problem, pairs) < chi2_threshold(gate_probability("gate", gate), 2 * len(pairs))


def best_by_enumeration(problem: StepProblem, gate: float = 0.99) -> np.ndarray:
    r"""The brute force JCBB is checked against: every hypothesis (each measurement with any landmark
    or none, each landmark at most once), kept when its pairings are individually compatible and its
    every prefix is jointly compatible; the most pairings, then the lowest :math:`D^2_{\mathcal H}`.
    :math:`(n+1)^k` hypotheses: for small k and n only."""
    d2, threshold = _individual(problem, gate)
    k, n = d2.shape
    best, best_key = np.full(k, NONE), (0, -0.0)
    for choice in itertools.product(range(-1, n), repeat=k):
        chosen = [j for j in choice if j >= 0]
        if len(set(chosen)) < len(chosen) or any(j >= 0 and d2[i, j] >= threshold for i, j in enumerate(choice)):
            continue
        pairs = pairs_of(np.array(choice))
        nis = [joint_nis(problem, pairs[:p]) for p in range(1, len(pairs) + 1)]
        if any(value >= chi2_threshold(gate, 2 * (p + 1)) for p, value in enumerate(nis)):
            continue
        key = (len(pairs), -(nis[-1] if nis else 0.0))
        if key > best_key:
            best, best_key = np.array(choice), key
    return best


def unambiguous(assignment, d2, threshold: float, landmark_threshold: float | None = None) -> np.ndarray:
    r"""The assignment without its **ambiguous** pairings. A pairing :math:`(i, j)` is dropped when

    - a measurement :math:`i'` the assignment leaves unpaired could be :math:`j` as well,
      :math:`D^2_{i'j} <` ``threshold`` (the new-landmark gate :math:`\chi^2_2(\alpha_{\text{new}})`
      in the estimators: a return too close to :math:`j` to start a landmark of its own), or
    - (with ``landmark_threshold``, the association gate :math:`\chi^2_2(\alpha)`) :math:`i` could be
      a landmark :math:`j'` that took no measurement, :math:`D^2_{ij'} <` ``landmark_threshold``.

    Two returns in one landmark's gate (a clutter return beside the real one, a landmark not yet
    mapped beside a mapped one) leave one of them unexplained, and the search may have paired the
    wrong one; with one landmark in view joint compatibility has nothing to tell them apart, and a
    tie in the number of pairings is broken by :math:`D^2_{\mathcal H}` alone. The rule uses
    neither: a step later the landmark is usually seen alone. Dropped measurements do not start
    landmarks either (they lie inside a landmark's gate). A filter needs this most at a loop closure,
    where the gates are widest and a wrong pairing cannot be taken back.
    """
    assignment = np.array(assignment, dtype=int)
    d2 = np.asarray(d2, dtype=float)
    paired = np.flatnonzero(assignment != NONE)
    if len(paired) == 0:
        return assignment
    free_measurements = assignment == NONE
    taken = np.zeros(d2.shape[1], dtype=bool)
    taken[assignment[paired]] = True
    drop = []
    for i in paired:
        j = assignment[i]
        rival = np.any(free_measurements & (d2[:, j] < threshold))
        if landmark_threshold is not None:
            rival = rival or np.any(~taken & (d2[i] < landmark_threshold))
        if rival:
            drop.append(i)
    assignment[drop] = NONE
    return assignment
