r"""A start for the re-associating smoothers that no filter committed: the run grown stretch by stretch,
each re-acquisition aligned before its returns are associated.

The re-associating smoothers (:mod:`~slamedu.estimators.smoothers.reassociation`) repair a filter's
associations where the smoothed estimate puts a wrong pairing outside its gate. They cannot repair a
start that is wrong everywhere at once: on MR.CLAM 6 without barcodes, robot 2 drives 230 steps
without a landmark and its heading is 24-28 degrees off when it sees one again, two to three of the
filter's standard deviations (12.7 degrees there); EKF-SLAM commits there, pairs few of the returns and
starts the landmarks again, and the smoother from its answer keeps a map with a second copy of the
world (4.7x the known-association ATE; robot 3: 8.4x).

:func:`grown_association` lets the smoother build its own start, as a person would, by looking
before committing:

1. **the first stretch** (``stretch`` steps) is solved by Gauss-Newton with re-association (``strategy``)
   from EKF-SLAM's answer on it (short enough that the filter's heading has not drifted);
2. **the next stretch**: its poses dead-reckoned from the last solved pose. At a **re-acquisition** (a
   step with returns after at least ``gap`` steps without one) the poses from there on get the rigid
   correction (a turn :math:`\delta\theta` about the re-acquisition pose :math:`s_p`, then a shift
   :math:`\tau`) that best explains the returns of its first ``window`` steps by the map so far,

   .. math:: \min_{\delta\theta, \tau} \sum_k \min\Big(\tfrac12 \min_j d^2_{kj},\; c\Big), \qquad
       d^2_{kj} = y_{kj}^\top R^{-1} y_{kj}, \quad y_{kj} = z_k - h(T_{\delta\theta,\tau}(s_{t_k}), m_j),

   each return charged at most :math:`c = \tfrac12 \chi^2_2(\alpha)` (what calling it clutter costs; the
   sum is a truncated quadratic, so a return the map cannot explain pulls no harder than that). The
   turns are searched on a 1-degree grid in :math:`\pm` ``max_turn``; for each turn the shifts are voted
   for (each return's landmark point :math:`h^{-1}(s_t, z_k)` against each mapped landmark, in 0.15 m
   cells, the ``candidates`` fullest cells scored); the correction is kept only where it lowers the
   cost by more than :math:`\tfrac12 \chi^2_3(\alpha)` (the likelihood-ratio test of its three
   parameters: a few returns are explained by some turn and shift whether it is the right one or not);
3. **associate** the returns from an aligned re-acquisition on at those poses by nearest neighbour against the map
   (:math:`d^2 < \chi^2_2(\alpha)`, with R alone: the poses were just aligned, their covariance is not
   known yet), a pairing kept only when the runner-up is at least :data:`MARGIN` behind (:math:`e` times
   less likely); the rest, and the returns of a stretch without an alignment (its poses dead-reckoned, no
   jump to hold), are left to the solve's re-association, whose gates take the dead reckoning's
   uncertainty, and which starts landmarks from them;
4. **solve** the run so far by Gauss-Newton with re-association from there, and go on at 2.

The stretches end every ``stretch`` steps and ``window`` steps after each re-acquisition (so that an
alignment has its window's returns, and the solve after it holds them). Without step 3 the solve would
undo the alignment: the new poses, tied to the old ones by their odometry alone, would fall back to dead
reckoning.

Measured on MR.CLAM 6 without barcodes (``.venv/bin/python benchmarks/association.py --only-mrclam``,
24 Dec 2026): Gauss-Newton from this start, robot 2 / 3, ATE 0.136 / 0.119 m against 0.112 / 0.112 known
(1.21x / 1.06x: issue 23's 25 %), where from EKF-SLAM's answer 4.71x / 8.39x and from FastSLAM 2.0's
1.60x / 5.43x; 3-5 minutes a robot. What remains is inside the clusters (members 0.2-0.3 m apart, the
range's sd 0.28-0.36 m): robot 2 maps 12 landmarks for 15 (cluster members merged) and 71 % of the returns
it pairs go to their own landmark; robot 3 maps 16, 91 %.

**These settings were chosen on these two runs**, the only recorded ones bundled, so the numbers above
are not a held-out measurement. Tried (robot 2 / robot 3, ATE over the known-association one): stretches
of 200 steps with the returns of every new stretch paired by nearest neighbour at the dead-reckoned
poses, turns within 45 degrees: 1.61x / 1.51x (robot 2 turns by +44 degrees at step 1765, where the
30-degree search takes -25); the same within 30 degrees: 1.15x / 1.56x; within 60 degrees: robot 3 11x
(below); the pairing only after an aligned re-acquisition, stretches of 200: robot 2 3.0x; of 100 (the
defaults): 1.21x / 1.06x. Paired by EKF-SLAM's own pairings translated into the map (stretches of 200):
2.9x / 16x.

**Where it fails**: an alignment needs mapped landmarks in view at the re-acquisition. Where the robot
comes back to landmarks it has not mapped, a turn and a shift may match them to mapped ones that look
alike (MR.CLAM's landmarks stand in pairs and triples): searching within 60 degrees, robot 3 turns by 60
degrees at step 528, where it first sees the northern clusters, onto the southern ones, and ends at
1.258 m. The likelihood-ratio test cannot see this (the false match explains as many returns as a true
one); the search's width is what keeps it out. And between re-acquisitions the growing itself is weaker
than a filter's step-by-step tracking: on issue 23's 1000-step circuits
(``benchmarks/association_mrclam.py --circuits``; 50 landmarks, p_D 0.9, 0.5 clutter returns a step, no
gap), Gauss-Newton from this start is within 3 % of its known-association ATE on seeds 0, 2 and 3 and
10.7x on seed 1 (a loop closure at steps 400-500 met with 100 dead-reckoned steps: the re-association's
gates, that wide, take wrong pairings), where from EKF-SLAM's answer it is within 5 % on all four. Tried
against it: the new steps of a stretch without a re-acquisition localised against the map by an EKF on the
pose alone (the map held, each step's returns paired by JCBB against it) before the solve: the four
circuits then within 3.5 % (seed 1: 1.01x), MR.CLAM robot 2 1.15x, robot 3 6.9x. So EKF-SLAM's answer stays
the smoothers' default start; this one is for runs with long stretches blind. On the circuit of the tests
(400 steps, no return for 80 steps while the steering is misreported, the heading 18 degrees off at
re-acquisition) Gauss-Newton from this start reaches its known-association ATE (1.01x), from EKF-SLAM's
answer 4.5 times it.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from tqdm import tqdm

from ...association import chi2_threshold
from ...association import checked_options
from ...data import Dataset, Estimate
from ...validation import positive_int

#: A pairing by nearest neighbour is kept when the runner-up's :math:`d^2` is at least this much larger
#: (the best then at least :math:`e^{\text{MARGIN}/2} = e` times as likely).
MARGIN = 2.0

#: The shift votes' cell (m) and the largest shift voted for (m).
CELL, MAX_SHIFT = 0.15, 3.0


def reacquisitions(data: Dataset, gap: int) -> np.ndarray:
    """The steps with returns that follow at least ``gap`` steps without any (the first step with
    returns is not one: there is no map to align it to)."""
    steps = np.unique(data.obs_step)
    return steps[1:][np.diff(steps) >= positive_int("gap", gap)].astype(int)


def rigid(poses, pivot, turn: float, shift) -> np.ndarray:
    """``poses`` (n, 3) turned by ``turn`` about ``pivot``'s position, then shifted by ``shift`` (2,)."""
    poses = np.asarray(poses, dtype=float)
    c, s = np.cos(turn), np.sin(turn)
    rel = poses[:, :2] - np.asarray(pivot, dtype=float)[:2]
    xy = np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]]) + pivot[:2] + shift
    return np.column_stack([xy, poses[:, 2] + turn])


