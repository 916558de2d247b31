"""What every estimator shares at its boundary: the model and the data it is given, the gate.

Every estimator's constructor checks its model with :func:`model`, and ``run`` its data with
:func:`dataset`, so the messages are the same everywhere; a filter refuses a warm start with
:func:`filter_initial`. :func:`gate_threshold` turns the ``gating=`` option of the filters into
an NIS threshold.
"""
from __future__ import annotations

from contextlib import contextmanager

from ..association.compatibility import chi2_threshold
from ..data import Dataset
from ..models import SlamModel
from ..validation import finite_array

#: ``gating=`` default of the filters: take the gate from ``model.gate``.
FROM_MODEL = "model"


def model(value) -> SlamModel:
    """A :class:`~slamedu.SlamModel` (what every estimator's constructor takes first)."""
    if not isinstance(value, SlamModel):
        raise TypeError(f"model: expected a SlamModel (e.g. scenario.model()), got {type(value).__name__}")
    return value


def dataset(value, model: SlamModel | None = None, identities: bool = True, who: str = "this estimator") -> Dataset:
    """A :class:`~slamedu.Dataset` that ``model`` (if given) can explain; with ``identities`` (what an
    estimator with known association needs), one whose every measurement says its landmark (``who``
    names the estimator in the error)."""
    if not isinstance(value, Dataset):
        raise TypeError(f"data: expected a slamedu.Dataset (from se.simulate or se.datasets), "
                        f"got {type(value).__name__}")
    if model is not None:
        model.check_dataset(value)
    if identities and not value.has_identities:
        raise ValueError(
            f"obs_landmark: {value.n_unidentified} of the dataset's {value.n_obs} measurements have no identity "
            f"(-1: unknown or clutter) and {who} uses known association; use association='jcbb' (or 'nn'), "
            "which decides who is who on its own: EKFSLAM(model, association='jcbb'), "
            "se.compare(data, model, association='jcbb'), slamedu compare --association jcbb; "
            "or data.with_true_identities() for the oracle's dataset")
    return value


def filter_initial(initial, who: str) -> None:
    """Filters start from the dataset's start pose and the landmark prior: ``initial`` must be None."""
    if initial is not None:
        raise ValueError(f"initial: {who} is a filter and starts from the dataset's start_pose; "
                         "initial= is a warm start for the smoothers")


def gating_option(gating, model: SlamModel):
    """The ``gating=`` option as given, with ``"model"`` replaced by the model's own gate."""
    return model.gate if isinstance(gating, str) and gating == FROM_MODEL else gating


def gate_threshold(gating) -> float | None:
    r"""The NIS threshold of a ``gating=`` option: None (no gate), a probability in (0, 1) (its
    :math:`\chi^2_2` quantile: 0.999 gives 13.8) or the threshold itself (a number > 1)."""
    if gating is None:
        return None
    value = float(finite_array("gating", gating, shape=()))
    if value <= 0 or value == 1:
        raise ValueError(
            f"gating: expected None, a probability in (0, 1) or an NIS threshold > 1, got {gating!r}"
        )
    return chi2_quantile(value, 2) if value < 1 else value


def chi2_quantile(p: float, dof: float) -> float:
    """The ``p``-quantile of :math:`\\chi^2_{dof}` (:func:`slamedu.association.compatibility.chi2_threshold`)."""
    return chi2_threshold(float(p), dof)


@contextmanager
def torch_threads(n: int = 1):
    """torch on ``n`` threads inside the block, the setting restored after. Small batches run fastest
    on one thread: the hand-offs between threads cost more than they save (ten times more on a busy
    two-core machine). The variational smoothers and HMC evaluate under it."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def torch_options(device, dtype):
    """``(torch.device, dtype)`` checked for a torch estimator: a device torch knows and can use here,
    float32 or float64 (None: float64). (torch is imported here, not at the top: ``import slamedu`` does not
    load it.)"""
    import torch

    if dtype is None:
        dtype = torch.float64

    try:
        device = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"device: {device!r} is not a torch device ({error})") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' was asked for but torch sees no CUDA device here; use device='cpu'")
    if dtype not in (torch.float32, torch.float64):
        raise ValueError(f"dtype: expected torch.float32 or torch.float64, got {dtype}")
    return device, dtype
