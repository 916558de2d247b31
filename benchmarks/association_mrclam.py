"""Issue 23's MR.CLAM targets, measured: dataset 6, robots 2 and 3, barcodes withheld.

    .venv/bin/python benchmarks/association.py --only-mrclam     # this part alone (about thirteen minutes)
    .venv/bin/python benchmarks/association_mrclam.py --grown   # the grown start without its alignments (minutes)
    .venv/bin/python benchmarks/association_mrclam.py --restarts   # several starts and what could choose among them
    .venv/bin/python benchmarks/association_mrclam.py --circuits   # the grown start on simulated circuits (2 minutes)

For each robot: EKF-SLAM and Gauss-Newton told the barcodes (the known-association references) and
with JCBB (Gauss-Newton re-associating from EKF-SLAM's JCBB run, the registry's start), and FastSLAM
2.0 (N = 100, filter seed 0) each particle associating by itself (``association="nn"``), and
Gauss-Newton re-associating from FastSLAM's associations and map instead (``initial=`` that estimate:
"GN from FastSLAM"), their ATE and
its ratio to the reference (target: within 25 %), precision, recall and the landmarks mapped against
the 15 true ones and against the 6 **clusters** they stand in: the published landmarks stand in pairs
and triples 0.18-0.25 m apart (subjects 6-8, 9-10, 11-13, 14-15, 16-18, 19-20), against a calibrated
range noise sd of 0.28-0.36 m; a mapped landmark is counted against the cluster most of its
measurements are of. The members of a cluster are told apart by bearing (sd 0.012-0.019 rad): from
the true pose and map, 92.3 % (robot 2) and 97.0 % (robot 3) of the returns are most likely of their
own landmark (printed).

The **cluster oracle**: the same estimator told each measurement's cluster (one landmark per cluster,
its members' mean): what a rule that maps each cluster as one landmark would give at best. Where it
meets the target and the association does not, the rule is what fails, not the data. (For FastSLAM it
is no bound: told the clusters it does worse than with its own association, 0.420 m on robot 2.)
Also printed: the fraction of returns from the true pose that also pass the 0.99 gate of their
landmark's nearest other landmark (how ambiguous the data are), and **the fixed-point check** ("GN from
its MAP"): Gauss-Newton re-associating by JCBB from the answer itself, the known-association MAP with
the true associations. On both robots the loop keeps it: ATE 0.113 and 0.112 m (1.00x), precision 95.8 %
and 98.6 %, 15 landmarks mapped (24 Dec 2026). So the target is not beyond the data or the
re-association's fixed point: the estimators fail to reach its basin from a filter's start, which
commits to associations while the odometry's heading is far off.

Measured (one thread; robot 2 unless said): EKF-SLAM with JCBB 0.507 m against 0.213 known (2.38x;
robot 3: 0.747 against 0.211, 3.53x); the cluster oracle 0.222 (1.04x; robot 3 0.253, 1.20x);
Gauss-Newton re-associated 0.529 against 0.112 (4.71x), its cluster oracle 0.137 (1.22x; robot 3
0.156, 1.39x). So a map of one landmark per cluster would meet the EKF's target on both robots; the
association rules tried do not build it. Tried on robot 2 (EKF-SLAM, JCBB; ATE m): the new-landmark
gate 0.9999 / 0.99999 / 0.999999 / 1 - 1e-9: 0.517 / 0.753 / 0.429 / 0.671 (the best any rule
reached: 2.0x); with the association gate 0.999 or 0.9999 and with ``drop_ambiguous`` on or off
(12 combinations): 0.43 to 1.23; ``merge_gate`` 0.9 / 0.99 / 0.999: 0.528 / 0.494 / 0.864 (the
twins that survive are confident: most of them are one member each, not a cluster split); no
tentative stage (``confirm_after=1``): 0.85; the camera's real field of view (|bearing| < 0.57
rad, not the model's 360 degrees, so that a landmark behind the robot is no miss) with
``delete_after_misses`` 5 or 10: 0.91 / 1.50; the bearing noise inflated to 0.03 / 0.05 / 0.08 rad
(a landmark as wide as its cluster): 0.75 / 0.82 / 0.44. What goes wrong, traced: the odometry's
heading is 19-28 degrees off by steps 200-300 (no landmark in view for 230 steps); the
known-association filter corrects it to 1 degree between steps 300 and 320 from the southern
clusters' returns, while the JCBB filter, its twins and its dropped ambiguous pairs, goes from 1.1 to
1.8 m of error there, does not re-find the start's landmarks at step 700 (they were deleted as
tentative, or fall outside the gate) and starts them again. FastSLAM 2.0 (N = 100) each particle
associating by itself does better on this run: ATE 0.304 m against its known 0.240 (1.27x), but it
depends on the particles' draw (filter seeds 1 / 2 / 3: 4.07x / 1.02x / 1.70x; robot 3, seed 0:
0.695 against 0.241, 2.9x). Gauss-Newton re-associating from FastSLAM's associations and map instead
of EKF-SLAM's reaches 0.180 m on robot 2 (1.60x its known 0.112; 0.152 m, 1.35x, before 24 Dec 2026),
0.609 m on robot 3 (5.4x). Growing the smoother's run instead (``--grown``, :func:`grown`: Gauss-Newton with
JCBB re-association on the first 200, 400, ... steps, each stretch started from the last one's answer, dead
reckoning and unassigned returns for the new steps): robot 2 0.172 m (1.53x), precision 63.9 %, 73 s; robot 3
1.085 m (9.7x), precision 54.6 %, 185 s: better than EKF-SLAM's start on one robot, worse on the other.

**The grown start** ("GN grown start", 24 Dec 2026; ``initial="grown"``,
:mod:`slamedu.estimators.smoothers.grown_association`): the growing above (stretches of 100 steps), and at
each re-acquisition after 40 steps without a return the poses from there on turned (within 30 degrees) and
shifted to explain the next 60 steps' returns by the map so far, those returns paired by nearest neighbour
at the aligned poses before the solve. Robot 2 0.136 m (1.21x), robot 3 0.119 m (1.06x), 3-5 minutes each:
the first rows to meet the 25 % target without barcodes; 12 and 16 landmarks mapped for 15, precision 71 % and
91 %. The settings were chosen on these two runs (the module's docstring lists the others tried, 1.06x to 16x),
so this is not a held-out measurement. ``--grown`` runs the same without the alignments (``max_turn=0``).

What could choose among starts (``--restarts``; 24 Dec 2026, robot 2 / robot 3): Gauss-Newton re-associated from
FastSLAM's answer for filter seeds 0-3 reaches 1.60x / 8.23x / 1.46x / 4.41x on robot 2 and 5.43x / 7.46x / 7.34x /
20.1x on robot 3; from the known-association MAP 1.00x on both. Its objective alone ranks the right answer *last*
on robot 2 (1239.8 against 1153.0-1459.0): extra landmarks fit the returns more closely (25-28 mapped for 15).
With each unassociated return charged half the 0.99 gate of chi-square 2 (4.61, the cost of calling it
clutter) the right answer scores lowest on both robots (robot 2: 1267.4 against 1328.0 at best, seed 0; robot 3:
1732.9 against 1773.0, seed 0) before any charge per landmark, which would only widen the gap: a score that
needs no truth ranks these starts right, so a search over starts (or over associations) has an objective.
"""
from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