def distances(sensor, obs_noise, poses, z, landmarks) -> np.ndarray:
    """(K, N) :math:`d^2_{kj}` of each return ``z`` (K, 2), taken from ``poses`` (K, 3), against each
    landmark (N, 2), with the measurement noise R alone."""
    r_inv = np.linalg.inv(obs_noise)
    out = np.empty((len(z), len(landmarks)))
    for j, landmark in enumerate(np.asarray(landmarks, dtype=float)):
        y = sensor.residual(z, sensor.h(poses, np.broadcast_to(landmark, (len(z), 2))))
        out[:, j] = np.einsum("ki,ij,kj->k", y, r_inv, y)
    return out


def truncated_cost(sensor, obs_noise, poses, z, landmarks, charge: float) -> float:
    """The module docstring's cost: each return's :math:`\\tfrac12 \\min_j d^2_{kj}`, at most ``charge``."""
    if len(landmarks) == 0 or len(z) == 0:
        return charge * len(z)
    return float(np.minimum(0.5 * distances(sensor, obs_noise, poses, z, landmarks).min(axis=1), charge).sum())


def align(sensor, obs_noise, poses, z, landmarks, charge: float, test: float, max_turn: float = 30.0,
          candidates: int = 5) -> tuple[float, np.ndarray, float, float]:
    """``(turn, shift, cost, cost_before)``: the rigid correction of ``poses`` (K, 3; the pose each
    return ``z`` (K, 2) was taken from, the first the pivot) that best explains the returns by
    ``landmarks``, by the search of the module docstring (``max_turn`` in degrees). ``(0, 0, c, c)``
    when nothing lowers the cost by more than ``test`` (the likelihood-ratio test's threshold)."""
    poses, z, landmarks = np.asarray(poses, float), np.asarray(z, float), np.asarray(landmarks, float)
    before = truncated_cost(sensor, obs_noise, poses, z, landmarks, charge)
    best = (0.0, np.zeros(2), before)
    if len(z) == 0 or len(landmarks) == 0:
        return (*best, before)
    pivot = poses[0]
    for turn in np.radians(np.arange(-max_turn, max_turn + 0.5, 1.0)):
        turned = rigid(poses, pivot, turn, np.zeros(2))
        votes = (landmarks[None] - sensor.inverse(turned, z)[:, None]).reshape(-1, 2)
        votes = votes[np.linalg.norm(votes, axis=1) < MAX_SHIFT]
        if len(votes) == 0:
            continue
        cells = np.round(votes / CELL).astype(int)
        unique, counts = np.unique(cells, axis=0, return_counts=True)
        for cell in unique[np.argsort(-counts, kind="stable")[:candidates]]:
            shift = votes[np.all(cells == cell, axis=1)].mean(axis=0)
            cost = truncated_cost(sensor, obs_noise, rigid(turned, pivot, 0.0, shift), z, landmarks, charge)
            if cost < best[2]:
                best = (float(turn), shift, cost)
    if before - best[2] <= test:
        return 0.0, np.zeros(2), before, before
    return (*best, before)


