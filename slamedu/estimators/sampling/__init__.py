"""A reference posterior: what the approximations are measured against (not an estimator of ``compare``).

- :mod:`.hmc`: :class:`HMC`, Hamiltonian Monte Carlo over the whole path and map, many chains in one
  torch batch, in coordinates relative to the first pose, with a mass matrix from the Laplace
  approximation; its estimate's ``info`` says whether the chains converged.
- :mod:`.frames`: the coordinates the chains move in (relative to pose 0 with each pose that sees a
  landmark by its range and bearing, relative to pose 0 only, or the world's).
- :mod:`.gradient`: the log joint's gradient by hand, for a batch of chains.
- :mod:`.adaptation`: the warm-up's step-size adaptation (dual averaging).
- :mod:`.diagnostics`: split-R-hat and the bulk and tail effective sample sizes, and the verdict.

>>> ref = HMC(model, seed=0).run(data)      # doctest: +SKIP
>>> ref.info.converged, ref.info.max_rhat   # doctest: +SKIP
"""
from .diagnostics import Diagnostics, ess_bulk, ess_tail, split_rhat, summary
from .frames import FirstPoseFrame, SightingFrame, WorldFrame
from .draws import SamplePosterior
from .hmc import HMC, SamplerInfo, coordinate_names

__all__ = ["Diagnostics", "FirstPoseFrame", "HMC", "SamplePosterior", "SamplerInfo", "SightingFrame", "WorldFrame",
           "coordinate_names", "ess_bulk", "ess_tail", "split_rhat", "summary"]
