r"""UTIAS MR.CLAM: reading the published files and binning them to fixed steps.

The UTIAS Multi-Robot Cooperative Localization and Mapping dataset (Leung, Halpern,
Barfoot and Liu, IJRR 30(8), 2011) has nine datasets; in each, five robots drive
among 15 barcoded landmarks in a 15 m x 8 m room while a Vicon system records the
truth. Per robot the files are

- ``RobotN_Odometry.dat``: time, forward speed v, turn rate omega (the commands, ~67 Hz
  with gaps),
- ``RobotN_Measurement.dat``: time, barcode, range, bearing (from a monocular camera:
  other robots' barcodes appear too),
- ``RobotN_Groundtruth.dat``: time, x, y, heading (Vicon),

and for the dataset ``Landmark_Groundtruth.dat`` (subject, x, y, sd x, sd y) and
``Barcodes.dat`` (subject -> barcode; subjects 1-5 are the robots, 6-20 the
landmarks). Lines that start with ``#`` are comments; every file may be gzipped.

Binning to steps of ``dt`` (:func:`bin_run`)
---------------------------------------------
With :math:`t_0` the first odometry time, step ``t`` covers
:math:`[t_0 + t\,dt,\ t_0 + (t+1)\,dt)` and pose ``t`` is the pose at its end.

- **Controls**: each command holds until the next one (zero-order hold: the log
  records commands, which the robot executes until told otherwise); the control of a
  step is the time average of the held command over the step.
- **Gaps**: an interval between two odometry records longer than ``gap_s`` is a
  gap. It is reported (``info["gaps"]``, the steps it touches in
  ``info["gap_steps"]``), and the command before it is held over at most
  ``max_hold_s``; past that the robot is taken to stand still, rather than
  integrating a stale command for an unknown time. On MR.CLAM 6 every gap is
  under 1.1 s, and over them the Vicon displacement agrees with the held command
  (``info["gap_check"]``, measured by :func:`bin_run`).
- **Measurements** go to the step whose end (pose time) is nearest, so the
  time between a measurement and its pose is at most ``dt / 2``. Barcodes of
  robots and barcodes not in ``Barcodes.dat`` are dropped and counted;
  measurements before pose 0's half step or after the last pose are dropped.
  Several measurements of one landmark in one step are kept (each is used).
- **Ground truth**: x, y and the unwrapped heading interpolated linearly from
  the Vicon log at each pose time; gaps in the Vicon log are reported.
- ``start_pose`` is the Vicon pose at :math:`t_0` (the known start);
  ``dead_reckoning`` integrates the binned controls with ``VelocityMotion(dt)``.
"""
from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np

from ..data import Dataset
from ..geometry import wrap_angle
from ..models import VelocityMotion
from ..validation import positive_scalar

CITATION = (
    "K. Y. K. Leung, Y. Halpern, T. D. Barfoot and H. H. T. Liu, \"The UTIAS multi-robot "
    "cooperative localization and mapping dataset\", International Journal of Robotics "
    "Research 30(8):969-974, 2011."
)
#: Subjects 1-5 of ``Barcodes.dat`` are robots; 6-20 are landmarks.
N_ROBOTS = 5


def _open_table(folder: Path, stem: str, n_cols: int) -> np.ndarray:
    """The numeric table of ``stem.dat`` or ``stem.dat.gz`` in ``folder``: (rows, n_cols)."""
    for name in (f"{stem}.dat", f"{stem}.dat.gz"):
        path = folder / name
        if path.exists():
            break
    else:
        raise FileNotFoundError(f"{folder}: no {stem}.dat or {stem}.dat.gz (is this an MR.CLAM dataset folder?)")
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rt") as handle:
            table = np.loadtxt(handle, comments="#", ndmin=2)
    except (OSError, ValueError, EOFError) as error:
        raise ValueError(f"{path}: not a readable MR.CLAM table ({error})") from None
    if table.size == 0:
        table = table.reshape(0, n_cols)
    if table.shape[1] != n_cols:
        raise ValueError(f"{path}: expected {n_cols} columns, found {table.shape[1]}")
    return table


