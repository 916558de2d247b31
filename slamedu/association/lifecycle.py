r"""What becomes of a measurement no landmark explains, and of a landmark no measurement finds.

**The new-landmark rule.** A measurement left unassociated (by nearest neighbour or JCBB) starts a
new landmark only when it is far from every mapped one,

.. math:: \min_j D^2_{ij} \ge \chi^2_2(\alpha_{\text{new}}), \qquad \alpha_{\text{new}} > \alpha,

so that between the association gate :math:`\chi^2_2(\alpha)` and the new-landmark gate lies a
band of **ambiguous** measurements, used for nothing: too far to be the landmark, too close to be
another. (One landmark seen twice, once inside its gate and once just outside, would otherwise
grow a twin.)

**The life cycle.** Clutter passes the new-landmark rule as easily as a real landmark seen for the
first time, so a new landmark is **tentative**: it is confirmed after ``confirm_after`` sightings,
and deleted if, before that, it is missed ``delete_after_misses`` times while **expected in view**
(its mean inside the field of view, a margin inside its edges, so a landmark at the edge is not
blamed for the sensor's noise). A spurious return is seldom seen again where it was, so it dies
young; a real landmark, seen with probability :math:`p_D` each step it is in view, survives its
first ``delete_after_misses`` looks with probability about :math:`1 - (1-p_D)^{m}`. Confirmed
landmarks are kept. For a Gaussian belief, deleting a landmark is marginalising it out (dropping its
rows and columns): exact, but what its sightings did to the pose stays done.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..validation import positive_int, positive_scalar
from .compatibility import chi2_threshold, gate_probability

TENTATIVE, CONFIRMED, DELETED = 0, 1, 2


def new_landmarks(d2, assignment, gate: float = 0.999) -> np.ndarray:
    r"""(k,) bool: which unassociated measurements start a new landmark, :math:`\min_j D^2_{ij} \ge
    \chi^2_2(\alpha_{\text{new}})` (``d2`` (k, n), every mapped landmark's distance; n may be 0)."""
    d2 = np.asarray(d2, dtype=float)
    threshold = chi2_threshold(gate_probability("new_landmark_gate", gate), 2)
    nearest = d2.min(axis=1) if d2.shape[1] else np.full(len(d2), np.inf)
    return (np.asarray(assignment) < 0) & (nearest >= threshold)


@dataclass(frozen=True)
class LifeCycle:
    """The rules of the module docstring: ``confirm_after`` sightings (the first included) confirm a
    tentative landmark; ``delete_after_misses`` misses in view delete it; ``new_landmark_gate``
    (> the association gate) is :func:`new_landmarks`' probability; ``view_margin``: the fraction of
    the range band and of the field of view left out at each edge when asking whether a landmark is
    expected in view."""

    confirm_after: int = 3
    delete_after_misses: int = 2
    new_landmark_gate: float = 0.999
    view_margin: float = 0.1

    def __post_init__(self):
        positive_int("confirm_after", self.confirm_after)
        positive_int("delete_after_misses", self.delete_after_misses)
        gate_probability("new_landmark_gate", self.new_landmark_gate)
        margin = positive_scalar("view_margin", self.view_margin, allow_zero=True)
        if margin >= 0.5:
            raise ValueError(f"view_margin: expected a fraction below 0.5, got {margin}")


def expected_in_view(sensor, pose, landmarks, margin: float = 0.1) -> np.ndarray:
    """(n,) bool: would ``sensor`` see ``landmarks`` (n, 2) from ``pose``, a ``margin`` (fraction of the
    range band and of the field of view) inside its edges?"""
    landmarks = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    z = sensor.h(pose, landmarks)
    dr = margin * (sensor.max_range - sensor.min_range)
    db = margin * (sensor.max_bearing - sensor.min_bearing)
    return ((sensor.min_range + dr <= z[:, 0]) & (z[:, 0] <= sensor.max_range - dr)
            & (sensor.min_bearing + db <= z[:, 1]) & (z[:, 1] <= sensor.max_bearing - db))


class Tracks:
    """The landmarks an estimator has started, by id (0, 1, ... in the order they were started):
    their status (tentative, confirmed, deleted), sightings and misses. :meth:`seen` and
    :meth:`missed` apply :class:`LifeCycle`; :meth:`missed` returns the ids it deleted."""

    def __init__(self, rules: LifeCycle):
        self.rules = rules
        self.status = np.zeros(0, dtype=int)
        self.hits = np.zeros(0, dtype=int)
        self.misses = np.zeros(0, dtype=int)
        self.merged_into = np.zeros(0, dtype=int)  # -1: not merged

    def __len__(self) -> int:
        return len(self.status)

    def start(self, count: int = 1) -> np.ndarray:
        """Start ``count`` tentative landmarks, each seen once; their ids."""
        ids = np.arange(len(self), len(self) + count)
        confirmed = self.rules.confirm_after <= 1
        self.status = np.r_[self.status, np.full(count, CONFIRMED if confirmed else TENTATIVE)]
        self.hits = np.r_[self.hits, np.ones(count, dtype=int)]
        self.misses = np.r_[self.misses, np.zeros(count, dtype=int)]
        self.merged_into = np.r_[self.merged_into, np.full(count, -1)]
        return ids

    def merge(self, keep: int, gone: int) -> None:
        """Landmark ``gone`` is landmark ``keep`` (a twin): ``keep`` takes its sightings (confirmed if
        either was, or if their sightings together confirm it); ``gone`` is deleted and remembered as
        merged into ``keep`` (:meth:`resolve`)."""
        self.hits[keep] += self.hits[gone]
        if self.status[gone] == CONFIRMED or self.hits[keep] >= self.rules.confirm_after:
            self.status[keep] = CONFIRMED
        self.status[gone] = DELETED
        self.merged_into[gone] = keep

    def resolve(self, ids) -> np.ndarray:
        """``ids`` with each merged landmark replaced by the one it was merged into (-1 stays -1)."""
        ids = np.array(ids, dtype=int)
        while True:
            known = ids >= 0
            target = np.full(len(ids), -1)
            target[known] = self.merged_into[ids[known]]
            move = target >= 0
            if not move.any():
                return ids
            ids[move] = target[move]

    def seen(self, ids) -> None:
        ids = np.asarray(ids, dtype=int)
        self.hits[ids] += 1
        promote = ids[(self.status[ids] == TENTATIVE) & (self.hits[ids] >= self.rules.confirm_after)]
        self.status[promote] = CONFIRMED

    def missed(self, ids) -> np.ndarray:
        """Count a miss in view for ``ids``; delete the tentative ones out of chances; their ids."""
        ids = np.asarray(ids, dtype=int)
        self.misses[ids] += 1
        gone = ids[(self.status[ids] == TENTATIVE) & (self.misses[ids] >= self.rules.delete_after_misses)]
        self.status[gone] = DELETED
        return gone

    @property
    def confirmed(self) -> np.ndarray:
        """The ids of the confirmed landmarks, in the order they were started."""
        return np.flatnonzero(self.status == CONFIRMED)
