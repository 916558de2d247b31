"""The two containers that flow between the parts: ``Dataset`` (what was recorded)
and ``Estimate`` (what an estimator believes). Both validate on construction and
save to / load from ``.npz`` losslessly.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .geometry import wrap_angle
from .validation import choice, finite_array, index_array, positive_int

KINDS = ("filter", "smoother")
#: ``obs_landmark`` of a measurement whose landmark is not known.
UNKNOWN = -1
#: ``true_obs_landmark`` of a spurious return (clutter): it is of no landmark.
CLUTTER = -1


def _optional(name, value, shape):
    return None if value is None else finite_array(name, value, shape)


def _wrapped_poses(name, value, length):
    poses = _optional(name, value, (length, 3))
    if poses is not None:
        poses[:, 2] = wrap_angle(poses[:, 2])
    return poses


class DatasetFileError(ValueError):
    """A dataset file that cannot be loaded: missing, corrupt, or not written by ``Dataset.save``."""


@dataclass(frozen=True, eq=False)
class Dataset:
    """A recorded run: controls, observations and (when simulated) the truth.

    Steps are numbered 0..T-1: ``controls[t]`` moves the car from pose ``t-1``
    (``start_pose`` for t = 0) to pose ``t``, where it takes the observations
    whose ``obs_step`` is ``t``. Observations are flat arrays in time order.

    Fields
    ------
    start_pose : (3,) the known pose before step 0.
    controls : (T, 2) the control applied at each step.
    obs_step : (K,) int, 0..T-1, non-decreasing.
    obs_landmark : (K,) int, 0..M-1: which landmark (known data association), or
        :data:`UNKNOWN` (-1) where the measurement's landmark is not known (a dataset without
        identities, :meth:`without_identities`, or a spurious return, whose landmark is none).
        One landmark may be measured several times in one step (a real sensor does that, and
        binning a log to fixed steps makes it common); every estimator uses each measurement.
    obs_z : (K, 2) range (metres, > 0) and bearing (radians, in [-pi, pi]).
    true_poses : (T, 3) or None; true_landmarks : (M, 2) or None;
    dead_reckoning : (T, 3) or None, the noise-free integration of the controls.
    n_landmarks : M; taken from ``true_landmarks`` when given, else required
        (or inferred from the largest index of ``obs_landmark`` and ``true_obs_landmark``).
        0 only when nothing says how many landmarks there are (every identity unknown, no truth).
    name : a label for tables and plots.
    true_obs_landmark : (K,) int or None: the true landmark of each measurement, -1 for a spurious
        return (clutter), where the simulator or the recording knows it and ``obs_landmark`` does
        not say it. For metrics only: no estimator reads it (:mod:`slamedu.association_metrics`).

    Headings in ``start_pose``, ``true_poses`` and ``dead_reckoning`` are stored
    wrapped to [-pi, pi).
    """

    start_pose: np.ndarray
    controls: np.ndarray
    obs_step: np.ndarray
    obs_landmark: np.ndarray
    obs_z: np.ndarray
    true_poses: np.ndarray | None = None
    true_landmarks: np.ndarray | None = None
    dead_reckoning: np.ndarray | None = None
    n_landmarks: int | None = None
    name: str = ""
    true_obs_landmark: np.ndarray | None = None

    def __post_init__(self):
        setf = lambda key, value: object.__setattr__(self, key, value)  # noqa: E731
        start = finite_array("start_pose", self.start_pose, (3,))
        start[2] = wrap_angle(start[2])
        setf("start_pose", start)
        controls = finite_array("controls", self.controls, (None, 2))
        if len(controls) == 0:
            raise ValueError("controls: a dataset needs at least one step, got 0 controls")
        setf("controls", controls)
        n_steps = len(controls)
        setf("true_poses", _wrapped_poses("true_poses", self.true_poses, n_steps))
        setf("dead_reckoning", _wrapped_poses("dead_reckoning", self.dead_reckoning, n_steps))
        setf("true_landmarks", _optional("true_landmarks", self.true_landmarks, (None, 2)))

        obs_z = finite_array("obs_z", self.obs_z, (None, 2)) if np.size(self.obs_z) else np.zeros((0, 2))
        n_obs = len(obs_z)
        if self.true_landmarks is not None:
            if self.n_landmarks is not None and self.n_landmarks != len(self.true_landmarks):
                raise ValueError(
                    f"n_landmarks: {self.n_landmarks} disagrees with true_landmarks, "
                    f"which holds {len(self.true_landmarks)}"
                )
            n_landmarks = len(self.true_landmarks)
        elif self.n_landmarks is not None:
            n_landmarks = positive_int("n_landmarks", self.n_landmarks)
        else:
            largest = [np.max(a) for a in map(np.asarray, (self.obs_landmark, self.true_obs_landmark))
                       if a.ndim == 1 and a.size and a.dtype.kind in "iuf"]
            n_landmarks = int(max(largest, default=-1)) + 1
        obs_landmark = index_array("obs_landmark", self.obs_landmark, n_landmarks, n_obs, unknown=UNKNOWN)
        if n_landmarks == 0 and (n_obs == 0 or self.true_obs_landmark is not None):
            raise ValueError("n_landmarks: a dataset needs at least one landmark (pass n_landmarks=)")
        setf("n_landmarks", int(n_landmarks))
        true_obs = self.true_obs_landmark
        if true_obs is not None:
            true_obs = index_array("true_obs_landmark", true_obs, n_landmarks, n_obs, unknown=CLUTTER)
        setf("true_obs_landmark", true_obs)

        obs_step = index_array("obs_step", self.obs_step, n_steps, n_obs)
        if n_obs and np.any(np.diff(obs_step) < 0):
            i = int(np.argmax(np.diff(obs_step) < 0)) + 1
            raise ValueError(
                f"obs_step: observations must be in time order; step {obs_step[i]} follows step "
                f"{obs_step[i - 1]} at index {i} (sort them with np.argsort(obs_step, kind='stable'))"
            )
        if n_obs and np.any(obs_z[:, 0] <= 0):
            i = int(np.argmax(obs_z[:, 0] <= 0))
            raise ValueError(f"obs_z: ranges must be > 0, got {obs_z[i, 0]} at index {i}")
        if n_obs and np.any(np.abs(obs_z[:, 1]) > np.pi):
            i = int(np.argmax(np.abs(obs_z[:, 1]) > np.pi))
            raise ValueError(
                f"obs_z: bearings must be wrapped to [-pi, pi], got {obs_z[i, 1]} at index {i} "
                "(use slamedu.wrap_angle)"
            )
        setf("obs_step", obs_step)
        setf("obs_landmark", obs_landmark)
        setf("obs_z", obs_z)
        setf("name", str(self.name))

    # --- sizes and per-step access -------------------------------------------------
    @property
    def n_steps(self) -> int:
        """T, the number of steps (controls)."""
        return len(self.controls)

    @property
    def n_obs(self) -> int:
        """K, the number of range-bearing observations."""
        return len(self.obs_z)

    @property
    def has_truth(self) -> bool:
        return self.true_poses is not None and self.true_landmarks is not None

    @property
    def has_identities(self) -> bool:
        """Whether every measurement says which landmark it is of (``obs_landmark`` >= 0): what the
        estimators with known association (``association="known"``) need."""
        return bool(np.all(self.obs_landmark >= 0))

    @property
    def n_unidentified(self) -> int:
        """How many measurements have no identity (``obs_landmark`` == -1)."""
        return int(np.count_nonzero(self.obs_landmark < 0))

    @property
    def true_association(self) -> np.ndarray | None:
        """(K,) the true landmark of every measurement (-1: clutter), or None where nothing knows it:
        ``true_obs_landmark`` when given, else ``obs_landmark`` when every identity is known."""
        if self.true_obs_landmark is not None:
            return self.true_obs_landmark
        return self.obs_landmark if self.has_identities else None

    def without_identities(self) -> "Dataset":
        """The same measurements with every identity withheld (``obs_landmark`` all -1), the true
        association kept in ``true_obs_landmark`` for the metrics (a recorded run's barcodes, a
        simulation's landmark indices)."""
        truth = self.true_association  # None when some identities were unknown already: no record to keep
        return replace(self, obs_landmark=np.full(self.n_obs, UNKNOWN, dtype=np.int64), true_obs_landmark=truth)

    def with_true_identities(self) -> "Dataset":
        """The oracle's dataset: every measurement of a landmark with its true identity, the spurious
        returns dropped: what a known-association estimator is compared against."""
        truth = self.true_association
        if truth is None:
            raise ValueError("true_obs_landmark: this dataset does not know the true association of its "
                             f"{self.n_unidentified} unidentified measurements")
        keep = truth >= 0
        return replace(self, obs_step=self.obs_step[keep], obs_landmark=truth[keep], obs_z=self.obs_z[keep],
                       true_obs_landmark=None)

    @cached_property
    def obs_offsets(self) -> np.ndarray:
        """(T+1,) offsets: the observations of step t are ``slice(offsets[t], offsets[t+1])``."""
        return np.searchsorted(self.obs_step, np.arange(self.n_steps + 1), side="left")

    def observations_at(self, step: int):
        """``(landmark_indices, z)`` observed at ``step`` (possibly empty)."""
        lo, hi = self.obs_offsets[step], self.obs_offsets[step + 1]
        return self.obs_landmark[lo:hi], self.obs_z[lo:hi]

    @cached_property
    def obs_repeat(self) -> np.ndarray:
        """(K,) int: 0 for the first measurement of its landmark in its step, 1 for the second, ...

        All zeros when no landmark is measured twice in a step (every simulated world); 0 for a
        measurement without identity (its landmark is not known).
        """
        repeat = np.zeros(self.n_obs, dtype=int)
        if self.n_obs:
            # an unidentified measurement is a pair of its own (ids above every landmark's)
            landmark = np.where(self.obs_landmark >= 0, self.obs_landmark, self.n_landmarks + np.arange(self.n_obs))
            pair = self.obs_step.astype(np.int64) * (self.n_landmarks + self.n_obs) + landmark
            order = np.lexsort((np.arange(self.n_obs), pair))  # by pair, then dataset order
            sorted_pair = pair[order]
            first = np.r_[0, np.flatnonzero(np.diff(sorted_pair)) + 1]
            run_start = np.repeat(first, np.diff(np.r_[first, self.n_obs]))
            repeat[order] = np.arange(self.n_obs) - run_start
        return repeat

    @cached_property
    def landmark_observed(self) -> np.ndarray:
        """(M,) bool: was landmark j observed at least once? (By the true association where the
        identities are withheld.)"""
        seen = np.zeros(self.n_landmarks, dtype=bool)
        truth = self.true_association
        identities = self.obs_landmark if truth is None else truth
        seen[identities[identities >= 0]] = True
        return seen

    def truncate(self, n_steps: int) -> "Dataset":
        """The first ``n_steps`` steps of this run, with their observations."""
        n_steps = positive_int("n_steps", n_steps)
        if n_steps > self.n_steps:
            raise ValueError(f"n_steps: this dataset has {self.n_steps} steps, asked for {n_steps}")
        keep = slice(0, self.obs_offsets[n_steps])
        cut = lambda a: None if a is None else a[:n_steps]  # noqa: E731
        return Dataset(
            start_pose=self.start_pose, controls=self.controls[:n_steps],
            obs_step=self.obs_step[keep], obs_landmark=self.obs_landmark[keep], obs_z=self.obs_z[keep],
            true_poses=cut(self.true_poses), true_landmarks=self.true_landmarks,
            dead_reckoning=cut(self.dead_reckoning), n_landmarks=self.n_landmarks, name=self.name,
            true_obs_landmark=None if self.true_obs_landmark is None else self.true_obs_landmark[keep],
        )

    # --- save / load ---------------------------------------------------------------
    _ARRAYS = ("start_pose", "controls", "obs_step", "obs_landmark", "obs_z",
               "true_poses", "true_landmarks", "dead_reckoning", "true_obs_landmark")

    def save(self, path, model=None) -> Path:
        """Write every field to ``path`` (.npz); ``Dataset.load`` gives back an equal dataset.

        ``model``: a :class:`~slamedu.SlamModel` to keep beside the data (as JSON), e.g. the
        simulation's own, so that ``slamedu compare --data FILE`` can run on it.
        """
        arrays = {key: getattr(self, key) for key in self._ARRAYS if getattr(self, key) is not None}
        if model is not None:
            arrays["model_json"] = json.dumps(model.to_dict())
        path = Path(path)
        np.savez(path, n_landmarks=self.n_landmarks, name=self.name, **arrays)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path, with_model: bool = False):
        """The dataset saved at ``path``; with ``with_model``, ``(dataset, model or None)``.

        A missing, corrupt or foreign file raises :class:`DatasetFileError` naming what is wrong.
        """
        from .models import SlamModel

        path = Path(path)
        if not path.is_file():
            raise DatasetFileError(f"{path}: no such file")
        with path.open("rb") as handle:
            if handle.read(4) != b"PK\x03\x04":
                raise DatasetFileError(f"{path}: not an .npz archive (written by Dataset.save)")
        try:
            with np.load(path, allow_pickle=False) as archive:
                if not hasattr(archive, "files"):
                    raise DatasetFileError(f"{path}: a single array, not a slamedu dataset (.npz from Dataset.save)")
                missing = [key for key in ("start_pose", "controls", "obs_step", "obs_landmark", "obs_z",
                                           "n_landmarks", "name") if key not in archive.files]
                if missing:
                    raise DatasetFileError(f"{path}: not a slamedu dataset, missing {', '.join(missing)}")
                fields = {key: archive[key] for key in cls._ARRAYS if key in archive.files}
                model_json = str(archive["model_json"]) if "model_json" in archive.files else None
                n_landmarks, name = int(archive["n_landmarks"]), str(archive["name"])
        except DatasetFileError:
            raise
        except (OSError, EOFError, ValueError, KeyError) as error:
            kind = "holds Python objects, which slamedu never loads" if "pickle" in str(error) else \
                f"cannot be read as .npz ({type(error).__name__})"
            raise DatasetFileError(f"{path}: {kind}") from None
        try:
            data = cls(n_landmarks=n_landmarks, name=name, **fields)
            model = SlamModel.from_dict(json.loads(model_json)) if model_json else None
        except (ValueError, TypeError) as error:
            raise DatasetFileError(f"{path}: {error}") from None
        return (data, model) if with_model else data

    def __repr__(self) -> str:
        truth = "with truth" if self.has_truth else "no truth"
        unknown = self.n_unidentified
        identities = "" if not unknown else \
            (", identities withheld" if unknown == self.n_obs else f", {unknown} without identity")
        return (f"Dataset({self.name or 'unnamed'}: T={self.n_steps} steps, M={self.n_landmarks} "
                f"landmarks, K={self.n_obs} observations, {truth}{identities})")