def read_raw(folder, robot: int) -> dict:
    """The raw tables of one robot of one MR.CLAM dataset folder, as numpy arrays.

    Keys: ``odometry`` (N, 3) time, v, omega; ``measurements`` (K, 4) time, barcode, range,
    bearing; ``groundtruth`` (G, 4) time, x, y, heading; ``landmarks`` (L, 5) subject, x, y,
    sd x, sd y; ``barcodes`` (S, 2) subject, barcode.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"folder: {folder} is not a directory")
    if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)) or not 1 <= robot <= N_ROBOTS:
        raise ValueError(f"robot: expected 1..{N_ROBOTS}, got {robot!r}")
    return {
        "odometry": _open_table(folder, f"Robot{robot}_Odometry", 3),
        "measurements": _open_table(folder, f"Robot{robot}_Measurement", 4),
        "groundtruth": _open_table(folder, f"Robot{robot}_Groundtruth", 4),
        "landmarks": _open_table(folder, "Landmark_Groundtruth", 5),
        "barcodes": _open_table(folder, "Barcodes", 2),
    }


def _sorted_unique_times(table):
    """Rows sorted by time (stable); of rows with equal times the last is kept. Returns (table, n_dropped)."""
    table = table[np.argsort(table[:, 0], kind="stable")]
    keep = np.r_[np.diff(table[:, 0]) > 0, True]
    return table[keep], int(np.sum(~keep))


def _held_average(times, values, edges, max_hold):
    """Average over each [edges[i], edges[i+1]) of the zero-order hold of ``values`` (N, C) at ``times``.

    Each value holds until the next time, but at most ``max_hold`` seconds (zero after).
    Exact: the integral of a piecewise-constant signal, through cumulative sums.
    """
    ends = np.minimum(np.r_[times[1:], np.inf], times + max_hold)
    # the signal is values[i] on [times[i], ends[i]), zero elsewhere (before times[0] too)
    def integral(at):
        i = np.searchsorted(times, at, side="right") - 1  # last record at or before `at`
        full = np.concatenate([np.zeros((1, values.shape[1])),
                               np.cumsum(values * (ends - times)[:, None], axis=0)])
        inside = np.clip(at - times[np.maximum(i, 0)], 0.0, (ends - times)[np.maximum(i, 0)])
        partial = np.where((i >= 0)[:, None], values[np.maximum(i, 0)] * inside[:, None], 0.0)
        return full[np.maximum(i, 0)] * (i >= 0)[:, None] + partial

    total = integral(edges)
    return np.diff(total, axis=0) / np.diff(edges)[:, None]


def bin_run(raw: dict, robot: int, dt: float = 0.2, gap_s: float = 0.25, max_hold_s: float = 2.0,
            n_steps: int | None = None, name: str = "") -> tuple[Dataset, dict]:
    """Bin the raw tables of one robot (from :func:`read_raw`) to steps of ``dt``: ``(Dataset, info)``.

    See the module docstring for the rules. ``n_steps`` keeps only the first steps
    (a prefix of the run). ``info`` reports what was found: ``gaps`` (G, 2) start time
    (seconds from :math:`t_0`) and length of each odometry gap, ``gap_steps`` (the steps
    they touch), ``gap_check`` (Vicon distance / held-command distance over the gaps, median),
    ``vicon_gaps`` (same for the Vicon log), counts of dropped records
    (``dropped_robot_barcodes``, ``dropped_unknown_barcodes``, ``dropped_outside_run``,
    ``duplicate_odometry_times``), ``n_obs``, ``n_steps``, ``duration_s``, ``t0``, the
    ``landmark_subjects`` (the MR.CLAM subject of each landmark index), the largest
    ``|bearing|`` and range seen, and ``repeated_in_step`` (measurements of a landmark already
    measured in the same step).
    """
    dt = positive_scalar("dt", dt)
    odometry, n_dup = _sorted_unique_times(np.asarray(raw["odometry"], float))
    groundtruth, _ = _sorted_unique_times(np.asarray(raw["groundtruth"], float))
    measurements = np.asarray(raw["measurements"], float)
    measurements = measurements[np.argsort(measurements[:, 0], kind="stable")]
    if len(odometry) < 2 or len(groundtruth) < 2:
        raise ValueError("raw: a run needs at least two odometry and two ground-truth records")
    # times from here on are seconds since the first odometry record, rounded to 0.1 ms: MR.CLAM's clock
    # ticks in ms, and Unix seconds in float64 carry ~2e-7 s of parsing noise that would otherwise move
    # a measurement half-way between two poses from one step to the other
    t_unix = odometry[0, 0]
    for table in (odometry, groundtruth, measurements):
        table[:, 0] = np.round(table[:, 0] - t_unix, 4)

    # landmark index j <-> subject 6..20 in Barcodes.dat order; robots' barcodes are not landmarks
    barcodes = np.asarray(raw["barcodes"], float).astype(int)
    subjects, codes = barcodes[:, 0], barcodes[:, 1]
    landmark_table = np.asarray(raw["landmarks"], float)
    landmark_subjects = np.array(sorted(int(s) for s in landmark_table[:, 0]))
    if len(landmark_subjects) == 0:
        raise ValueError("raw: Landmark_Groundtruth.dat lists no landmarks")
    subject_of_code = dict(zip(codes.tolist(), subjects.tolist()))
    index_of_subject = {s: j for j, s in enumerate(landmark_subjects.tolist())}
    true_landmarks = np.array([landmark_table[landmark_table[:, 0] == s, 1:3][0] for s in landmark_subjects])

    t0 = 0.0
    t_end = min(odometry[-1, 0], groundtruth[-1, 0])
    total_steps = int(np.floor((t_end - t0) / dt + 1e-9))
    if n_steps is not None:
        if n_steps > total_steps:
            raise ValueError(f"n_steps: this run has {total_steps} steps of {dt} s, asked for {n_steps}")
        total_steps = int(n_steps)
    if total_steps < 1:
        raise ValueError(f"raw: the run is shorter than one step of {dt} s")
    edges = t0 + dt * np.arange(total_steps + 1)
    pose_times = edges[1:]

    # controls: zero-order hold, averaged over each step; gaps reported, holds capped
    times, commands = odometry[:, 0], odometry[:, 1:3]
    controls = _held_average(times, commands, edges, max_hold_s)
    gaps = np.flatnonzero(np.diff(times) > gap_s)
    gaps = gaps[times[gaps] < edges[-1]]
    gap_table = np.column_stack([times[gaps] - t0, np.diff(times)[gaps]]) if len(gaps) else np.zeros((0, 2))
    gap_steps = np.unique(np.concatenate(
        [np.arange(int((times[i] - t0) // dt), min(int(np.ceil((times[i + 1] - t0) / dt)), total_steps))
         for i in gaps])).astype(int) if len(gaps) else np.zeros(0, int)

    # ground truth at the pose times, heading unwrapped before interpolating
    heading = np.unwrap(groundtruth[:, 3])
    def truth_at(at):
        return np.column_stack([np.interp(at, groundtruth[:, 0], groundtruth[:, 1]),
                                np.interp(at, groundtruth[:, 0], groundtruth[:, 2]),
                                wrap_angle(np.interp(at, groundtruth[:, 0], heading))])
    true_poses = truth_at(pose_times)
    start_pose = truth_at(np.array([t0]))[0]
    vicon_dt = np.diff(groundtruth[:, 0])
    vicon_gaps = np.flatnonzero(vicon_dt > gap_s)
    vicon_gap_table = (np.column_stack([groundtruth[vicon_gaps, 0] - t0, vicon_dt[vicon_gaps]])
                       if len(vicon_gaps) else np.zeros((0, 2)))
    # how well the held command explains the Vicon motion over each odometry gap
    ratios = []
    for i in gaps:
        held = abs(commands[i, 0]) * min(times[i + 1] - times[i], max_hold_s)
        if held > 0.01:
            a, b = truth_at(times[i:i + 2])
            ratios.append(np.hypot(*(b[:2] - a[:2])) / held)

    # measurements: landmarks only, nearest pose
    code = measurements[:, 1].astype(int)
    subject = np.array([subject_of_code.get(c, -1) for c in code.tolist()], dtype=int)
    is_robot = (subject >= 1) & (subject <= N_ROBOTS)
    landmark = np.array([index_of_subject.get(s, -1) for s in subject.tolist()], dtype=int)
    unknown = (landmark < 0) & ~is_robot
    # nearest pose; a measurement exactly half-way goes to the later pose
    step = np.floor(np.round((measurements[:, 0] - t0) / dt, 6) + 0.5).astype(np.int64) - 1
    inside = (step >= 0) & (step < total_steps)
    keep = (landmark >= 0) & inside
    order = np.flatnonzero(keep)
    order = order[np.argsort(step[order], kind="stable")]
    z = measurements[order, 2:4].copy()
    z[:, 1] = wrap_angle(z[:, 1])

    motion = VelocityMotion(dt)
    data = Dataset(
        start_pose=start_pose, controls=controls, obs_step=step[order], obs_landmark=landmark[order], obs_z=z,
        true_poses=true_poses, true_landmarks=true_landmarks,
        dead_reckoning=motion.rollout(start_pose, controls), name=name,
    )
    info = {
        "robot": int(robot),
        "dt": dt,
        "t0": float(t_unix),
        "n_steps": data.n_steps,
        "duration_s": data.n_steps * dt,
        "n_obs": data.n_obs,
        "gaps": gap_table,
        "gap_steps": gap_steps,
        "gap_check": float(np.median(ratios)) if ratios else float("nan"),
        "vicon_gaps": vicon_gap_table,
        "duplicate_odometry_times": n_dup,
        "dropped_robot_barcodes": int(np.sum(is_robot & inside)),
        "dropped_unknown_barcodes": int(np.sum(unknown & inside)),
        "dropped_outside_run": int(np.sum((landmark >= 0) & ~inside)),
        "repeated_in_step": int(np.sum(data.obs_repeat > 0)),
        "landmark_subjects": landmark_subjects,
        "max_abs_bearing": float(np.abs(z[:, 1]).max()) if len(z) else float("nan"),
        "max_range": float(z[:, 0].max()) if len(z) else float("nan"),
    }
    return data, info


def infer_dataset_number(folder) -> int | None:
    """The dataset number in a folder name such as ``MRCLAM_Dataset6`` or ``mrclam6``, else None."""
    match = re.search(r"(?i)(?:mrclam|dataset)[_\- ]*([1-9])\b", Path(folder).name)
    return int(match.group(1)) if match else None
