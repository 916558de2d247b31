"""The textbook versions: each core algorithm as it is written on the board, short and readable.

A lesson shows these; the estimators in :mod:`slamedu.estimators` are the fast versions, and a
test proves each pair equal (``tests/textbook/``). Every function here fits on one screen, names
its variables as the textbook does (mean ``mu``, covariance ``P``, gain ``K``), and uses the one
model of :mod:`slamedu.models`; each fast estimator's docstring says which textbook version it
equals and what it does differently to be fast.

- :mod:`.kalman`: the linear Kalman filter, the RTS smoother and the same smoother as one
  least-squares solve (lesson 1).
- :mod:`.ekf`: EKF-SLAM, dense: predict, update (Joseph form), add a landmark, the whole run;
  equal to :class:`slamedu.EKFSLAM`.
- :mod:`.gauss_newton`: plain Gauss-Newton on the whole path and map, residuals and Jacobian
  built densely; the optimum of :class:`slamedu.GaussNewtonSmoother`.
- :mod:`.fastslam`: FastSLAM 1.0, particle by particle; equal to :class:`slamedu.FastSLAM` with
  ``version=1`` on the same seed.
- :mod:`.mean_field`: one natural-gradient (coordinate-ascent) step of the mean-field Gaussian and its
  iteration; the optimum of :class:`slamedu.VariationalSmoother` (``family="mean-field"``).
"""
from . import ekf, fastslam, gauss_newton, kalman, mean_field  # noqa: E402,F401
