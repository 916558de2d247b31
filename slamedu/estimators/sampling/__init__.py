"""A reference posterior: what the approximations are measured against (not an estimator of ``compare``).

- :mod:`.hmc`: :class:`HMC`, Hamiltonian Monte Carlo over the whole path and map, many chains in one
  torch batch, in coordinates relative to the first pose, with a mass matrix from the Laplace
  approximation; its estimate's ``info`` says whether the chains converged.
- :mod:`.frames`: the coordinates the chains move in (relative to pose 0, or the world's).
- :mod:`.diagnostics`: split-R-hat and the bulk and tail effective sample sizes, and the verdict.

>>> ref = HMC(model, seed=0).run(data)      # doctest: +SKIP
>>> ref.info.converged, ref.info.max_rhat   # doctest: +SKIP
"""
from .diagnostics import Diagnostics, ess_bulk, ess_tail, split_rhat, summary
from .frames import FirstPoseFrame, WorldFrame
from .hmc import HMC, SamplePosterior, SamplerInfo, coordinate_names

__all__ = ["Diagnostics", "FirstPoseFrame", "HMC", "SamplePosterior", "SamplerInfo", "WorldFrame",
           "coordinate_names", "ess_bulk", "ess_tail", "split_rhat", "summary"]
