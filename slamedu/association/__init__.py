"""Who is who: which landmark, if any, each measurement is of.

- :mod:`.compatibility`: a step's innovations against the belief, individual compatibility (the
  Mahalanobis distance against a :math:`\\chi^2_2` gate) and joint compatibility of a hypothesis;
- :mod:`.search`: nearest neighbour and JCBB (Neira and Tardós 2001), the brute force that
  checks JCBB, and the rule that drops ambiguous pairings;
- :mod:`.lifecycle`: the new-landmark rule and the life of a landmark (tentative, confirmed,
  deleted);
- :mod:`.options`: the strategies and the association options every estimator takes, checked once.

It imports no estimator: the filters and smoothers call it with their own beliefs.
"""
from .compatibility import StepProblem, chi2_threshold, joint_nis
from .lifecycle import LifeCycle, Tracks, expected_in_view, new_landmarks
from .options import STRATEGIES, checked_options
from .search import NONE, associate, best_by_enumeration, jcbb, jointly_compatible, nearest_neighbour, pairs_of, \
    unambiguous

__all__ = ["LifeCycle", "NONE", "STRATEGIES", "StepProblem", "Tracks", "associate", "best_by_enumeration", "checked_options",
           "chi2_threshold", "expected_in_view", "jcbb", "joint_nis", "jointly_compatible", "nearest_neighbour", "new_landmarks",
           "pairs_of", "unambiguous"]