import slamedu as se
from slamedu import metrics
from slamedu.association import chi2_threshold
from slamedu.estimators.smoothers.grown_association import grown_association

#: the members of each cluster (0-based landmark index, landmarks closer than 0.5 m)
CLUSTER_DISTANCE = 0.5


def clusters(landmarks) -> np.ndarray:
    """(M,) the cluster of each landmark: single linkage at :data:`CLUSTER_DISTANCE`."""
    landmarks = np.asarray(landmarks, float)
    label = np.arange(len(landmarks))
    close = np.linalg.norm(landmarks[:, None] - landmarks[None], axis=2) < CLUSTER_DISTANCE
    for _ in range(len(landmarks)):  # propagate the smallest label through the graph
        label = np.array([label[close[i]].min() for i in range(len(landmarks))])
    return np.unique(label, return_inverse=True)[1]


def ambiguity(run) -> float:
    """The fraction of returns whose innovation from the true pose against their landmark's nearest
    other landmark is inside the 0.99 gate (R only)."""
    data, sensor = run.data, run.sensor
    truth, landmarks = data.true_association, data.true_landmarks
    distance = np.linalg.norm(landmarks[:, None] - landmarks[None], axis=2)
    np.fill_diagonal(distance, np.inf)
    nearest = distance.argmin(axis=1)
    model = run.model()
    r_inv = np.linalg.inv(model.obs_noise)
    keep = truth >= 0
    poses = data.true_poses[data.obs_step[keep]]
    other = landmarks[nearest[truth[keep]]]
    y = sensor.residual(data.obs_z[keep], sensor.h(poses, other))
    d2 = np.einsum("ki,ij,kj->k", y, r_inv, y)
    return float(np.mean(d2 < chi2_threshold(0.99, 2)))


