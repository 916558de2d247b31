"""The variational smoother: a Gaussian q(poses, landmarks) that maximises the ELBO.

- :mod:`.smoother`, the estimator (``se.VariationalSmoother``), and :mod:`.natural`, its natural-gradient
  optimizer (the phases, the ELBO's evaluation, the batched log joint);
- :mod:`.families`, the Gaussians q (mean-field, structured, full-rank), and :mod:`.precision`,
  the structured family's sparse precision on the shared solver core;
- :mod:`.expectations`, the marginal blocks and per-factor cubature; :mod:`.gaussian_vi`, the
  natural-gradient iteration and the ELBO of a fitted Gaussian; :mod:`.adam`, the seed's ADVI by Adam.
"""
