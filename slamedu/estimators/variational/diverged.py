"""What the variational smoother raises when its ELBO is not finite, apart from torch: the estimator's
module imports it at the top, the optimizers (which import torch) where they raise it."""
from __future__ import annotations

DIVERGED_HINT = ("lower lr, check that the model matches the data (motion and sensor noise, landmark count), "
                 "or start from a better initial estimate (initial=a filter's Estimate)")


class VariationalDiverged(FloatingPointError):
    """The ELBO became non-finite: the fit diverged."""