def identifiable(run) -> float:
    """The fraction of returns whose most likely landmark, from the true pose and the true map (R only), is
    their own: how far the data tell the members of a cluster apart when nothing else is uncertain."""
    data, sensor = run.data, run.sensor
    truth, landmarks = data.true_association, data.true_landmarks
    keep = truth >= 0
    poses, z = data.true_poses[data.obs_step[keep]], data.obs_z[keep]
    r_inv = np.linalg.inv(run.model().obs_noise)
    d2 = np.empty((len(z), len(landmarks)))
    for j, landmark in enumerate(landmarks):
        y = sensor.residual(z, sensor.h(poses, np.broadcast_to(landmark, (len(z), 2))))
        d2[:, j] = np.einsum("ki,ij,kj->k", y, r_inv, y)
    return float(np.mean(d2.argmin(axis=1) == truth[keep]))


def cluster_counts(est, data, cluster) -> tuple[int, int]:
    """(mapped landmarks that took a measurement, distinct clusters they cover), each mapped landmark
    counted against the cluster most of its measurements are of."""
    association, truth = np.asarray(est.info.association), data.true_association
    covered = set()
    used = np.unique(association[association >= 0])
    for j in used:
        of = truth[(association == j) & (truth >= 0)]
        if len(of):
            covered.add(int(np.bincount(cluster[of]).argmax()))
    return len(used), len(covered)