def nearest(sensor, obs_noise, poses, z, landmarks, gate: float) -> np.ndarray:
    """(K,) each return's landmark by nearest neighbour with R alone (module docstring, step 3), -1: none."""
    out = np.full(len(z), -1)
    if len(landmarks) == 0 or len(z) == 0:
        return out
    d2 = distances(sensor, obs_noise, poses, z, landmarks)
    order = np.sort(d2, axis=1)
    runner_up = order[:, 1] if len(landmarks) > 1 else np.full(len(z), np.inf)
    keep = (order[:, 0] < chi2_threshold(gate, 2)) & (runner_up >= order[:, 0] + MARGIN)
    out[keep] = d2.argmin(axis=1)[keep]
    return out


def boundaries(data: Dataset, stretch: int, gap: int, window: int) -> list[int]:
    """Where the stretches end (module docstring): every ``stretch`` steps and ``window`` steps after each
    re-acquisition, the run's end last."""
    again = reacquisitions(data, gap)
    ends = {*range(stretch, data.n_steps, stretch), data.n_steps, *np.minimum(again + window, data.n_steps).tolist()}
    return sorted(int(end) for end in ends if end not in set(again.tolist()))


def grown_association(model, data: Dataset, strategy: str = "jcbb", gate: float = 0.99, landmark_life=None,
                      stretch: int = 100, gap: int = 40, window: int = 60, max_turn: float = 30.0,
                      max_association_rounds: int = 10, progress: bool = False) -> Estimate:
    """The start of the module docstring: Gauss-Newton's estimate of ``data`` (identities withheld), with
    its ``info`` (``association``, the re-association's record of the last stretch) and
    ``info.alignments``: ``(step, turn in degrees, shift (2,), cost, cost_before)`` for each re-acquisition.
    ``strategy``, ``gate``, ``landmark_life``: the re-association's (EKF-SLAM's on the first stretch)."""
    from .gauss_newton import GaussNewtonSmoother

    strategy, gate, landmark_life, _ = checked_options(strategy, gate, landmark_life)
    if strategy == "known":
        raise ValueError("strategy: the grown start is for unknown association; give 'nn' or 'jcbb'")
    for name, value in (("stretch", stretch), ("window", window), ("max_association_rounds", max_association_rounds)):
        positive_int(name, value)
    if not np.isfinite(max_turn) or not 0 <= max_turn <= 180:
        raise ValueError(f"max_turn: expected degrees in [0, 180], got {max_turn!r}")
    sensor, r = model.sensor, model.obs_noise
    charge, test = 0.5 * chi2_threshold(gate, 2), 0.5 * chi2_threshold(gate, 3)
    again = set(reacquisitions(data, gap).tolist())
    smoother = GaussNewtonSmoother(model, progress=False, association=strategy, association_gate=gate,
                                   landmark_life=landmark_life, max_association_rounds=max_association_rounds)
    estimate, alignments = None, []
    for end in tqdm(boundaries(data, stretch, gap, window), desc="grown start", unit="stretch", disable=not progress,
                    leave=False):
        part, initial = data.truncate(end), None
        if estimate is not None:
            done = estimate.n_steps
            poses = list(estimate.poses)
            for t in range(done, end):
                poses.append(model.motion.f(poses[-1], part.controls[t]))
            poses = np.asarray(poses)
            landmarks = np.asarray(estimate.landmarks, dtype=float).reshape(-1, 2)
            offsets = part.obs_offsets
            aligned = []
            for step in sorted(s for s in again if done <= s < end):
                lo, hi = offsets[step], offsets[min(step + window, end)]
                turn, shift, cost, before = align(sensor, r, poses[part.obs_step[lo:hi]], part.obs_z[lo:hi], landmarks,
                                                  charge, test, max_turn)
                # (the first return's pose is the pivot: the re-acquisition's)
                poses[step:] = rigid(poses[step:], poses[step], turn, shift)
                alignments.append((step, float(np.degrees(turn)), shift, cost, before))
                if turn != 0 or np.any(shift != 0):
                    aligned.append(step)
            association = np.full(part.n_obs, -1)
            association[:len(estimate.info.association)] = estimate.info.association
            if aligned:  # hold the alignment: pair the returns from the first aligned step on (step 3)
                lo = offsets[aligned[0]]
                association[lo:] = nearest(sensor, r, poses[part.obs_step[lo:]], part.obs_z[lo:], landmarks, gate)
            initial = Estimate(poses=poses, pose_covs=np.broadcast_to(np.eye(3), (end, 3, 3)).copy(),
                               landmarks=landmarks, landmark_covs=np.broadcast_to(np.eye(2), (len(landmarks), 2, 2)).copy(),
                               method="grown start", kind="smoother", info={"association": association})
        estimate = smoother.run(part, initial=initial)
    return replace(estimate, method=f"{estimate.method}, grown start", info=replace(estimate.info, alignments=alignments))
