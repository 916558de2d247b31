"""What the factorisations raise."""
from __future__ import annotations

import numpy as np


class NotPositiveDefinite(np.linalg.LinAlgError):
    """The matrix given as an information (precision) matrix is not positive definite."""
