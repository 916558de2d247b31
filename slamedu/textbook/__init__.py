"""The textbook versions: each core algorithm as it is written on the board, short and readable.

A lesson shows these; the estimators in :mod:`slamedu.estimators` are the fast versions, and a
test proves each pair equal (``tests/textbook/``). Every function here fits on one screen, names
its variables as the textbook does (mean ``mu``, covariance ``P``, gain ``K``), and uses the one
model of :mod:`slamedu.models`; each fast estimator's docstring says which textbook version it
equals and what it does differently to be fast.

- :mod:`.kalman`: the linear Kalman filter, the RTS smoother and the same smoother as one
  least-squares solve (lesson 1);
- :mod:`.ekf`: EKF-SLAM's predict, update (Joseph form) and new landmark (lesson 3);
- :mod:`.fastslam`: one FastSLAM step (lesson 4);
- :mod:`.gauss_newton`: the plain Gauss-Newton loop of the smoother (lessons 2 and 5);
- :mod:`.mean_field`: one natural-gradient step of the mean field (lesson 5).
"""