def robot_rows(robot: int) -> dict:
    """The rows of one robot (module docstring); the smoothers' not-converged warnings are kept in
    their rows (``converged``), not printed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return _robot_rows(robot)


def _robot_rows(robot: int) -> dict:
    run = se.datasets.mrclam(6, robot, identities=False)
    data, model = run.data, run.model()
    known = data.with_true_identities()
    cluster = clusters(data.true_landmarks)
    n_clusters = int(cluster.max()) + 1
    centres = np.array([data.true_landmarks[cluster == c].mean(axis=0) for c in range(n_clusters)])
    oracle = replace(known, obs_landmark=cluster[known.obs_landmark], true_landmarks=centres,
                     n_landmarks=n_clusters, true_obs_landmark=None)
    oracle_model = run.model(n_landmarks=n_clusters)
    rows = {}
    ekf_known = se.EKFSLAM(model, progress=False).run(known)
    gn_known = se.GaussNewtonSmoother(model, progress=False).run(known, initial=ekf_known)
    ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
    gn = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=ekf)
    fast_known = se.FastSLAM(model, n_particles=100, version=2, seed=0, progress=False).run(known)
    fast = se.FastSLAM(model, n_particles=100, version=2, seed=0, progress=False, association="nn").run(data)
    fast_oracle = se.FastSLAM(oracle_model, n_particles=100, version=2, seed=0, progress=False).run(oracle)
    gn_fast = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=fast)
    gn_grown = grown_association(model, data, strategy="jcbb")
    # the fixed-point check: re-associating from the answer itself (the known-association MAP, its associations
    # the true ones) - does the loop keep it, or walk away from it?
    at_map = replace(gn_known, info={**dict(gn_known.info), "association": np.asarray(known.obs_landmark)})
    gn_map = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=at_map)
    ekf_oracle = se.EKFSLAM(oracle_model, progress=False).run(oracle)
    gn_oracle = se.GaussNewtonSmoother(oracle_model, progress=False).run(oracle, initial=ekf_oracle)
    for name, est, reference, on in (("EKF-SLAM", ekf, ekf_known, data), ("Gauss-Newton", gn, gn_known, data),
                                     ("FastSLAM 2.0", fast, fast_known, data),
                                     ("GN from FastSLAM", gn_fast, gn_known, data),
                                     ("GN grown start", gn_grown, gn_known, data),
                                     ("GN from its MAP", gn_map, gn_known, data)):
        mapped, covered = cluster_counts(est, data, cluster)
        rows[name] = {"ate": metrics.ate(est, on), "known": metrics.ate(reference, known),
                      **metrics.association_scores(est, on), "mapped": mapped, "clusters_covered": covered}
    rows["EKF-SLAM"]["oracle"] = metrics.ate(ekf_oracle, oracle)
    rows["Gauss-Newton"]["oracle"] = metrics.ate(gn_oracle, oracle)
    rows["FastSLAM 2.0"]["oracle"] = metrics.ate(fast_oracle, oracle)
    for name in ("GN from FastSLAM", "GN grown start", "GN from its MAP"):
        rows[name]["oracle"] = rows["Gauss-Newton"]["oracle"]
    for name, est in (("Gauss-Newton", gn), ("GN from FastSLAM", gn_fast), ("GN grown start", gn_grown),
                      ("GN from its MAP", gn_map)):
        rows[name].update(rounds=est.info.association_rounds, converged=bool(est.info.association_converged))
    return {"rows": rows, "n_landmarks": data.n_landmarks, "n_clusters": n_clusters,
            "ambiguity": ambiguity(run), "identifiable": identifiable(run), "n_obs": data.n_obs}


def mrclam_part(robots=(2, 3)) -> dict:
    """Print the MR.CLAM rows (module docstring); the results by robot."""
    print("\nMR.CLAM 6 without barcodes (identities=False): JCBB against the known-association run, and the "
          "cluster oracle")
    print("  robot  estimator         ATE (m)  known   ratio  target  | cluster oracle  ratio  | precision  recall  "
          "mapped/15  clusters covered/6")
    results = {}
    for robot in robots:
        result = results[robot] = robot_rows(robot)
        for name, row in result["rows"].items():  # (GN from FastSLAM: against Gauss-Newton's known run)
            ratio, oracle_ratio = row["ate"] / row["known"], row["oracle"] / row["known"]
            print(f"  {robot:5d}  {name:16s}  {row['ate']:7.3f}  {row['known']:5.3f}  {ratio:6.2f}  "
                  f"{'met' if ratio <= 1.25 else 'NOT met':7s} | {row['oracle']:14.3f}  {oracle_ratio:5.2f}  | "
                  f"{100 * row['precision']:8.1f}%  {100 * row['recall']:5.1f}%  {row['mapped']:6d}/{result['n_landmarks']}"
                  f"  {row['clusters_covered']:9d}/{result['n_clusters']}"
                  + (f"  ({row['rounds']} rounds, {'converged' if row['converged'] else 'NOT converged'})"
                     if "rounds" in row else ""))
        print(f"         {result['n_obs']} returns; {100 * result['ambiguity']:.0f} % of them, from the true pose, "
              f"also inside the 0.99 gate of their landmark's nearest other landmark; {100 * result['identifiable']:.1f} % "
              "most likely of their own landmark from the true pose and map")
    return results


def grown(robot: int = 2, max_turn: float = 0.0) -> dict:
    """The grown start (:func:`~slamedu.estimators.smoothers.grown_association.grown_association`) with the
    alignments' turns limited to ``max_turn`` degrees (0: none, only the growing): its ATE, precision and
    recall, and the seconds it took."""
    import time

    run = se.datasets.mrclam(6, robot, identities=False)
    data, model = run.data, run.model()
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        estimate = grown_association(model, data, strategy="jcbb", max_turn=max_turn)
    return {"ate": metrics.ate(estimate, data), **metrics.association_scores(estimate, data),
            "seconds": time.perf_counter() - start}


def restarts(robot: int = 2, seeds=(0, 1, 2, 3)) -> list[dict]:
    """Gauss-Newton re-associating by JCBB from FastSLAM 2.0's answer (N = 100, each particle associating by
    itself) for each filter seed, and from the known-association MAP (the fixed-point check), with what a
    choice among them could read without the truth: the objective over the associated returns, the returns
    left unassociated and the landmarks mapped. The ATE and precision beside them, for the reader."""
    run = se.datasets.mrclam(6, robot, identities=False)
    data, model = run.data, run.model()
    known = data.with_true_identities()
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        gn_known = se.GaussNewtonSmoother(model, progress=False).run(known)
        at_map = replace(gn_known, info={**dict(gn_known.info), "association": np.asarray(known.obs_landmark)})
        starts = [(f"FastSLAM seed {seed}", se.FastSLAM(model, n_particles=100, version=2, seed=seed, progress=False,
                                                        association="nn").run(data)) for seed in seeds]
        for name, start in [*starts, ("its MAP", at_map)]:
            est = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=start)
            association = np.asarray(est.info.association)
            rows.append({"start": name, "objective": float(est.info.objective),
                         "unassociated": int(np.sum(association < 0)),
                         "mapped": int(len(np.unique(association[association >= 0]))),
                         "ate": metrics.ate(est, data), "known": metrics.ate(gn_known, known),
                         **metrics.association_scores(est, data)})
    return rows


def circuits(seeds=(0, 1, 2, 3)) -> list[dict]:
    """The grown start where there is no gap to align: issue 23's 1000-step circuits (50 landmarks, p_D 0.9,
    0.5 clutter returns a step), Gauss-Newton with JCBB re-association from EKF-SLAM's answer and from the grown
    start, each ATE over the known-association Gauss-Newton's."""
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for seed in seeds:
            scenario = se.scenarios.circuit(1000, 50, seed=seed)
            data = se.simulate(scenario, seed=seed, identities=False, detection_probability=0.9, clutter_rate=0.5)
            model, known = scenario.model(), data.with_true_identities()
            reference = metrics.ate(se.GaussNewtonSmoother(model, progress=False).run(
                known, initial=se.EKFSLAM(model, progress=False).run(known)), known)
            ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
            from_ekf = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=ekf)
            grown_start = grown_association(model, data, strategy="jcbb")
            rows.append({"seed": seed, "from_ekf": metrics.ate(from_ekf, data) / reference,
                         "grown": metrics.ate(grown_start, data) / reference})
    return rows


if __name__ == "__main__":
    import os
    import sys
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    if "--grown" in sys.argv:
        for robot in (2, 3):
            row = grown(robot)
            print(f"robot {robot}, grown start without its alignments: ATE {row['ate']:.3f} m, precision {100 * row['precision']:.1f} %, "
                  f"recall {100 * row['recall']:.1f} % ({row['seconds']:.0f} s)", flush=True)
    elif "--circuits" in sys.argv:
        for row in circuits():
            print(f"1000-step circuit, seed {row['seed']}: Gauss-Newton (JCBB) from EKF-SLAM {row['from_ekf']:.3f}x, "
                  f"from the grown start {row['grown']:.3f}x its known-association ATE", flush=True)
    elif "--restarts" in sys.argv:
        for robot in (2, 3):
            for row in restarts(robot):
                print(f"robot {robot}, GN (JCBB) from {row['start']:15s}: objective {row['objective']:10.1f}, "
                      f"{row['unassociated']:4d} returns unassociated, {row['mapped']:3d} landmarks | ATE "
                      f"{row['ate']:.3f} m ({row['ate'] / row['known']:.2f}x), precision {100 * row['precision']:.1f} %",
                      flush=True)
    else:
        mrclam_part()
