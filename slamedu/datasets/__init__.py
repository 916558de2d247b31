"""Recorded runs: real robot data, loaded, binned to steps, with ground truth and a calibrated model.

>>> import slamedu as se
>>> run = se.datasets.mrclam(6, robot=2)      # bundled: UTIAS MR.CLAM dataset 6, robot 2
>>> run.data                                   # doctest: +SKIP
Dataset(MR.CLAM 6 robot 2: T=4430 steps, M=15 landmarks, K=3239 observations, with truth)
>>> est = se.EKFSLAM(run.model()).run(run.data)   # doctest: +SKIP

``mrclam(6, robot=2 or 3)`` needs nothing outside the package (the two runs are bundled,
quantised, in ``mrclam6.npz``); :func:`load_mrclam` reads the published files of any of
the nine MR.CLAM datasets (plain or gzipped) after you download them. Cite the data as
:data:`CITATION` (Leung, Halpern, Barfoot and Liu, IJRR 30(8), 2011).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from ..data import Dataset
from ..models import RangeBearingSensor, SlamModel, VelocityMotion
from ..validation import positive_int
from . import bundle
from .calibration import Calibration, calibrate_noise, choose_obs_loss, robust_std
from .mrclam import CITATION, bin_run, infer_dataset_number, read_raw

__all__ = ["CITATION", "Calibration", "RecordedRun", "by_name", "calibrate_noise", "choose_obs_loss", "load_mrclam",
           "mrclam", "robust_std", "BUNDLED"]

#: (dataset, robot) pairs shipped inside the package.
BUNDLED = ((6, 2), (6, 3))
#: The gate of the recommended robust settings: reject a re-sighting whose NIS exceeds this chi-square(2) quantile.
RECOMMENDED_GATE = 0.999


@dataclass(frozen=True, eq=False)
class RecordedRun:
    """A recorded run: the binned ``data`` (a :class:`~slamedu.Dataset` with ground truth),
    what binning found (``info``), and the model to run estimators with (:meth:`model`).

    ``info`` keys (from :func:`slamedu.datasets.mrclam.bin_run`): ``gaps`` (start in seconds,
    length) of each odometry gap and ``gap_steps``, ``vicon_gaps``, the dropped records
    (``dropped_robot_barcodes``, ``dropped_unknown_barcodes``, ``dropped_outside_run``,
    ``duplicate_odometry_times``), ``repeated_in_step``, ``n_steps``, ``n_obs``,
    ``duration_s``; plus ``obs_outliers`` (observations beyond 5 robust standard deviations
    of the calibration) and ``obs_loss_scores`` (why :meth:`model` picks its robust loss).
    """

    data: Dataset
    info: dict
    dataset: int | None
    robot: int
    dt: float
    citation: str = CITATION

    @cached_property
    def calibration(self) -> Calibration:
        """The noise measured against the ground truth (:func:`calibrate_noise`: MAD, 100-step and 5-sighting horizons)."""
        return calibrate_noise(self.data, VelocityMotion(self.dt), self.sensor)

    @cached_property
    def sensor(self) -> RangeBearingSensor:
        """360 degrees, ranges up to the largest measured one rounded up to the metre (8 m on MR.CLAM 6)."""
        return RangeBearingSensor(min_range=0.0, max_range=float(np.ceil(self.info["max_range"] + 1e-9)),
                                  min_bearing=-np.pi, max_bearing=np.pi)

    @cached_property
    def recommended_loss(self) -> str:
        """``"huber"`` or ``"cauchy"``: the loss whose density fits the whitened observation residuals best."""
        loss, scores = choose_obs_loss(self.calibration)
        self.info["obs_loss_scores"] = scores
        return loss

    def model(self, motion_std=None, obs_std=None, robust: bool = True, **changes) -> SlamModel:
        """The ``SlamModel`` for this run.

        ``VelocityMotion(dt)``, a 360-degree range-bearing sensor (:attr:`sensor`), the noise of
        :attr:`calibration` (override with ``motion_std=(sx, sy, stheta)`` or
        ``obs_std=(srange, sbearing)``), and, with ``robust=True`` (the recommended settings for
        recorded runs), ``gate=0.999`` in the filters and the robust observation loss of
        :attr:`recommended_loss` in the smoothers; ``robust=False`` gives the plain Gaussian
        model without a gate. Other keywords (``landmark_prior_std=``, ``gate=``, ...) are passed on.
        """
        motion_std = self.calibration.motion_std if motion_std is None else np.asarray(motion_std, float)
        obs_std = self.calibration.obs_std if obs_std is None else np.asarray(obs_std, float)
        if np.shape(motion_std) != (3,) or np.shape(obs_std) != (2,):
            raise ValueError(f"motion_std, obs_std: expected 3 and 2 standard deviations, got shapes "
                             f"{np.shape(motion_std)} and {np.shape(obs_std)}")
        fields = dict(motion=VelocityMotion(self.dt), sensor=self.sensor,
                      motion_noise=np.diag(np.square(motion_std)), obs_noise=np.diag(np.square(obs_std)),
                      n_landmarks=self.data.n_landmarks)
        if robust:
            fields.update(gate=RECOMMENDED_GATE, obs_loss=self.recommended_loss)
        fields.update(changes)
        return SlamModel(**fields)

    def __repr__(self) -> str:
        where = f"MR.CLAM {self.dataset}" if self.dataset else "MR.CLAM"
        return (f"RecordedRun({where} robot {self.robot}: {self.data.n_steps} steps of {self.dt} s, "
                f"{self.data.n_obs} measurements of {self.data.n_landmarks} landmarks, "
                f"{len(self.info['gaps'])} odometry gaps)")


def _run(raw, dataset, robot, dt, n_steps, identities=True, **options) -> RecordedRun:
    label = f"MR.CLAM {dataset} robot {robot}" if dataset else f"MR.CLAM robot {robot}"
    data, info = bin_run(raw, robot, dt=dt, n_steps=n_steps, name=label, **options)
    if not isinstance(identities, bool):
        raise TypeError(f"identities: expected True or False, got {identities!r}")
    if not identities:
        data = data.without_identities()
    run = RecordedRun(data=data, info=info, dataset=dataset, robot=robot, dt=float(dt))
    info["obs_outliers"] = int(run.calibration.obs_outliers.sum())
    run.recommended_loss  # noqa: B018 - fills info["obs_loss_scores"]
    return run


def load_mrclam(folder, robot: int, dataset: int | None = None, dt: float = 0.2, n_steps: int | None = None,
                identities: bool = True, **options) -> RecordedRun:
    """Read and bin the published files of one robot of an MR.CLAM dataset in ``folder``.

    ``folder`` holds ``RobotN_Odometry.dat``, ``RobotN_Measurement.dat``,
    ``RobotN_Groundtruth.dat``, ``Landmark_Groundtruth.dat`` and ``Barcodes.dat``, each plain or
    gzipped (``.dat.gz``), as downloaded. ``dataset`` (1-9) labels the run; by default it is read
    from a folder name such as ``MRCLAM_Dataset6``. ``dt``: the step (seconds); ``n_steps``: keep
    a prefix. ``identities=False`` withholds the barcodes: ``obs_landmark`` is -1 (unknown) and the
    true landmark of each measurement is kept in ``true_obs_landmark``, for the metrics and the
    noise calibration only (the same as ``run.data.without_identities()``). ``options`` go to
    :func:`slamedu.datasets.mrclam.bin_run` (``gap_s``, ``max_hold_s``).
    """
    dataset = infer_dataset_number(folder) if dataset is None else positive_int("dataset", dataset)
    return _run(read_raw(Path(folder), robot), dataset, robot, dt, n_steps, identities, **options)


def mrclam(dataset: int = 6, robot: int = 2, dt: float = 0.2, n_steps: int | None = None, identities: bool = True,
           **options) -> RecordedRun:
    """A bundled MR.CLAM run: dataset 6, robot 2 (the easier one) or 3 (the hard case).

    The whole run is bundled (about 886 s, 4430 steps of 0.2 s); ``n_steps`` keeps a prefix;
    ``identities=False`` withholds the barcodes (as for :func:`load_mrclam`).
    Other datasets and robots: download them and use :func:`load_mrclam`.
    """
    if (dataset, robot) not in BUNDLED:
        raise ValueError(f"dataset, robot: bundled are {', '.join(f'({d}, {r})' for d, r in BUNDLED)}; got "
                         f"({dataset!r}, {robot!r}); download the others and use se.datasets.load_mrclam(folder, robot)")
    with resources.files(__package__).joinpath(f"mrclam{dataset}.npz").open("rb") as handle:
        with np.load(handle, allow_pickle=False) as archive:
            raw = bundle.decode(archive, prefix=f"robot{robot}_")
    return _run(raw, dataset, robot, dt, n_steps, identities, **options)


def by_name(name: str) -> RecordedRun:
    """A bundled run by its short name, ``"mrclam6:2"`` (dataset 6, robot 2), as the CLI's ``--dataset`` takes it."""
    text = str(name).strip().lower()
    choices = ", ".join(f"mrclam{d}:{r}" for d, r in BUNDLED)
    if not text.startswith("mrclam") or ":" not in text:
        raise ValueError(f"unknown recorded run {name!r}; expected one of {choices}")
    number, robot = text[len("mrclam"):].split(":", 1)
    try:
        key = (int(number), int(robot))
    except ValueError:
        raise ValueError(f"unknown recorded run {name!r}; expected one of {choices}") from None
    if key not in BUNDLED:
        raise ValueError(f"{name!r} is not bundled; expected one of {choices} (others: se.datasets.load_mrclam)")
    return mrclam(*key)
