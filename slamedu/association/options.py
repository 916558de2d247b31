"""The association options the estimators share (``association``, ``association_gate``,
``landmark_life``, ``drop_ambiguous``), checked in one place."""
from __future__ import annotations

import numpy as np

from ..validation import choice
from .compatibility import gate_probability
from .lifecycle import LifeCycle

#: The strategies an estimator's ``association=`` option takes.
STRATEGIES = ("known", "nn", "jcbb")


def checked_options(association: str, association_gate: float, landmark_life: LifeCycle | None,
                    drop_ambiguous: bool = True) -> tuple[str, float, LifeCycle, bool]:
    """``(association, association_gate, landmark_life, drop_ambiguous)`` checked: a strategy of
    :data:`STRATEGIES`, a gate probability in (0, 1), a :class:`LifeCycle` (None: the default one) and a
    bool; a bad value raises naming its field."""
    association = choice("association", association, STRATEGIES)
    gate = gate_probability("association_gate", association_gate)
    life = LifeCycle() if landmark_life is None else landmark_life
    if not isinstance(life, LifeCycle):
        raise TypeError(f"landmark_life: expected a slamedu.association.LifeCycle, got {landmark_life!r}")
    if not isinstance(drop_ambiguous, (bool, np.bool_)):
        raise TypeError(f"drop_ambiguous: expected True or False, got {drop_ambiguous!r}")
    return association, gate, life, bool(drop_ambiguous)