def _check_covs(name, covs, method):
    """``covs`` (already a finite array, from :func:`finite_array`) checked symmetric and positive semi-definite."""
    if covs.ndim != 3:
        raise ValueError(f"{name}: expected a stack of square matrices, got shape {covs.shape}")
    asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max(initial=0.0)
    scale = np.abs(covs).max(initial=1.0)
    if asym > 1e-8 * max(scale, 1.0):
        raise ValueError(f"{name}: covariances from {method} are not symmetric (max asymmetry {asym:.3g})")
    if len(covs):
        symmetric = 0.5 * (covs + np.swapaxes(covs, 1, 2))
        try:  # positive definite (the usual case) is shown by a Cholesky, faster than eigenvalues
            np.linalg.cholesky(symmetric)
            return covs
        except np.linalg.LinAlgError:
            pass
        smallest = np.linalg.eigvalsh(symmetric).min()
        if smallest < -1e-9 * max(scale, 1.0):
            raise ValueError(
                f"{name}: covariances from {method} are not positive semi-definite "
                f"(smallest eigenvalue {smallest:.3g})"
            )
    return covs


@dataclass(frozen=True, eq=False)
class Estimate:
    """What an estimator returns.

    ``poses`` (T, 3) and ``pose_covs`` (T, 3, 3); ``landmarks`` (M, 2) and
    ``landmark_covs`` (M, 2, 2). For a *filter* (``kind="filter"``) ``poses[t]``
    uses the observations up to step t and the map is the one at the last step;
    for a *smoother* every entry uses all the data. ``info`` holds what is
    specific to the method (ELBO history, ESS, NIS, ...). Landmarks never
    observed keep their prior mean and covariance.

    ``posterior`` is what further analysis needs beyond the marginals, as a typed object
    (see :mod:`slamedu.estimators.posteriors`): the fitted variational family with its
    samples and ELBO terms, the Laplace approximation with its information matrix, the final
    particle set. It lives in memory only: ``save`` writes the marginals and ``info``.
    """

    poses: np.ndarray
    pose_covs: np.ndarray
    landmarks: np.ndarray
    landmark_covs: np.ndarray
    method: str
    kind: str
    runtime_s: float = 0.0
    info: Mapping = field(default_factory=dict)
    posterior: object = field(default=None, repr=False)

    def __post_init__(self):
        setf = lambda key, value: object.__setattr__(self, key, value)  # noqa: E731
        where = f"method {self.method!r}"
        poses = finite_array("poses", self.poses, (None, 3))
        poses[:, 2] = wrap_angle(poses[:, 2])
        setf("poses", poses)
        setf("pose_covs", _check_covs("pose_covs", finite_array("pose_covs", self.pose_covs, (len(poses), 3, 3)), where))
        landmarks = finite_array("landmarks", self.landmarks, (None, 2))
        setf("landmarks", landmarks)
        setf("landmark_covs", _check_covs(
            "landmark_covs", finite_array("landmark_covs", self.landmark_covs, (len(landmarks), 2, 2)), where))
        choice("kind", self.kind, KINDS)
        setf("method", str(self.method))
        setf("runtime_s", float(self.runtime_s))
        if not isinstance(self.info, Mapping):
            raise TypeError(f"info: expected a dict (or an estimator's info record), got {type(self.info).__name__}")

    @property
    def n_steps(self) -> int:
        return len(self.poses)

    @property
    def n_landmarks(self) -> int:
        return len(self.landmarks)

    def save(self, path) -> Path:
        """Write to ``.npz``. ``info`` may hold arrays, numbers, strings and dicts of arrays."""
        arrays, layout = {}, {}
        for key, value in self.info.items():
            if isinstance(value, dict):
                layout[key] = [str(k) for k in value]
                for sub, item in value.items():
                    arrays[f"info__{key}__{sub}"] = np.asarray(item)
            else:
                array = np.asarray(value)
                if array.dtype == object:
                    raise TypeError(f"info[{key!r}]: cannot save a {type(value).__name__}; use arrays or dicts of arrays")
                arrays[f"info__{key}"] = array
                layout[key] = None
        path = Path(path)
        np.savez(path, poses=self.poses, pose_covs=self.pose_covs, landmarks=self.landmarks,
                 landmark_covs=self.landmark_covs, method=self.method, kind=self.kind,
                 runtime_s=self.runtime_s, info_layout=json.dumps(layout), **arrays)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path) -> "Estimate":
        with np.load(path, allow_pickle=False) as archive:
            info = {}
            for key, subs in json.loads(str(archive["info_layout"])).items():
                if subs is None:
                    value = archive[f"info__{key}"]
                    info[key] = value.item() if value.ndim == 0 else value
                else:
                    info[key] = {_key(sub): archive[f"info__{key}__{sub}"] for sub in subs}
            return cls(poses=archive["poses"], pose_covs=archive["pose_covs"], landmarks=archive["landmarks"],
                       landmark_covs=archive["landmark_covs"], method=str(archive["method"]),
                       kind=str(archive["kind"]), runtime_s=float(archive["runtime_s"]), info=info)

    def __repr__(self) -> str:
        return (f"Estimate({self.method}, {self.kind}: T={self.n_steps}, M={self.n_landmarks}, "
                f"{self.runtime_s * 1e3:.1f} ms)")


def _key(text: str):
    """Dict keys come back as ints when they were ints (e.g. snapshot steps)."""
    return int(text) if text.lstrip("-").isdigit() else text
