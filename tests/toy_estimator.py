"""A toy estimator for the registry test: dead reckoning with wide covariances.

It is what a student's fifth estimator would be: one module with a class and one ``register``
call; ``register_toy()`` adds it, ``unregister("toy")`` takes it out again.
"""
import numpy as np

import slamedu as se
from slamedu.estimators.registry import EstimatorSpec, register


class ToyEstimator:
    """Dead reckoning, the landmarks at the prior: the simplest 'filter'."""

    def __init__(self, model):
        self.model = model

    def run(self, data, initial=None):
        poses = self.model.motion.rollout(data.start_pose, data.controls)
        steps = np.arange(1, data.n_steps + 1)[:, None, None]
        return se.Estimate(poses=poses, pose_covs=steps * np.eye(3), landmarks=np.zeros((data.n_landmarks, 2)),
                           landmark_covs=np.tile(self.model.landmark_prior_cov, (data.n_landmarks, 1, 1)),
                           method="toy (dead reckoning)", kind="filter")


def register_toy():
    return register(EstimatorSpec(name="toy", kind="filter", label="toy", color="tab:pink", order=30,
                                  summary="a toy: dead reckoning with growing covariance",
                                  build=lambda model, options: ToyEstimator(model)), module=__name__)
