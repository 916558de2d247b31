"""The smoothers that minimise the negative log posterior: every estimate uses all the data.

- :mod:`.gauss_newton`, the MAP of the whole run, with its iteration (:mod:`.gauss_newton_steps`),
  its start from dead reckoning stretch by stretch (:mod:`.initialisation`) and the Laplace
  marginals (:mod:`.laplace`);
- :mod:`.fixed_lag`, the window of the last L poses, with one step's problem
  (:mod:`.fixed_lag_window`) and the window's Gaussian pieces (:mod:`.window`).
"""
