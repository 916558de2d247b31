"""Who is who, measured: JCBB's cost on one step, and the EKF with unknown association on a
cluttered circuit (issue 23's targets).

    .venv/bin/python benchmarks/association.py            # every part (several minutes, one core)
    .venv/bin/python benchmarks/association.py --quick    # a 300-step circuit instead of 1000 steps
    .venv/bin/python benchmarks/association.py --only-fastslam   # FastSLAM's part only (about a minute)
    .venv/bin/python benchmarks/association.py --only-mrclam     # MR.CLAM 6, robots 2 and 3 (about thirteen minutes)
    .venv/bin/python benchmarks/association.py --only-fixed-lag  # the fixed-lag smoother's rows (circuit, MR.CLAM)

**One step, 10 measurements, 100 mapped landmarks.** A circuit with 100 landmarks
(``se.scenarios.circuit(400, 125, landmarks_in_view=10)``: 125 landmarks along the route, 101 of which the
sensor ever sees; the map is the first 100 seen) is filtered with known association until all 100
are in the EKF's joint state; at each later step the filter's
state after step t - 1 is predicted to step t and step t's measurements (pD = 0.9, 0.5 clutter per
step, identities withheld) are associated against all 100 landmarks: the individual distances of
every pairing (:class:`slamedu.association.StepProblem`, 10 x 100), then JCBB. The script prints the
time of the steps with exactly 10 measurements (median and worst of 20 repeats each, the best
repeat of each step) and the branch-and-bound nodes visited, against the :math:`11^{10}` hypotheses
of the full tree, and the number of measurements in a step against the nodes (linear, not
exponential, on these worlds).

**The 1000-step circuit, 50 landmarks, pD = 0.9, 0.5 clutter per step** (the same draws without
identities): EKF-SLAM with JCBB and with nearest neighbour against the same filter told the true
association (on the same measurements, the clutter dropped): association precision and recall
(:func:`slamedu.metrics.association_scores`), mapped, spurious and missed landmarks, ATE, and the
ratio of the ATE to the known-association filter's; each also with ``drop_ambiguous=False`` (the
pairings whose landmark has a second return in its gate kept). ``--other-draws N`` repeats the
circuit for seeds 1..N, one line each: the targets are stated for seed 0, the other draws show how
far they hold.

**FastSLAM on the same circuit** (the target: FastSLAM 2.0, the registry's default, N = 100;
beside it FastSLAM 1.0 with N = 100), each particle associating by maximum likelihood in its own
map (``association="nn"``, :mod:`slamedu.estimators.filters.fastslam_association`), against the
same filter with the true association: precision, recall, mapped/spurious/missed, ATE and its
ratio (target: within 25 %); then FastSLAM 2.0 with the filter's seeds 1..3 on the same data (its
particles' draws: how far the target holds). ``--fastslam-steps`` shortens its circuit (the
1000-step part takes about four minutes on one core). The circuit closes a loop every 64 steps;
what decides the result is whether the particles close it (the module's "Loop closures").

**Gauss-Newton with re-association** on the same circuits: started from EKF-SLAM's JCBB associations
and map, re-associated at its own estimate and re-solved until the associations stop changing
(:mod:`slamedu.estimators.smoothers.reassociation`), against Gauss-Newton told the true association
(started from the known-association EKF) and against the filter it started from: precision, recall,
spurious landmarks, ATE, the rounds and the measurements each round changed; the same for the
structured variational smoother.

**MR.CLAM 6, robots 2 and 3, barcodes withheld** (``benchmarks/association_mrclam.py``): EKF-SLAM with JCBB
and Gauss-Newton re-associating from it, from FastSLAM 2.0's answer and from its own grown start
(``initial="grown"``), against the same estimators told the barcodes (target: within 25 %), the landmarks mapped against the 15 true ones and the 6 clusters they stand in, and the cluster
oracle (the estimators told each return's cluster).

**The fixed-lag smoother** (``benchmarks/association_fixed_lag.py``): re-associating inside its window,
with JCBB and nearest neighbour against the same smoother told the true association, on the same
circuit and on MR.CLAM 6 robots 2 and 3 without barcodes.

One BLAS thread (set before numpy loads), one process.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

if __name__ == "__main__":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = "1"

import numpy as np  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu import metrics  # noqa: E402
from slamedu.association import StepProblem, jcbb  # noqa: E402
from slamedu.estimators.filters.ekf_updates import predict_covariance  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from association_fixed_lag import fixed_lag_part  # noqa: E402
from association_mrclam import mrclam_part  # noqa: E402

COMMAND = "python benchmarks/association.py"


def jcbb_step_timing(n_landmarks: int = 100, n_measurements: int = 10, repeats: int = 20) -> dict:
    """JCBB against the whole map on every step (after the map is complete) with ``n_measurements``
    measurements; see the module docstring."""
    # 125 landmarks scattered along the route, of which the sensor (forward, 120 degrees) sees 101: the
    # map is the first 100 seen (a measurement of the last one is, to it, a landmark not yet mapped)
    scenario = se.scenarios.circuit(400, 125, seed=0, landmarks_in_view=10)
    data = se.simulate(scenario, seed=0, identities=False, detection_probability=0.9, clutter_rate=0.5)
    model = scenario.model()
    known = data.with_true_identities()
    first_seen = np.full(scenario.n_landmarks, data.n_steps)
    np.minimum.at(first_seen, known.obs_landmark, known.obs_step)
    mapped = np.sort(np.argsort(first_seen, kind="stable")[:n_landmarks])
    complete = int(first_seen[mapped].max()) + 1  # every step from here on sees the whole map in the state
    rows = np.concatenate([np.arange(3), (3 + 2 * mapped[:, None] + np.arange(2)).ravel()])
    est = se.EKFSLAM(model, progress=False, record_map_at=list(range(complete, data.n_steps - 1))).run(known)
    steps, times, nodes, pairings, by_k = [], [], [], [], {}
    for t in range(complete + 1, data.n_steps):
        z = data.obs_z[data.obs_offsets[t]: data.obs_offsets[t + 1]]
        if len(z) == 0:
            continue
        pose, cov = est.poses[t - 1], np.asfortranarray(est.info.state_cov_at[t - 1][np.ix_(rows, rows)])
        landmarks = est.info.map_at[t - 1][mapped]
        jacobian = model.motion.jacobian_state(pose, data.controls[t])
        pose = model.motion.f(pose, data.controls[t])
        predict_covariance(cov, jacobian, model.motion_noise)
        best = np.inf
        for _ in range(repeats if len(z) == n_measurements else 1):
            tick = time.perf_counter()
            problem = StepProblem.linearise(model.sensor, pose, landmarks, cov, z, model.obs_noise)
            _, stats = jcbb(problem)
            best = min(best, time.perf_counter() - tick)
        by_k.setdefault(len(z), []).append(stats["nodes"])
        if len(z) == n_measurements:
            steps.append(t)
            times.append(best)
            nodes.append(stats["nodes"])
            pairings.append(stats["pairings"])
    return {"steps": steps, "times_s": np.array(times), "nodes": np.array(nodes), "pairings": np.array(pairings),
            "nodes_by_k": {k: (len(v), float(np.mean(v)), int(np.max(v))) for k, v in sorted(by_k.items())},
            "n_landmarks": n_landmarks, "n_measurements": n_measurements}


def circuit_association(n_steps: int = 1000, n_landmarks: int = 50, detection_probability: float = 0.9,
                        clutter_rate: float = 0.5, seed: int = 0) -> list[dict]:
    """EKF-SLAM known / JCBB / nearest neighbour on one cluttered circuit; one row each."""
    scenario = se.scenarios.circuit(n_steps, n_landmarks, seed=seed)
    data = se.simulate(scenario, seed=seed, identities=False, detection_probability=detection_probability,
                       clutter_rate=clutter_rate)
    known = data.with_true_identities()
    model = scenario.model()
    rows = []
    reference = se.EKFSLAM(model, progress=False).run(known)
    ate_known = metrics.ate(reference, known)
    rows.append({"association": "known", "ate": ate_known, "runtime_s": reference.runtime_s,
                 **metrics.association_scores(reference, known), "n_obs": known.n_obs})
    for strategy, drop in (("jcbb", True), ("nn", True), ("jcbb", False), ("nn", False)):
        est = se.EKFSLAM(model, progress=False, association=strategy, drop_ambiguous=drop).run(data)
        label = strategy if drop else f"{strategy}, ambiguous kept"
        row = {"association": label, "ate": metrics.ate(est, data), "runtime_s": est.runtime_s,
               **metrics.association_scores(est, data), "n_obs": data.n_obs}
        if est.info.jcbb_nodes is not None:
            row["max_nodes"] = int(est.info.jcbb_nodes.max())
        rows.append(row)
    for row in rows:
        row["ate_ratio"] = row["ate"] / ate_known
    return rows, data


def circuit_fastslam(n_steps: int = 1000, n_particles: int = 100, version: int = 2, seed: int = 0,
                     filter_seed: int = 0) -> list[dict]:
    """FastSLAM known / per-particle maximum likelihood on the cluttered circuit of
    :func:`circuit_association` (world and draws ``seed``, the filter's own ``filter_seed``); one row each."""
    scenario = se.scenarios.circuit(n_steps, 50, seed=seed)
    data = se.simulate(scenario, seed=seed, identities=False, detection_probability=0.9, clutter_rate=0.5)
    known, model = data.with_true_identities(), scenario.model()
    rows = []
    for association, d in (("known", known), ("nn", data)):
        est = se.FastSLAM(model, n_particles=n_particles, version=version, seed=filter_seed, progress=False,
                          association=association).run(d)
        rows.append({"association": association if association == "known" else "ml per particle",
                     "ate": metrics.ate(est, d), "runtime_s": est.runtime_s, **metrics.association_scores(est, d)})
    for row in rows:
        row["ate_ratio"] = row["ate"] / rows[0]["ate"]
    return rows


def smoother_reassociation(n_steps: int = 1000, n_landmarks: int = 50, detection_probability: float = 0.9,
                           clutter_rate: float = 0.5, seed: int = 0) -> dict:
    """Gauss-Newton re-associating from EKF-SLAM (JCBB) against Gauss-Newton with known association and
    against that filter, on one cluttered circuit; a dict of rows by name."""
    scenario = se.scenarios.circuit(n_steps, n_landmarks, seed=seed)
    data = se.simulate(scenario, seed=seed, identities=False, detection_probability=detection_probability,
                       clutter_rate=clutter_rate)
    known, model = data.with_true_identities(), scenario.model()
    ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
    reference = se.GaussNewtonSmoother(model, progress=False).run(
        known, initial=se.EKFSLAM(model, progress=False).run(known))
    smoothed = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=ekf)
    vi_known = se.VariationalSmoother(model, family="structured", progress=False).run(known, initial=reference)
    vi = se.VariationalSmoother(model, family="structured", progress=False, association="jcbb").run(data, initial=ekf)
    rows = {}
    for name, est, on in (("EKF-SLAM, jcbb", ekf, data), ("Gauss-Newton, known", reference, known),
                          ("Gauss-Newton, re-associated", smoothed, data), ("structured VI, known", vi_known, known),
                          ("structured VI, re-associated", vi, data)):
        rows[name] = {"ate": metrics.ate(est, on), "runtime_s": est.runtime_s, **metrics.association_scores(est, on)}
    for name, est in (("Gauss-Newton, re-associated", smoothed), ("structured VI, re-associated", vi)):
        rows[name].update(rounds=est.info.association_rounds, changes=est.info.association_changes.tolist(),
                          converged=est.info.association_converged, merged=est.info.n_merged_landmarks)
    return rows


def _smoother_line(rows, smoother: str = "Gauss-Newton") -> str:
    re, kn, ekf = rows[f"{smoother}, re-associated"], rows[f"{smoother}, known"], rows["EKF-SLAM, jcbb"]
    return (f"{100 * ekf['precision']:7.2f}%  {ekf['ate']:6.3f}  |  {100 * re['precision']:7.2f}%  "
            f"{100 * re['recall']:6.2f}%  {re['n_spurious']:3d}  {re['ate']:6.3f}  {kn['ate']:6.3f}  "
            f"{re['ate'] / kn['ate']:6.3f}  {str(re['changes']):22s} {'yes' if re['converged'] else 'NO'}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a 300-step circuit instead of 1000 steps")
    parser.add_argument("--other-draws", type=int, default=4,
                        help="also run the circuit with seeds 1..N (landmarks and noise), one line each (default 4)")
    parser.add_argument("--fastslam-steps", type=int, default=None,
                        help="FastSLAM's circuit length (default: the EKF's, 1000 or 300 with --quick)")
    parser.add_argument("--only-fastslam", action="store_true", help="only the FastSLAM part")
    parser.add_argument("--only-mrclam", action="store_true", help="only the MR.CLAM part")
    parser.add_argument("--only-fixed-lag", action="store_true", help="only the fixed-lag smoother's part")
    args = parser.parse_args(argv)
    command = COMMAND + (" --quick" if args.quick else "") + \
        (f" --other-draws {args.other_draws}" if args.other_draws != 4 else "") + \
        (f" --fastslam-steps {args.fastslam_steps}" if args.fastslam_steps else "") + \
        (" --only-fastslam" if args.only_fastslam else "") + (" --only-mrclam" if args.only_mrclam else "") + \
        (" --only-fixed-lag" if args.only_fixed_lag else "")

    print(f"$ {command}\n")
    n_steps = 300 if args.quick else 1000
    if args.only_fastslam:
        fastslam_part(args.fastslam_steps or n_steps)
        return
    if args.only_mrclam:
        mrclam_part()
        return
    if args.only_fixed_lag:
        fixed_lag_lines(fixed_lag_part(n_steps), n_steps, command)
        return
    step = jcbb_step_timing()
    print(f"JCBB on one step: 10 measurements against {step['n_landmarks']} mapped landmarks (EKF joint state, "
          "1 thread)")
    times_ms = 1e3 * step["times_s"]
    print(f"  steps with 10 measurements: {len(step['steps'])}; time per step (individual distances of the "
          f"10 x {step['n_landmarks']} pairings + JCBB): median {np.median(times_ms):.2f} ms, worst {times_ms.max():.2f} ms "
          f"(target < 5 ms)")
    print(f"  branch-and-bound nodes visited: median {np.median(step['nodes']):.0f}, worst {step['nodes'].max()} "
          f"(the full tree: 11^10 = {11 ** 10:.2e} leaves); pairings found: median {np.median(step['pairings']):.0f}")
    print("  nodes against the measurements in a step (every step after the map is complete):")
    print("    k  steps  mean nodes  worst")
    for k, (count, mean, worst) in step["nodes_by_k"].items():
        print(f"   {k:2d}  {count:5d}  {mean:10.1f}  {worst:5d}")

    print(f"\nEKF-SLAM on the {n_steps}-step circuit, 50 landmarks, detection probability 0.9, "
          "0.5 clutter per step (seed 0)")
    rows, data = circuit_association(n_steps=n_steps)
    print(f"  {data.n_obs} measurements, {int(np.sum(data.true_association < 0))} of them clutter; "
          f"{int(data.landmark_observed.sum())} landmarks seen")
    print("  association             precision  recall  mapped  spurious  missed   ATE (m)  ATE / known  run (s)")
    for row in rows:
        print(f"  {row['association']:22s}  {100 * row['precision']:8.2f}%  {100 * row['recall']:5.2f}%  "
              f"{row['n_mapped']:6d}  {row['n_spurious']:8d}  {row['n_missed']:6d}  {row['ate']:8.3f}  "
              f"{row['ate_ratio']:11.3f}  {row['runtime_s']:7.2f}")
    jc = next(r for r in rows if r["association"] == "jcbb")
    print(f"\n  targets: JCBB precision >= 99 %: {100 * jc['precision']:.2f} % "
          f"({'met' if jc['precision'] >= 0.99 else 'NOT met'}); recall >= 95 %: {100 * jc['recall']:.2f} % "
          f"({'met' if jc['recall'] >= 0.95 else 'NOT met'}); EKF ATE within 15 % of known: "
          f"{100 * (jc['ate_ratio'] - 1):+.1f} % ({'met' if jc['ate_ratio'] <= 1.15 else 'NOT met'})")
    print(f"  JCBB step with 10 measurements, 100 landmarks < 5 ms: median {np.median(times_ms):.2f} ms "
          f"({'met' if np.median(times_ms) < 5 else 'NOT met'}), worst {times_ms.max():.2f} ms")
    if args.other_draws:
        print(f"\n  other draws of the same circuit (seed s: its landmarks and its noise): JCBB | NN, defaults")
        print("  seed  JCBB precision  recall  spurious  ATE / known  |  NN precision  recall  spurious  ATE / known")
        for seed in range(1, args.other_draws + 1):
            other, _ = circuit_association(n_steps=n_steps, seed=seed)
            j, n = (next(r for r in other if r["association"] == name) for name in ("jcbb", "nn"))
            print(f"  {seed:4d}  {100 * j['precision']:13.2f}%  {100 * j['recall']:5.2f}%  {j['n_spurious']:8d}  "
                  f"{j['ate_ratio']:11.3f}  |  {100 * n['precision']:11.2f}%  {100 * n['recall']:5.2f}%  "
                  f"{n['n_spurious']:8d}  {n['ate_ratio']:11.3f}")
    print(f"\nGauss-Newton re-associating from EKF-SLAM (JCBB) on the same {n_steps}-step circuits "
          "(association_loss='cauchy', the default)")
    print("  seed  EKF prec.  ATE   |  GN prec.  recall  spur.  ATE  known ATE  ratio  changes per round       "
          "converged")
    smoothers = {}
    for seed in range(0, args.other_draws + 1):
        smoothers[seed] = smoother_reassociation(n_steps=n_steps, seed=seed)
        print(f"  {seed:4d}  {_smoother_line(smoothers[seed])}")
        sys.stdout.flush()
    first = smoothers[0]
    re, kn, ekf = first["Gauss-Newton, re-associated"], first["Gauss-Newton, known"], first["EKF-SLAM, jcbb"]
    print(f"\n  targets (seed 0): Gauss-Newton re-associated within 10 % of known association: "
          f"{100 * (re['ate'] / kn['ate'] - 1):+.1f} % ({'met' if re['ate'] <= 1.10 * kn['ate'] else 'NOT met'}); "
          f"no worse than the filter it started from: ATE {re['ate']:.3f} vs {ekf['ate']:.3f} m "
          f"({'met' if re['ate'] <= ekf['ate'] else 'NOT met'}), precision {100 * re['precision']:.2f} % vs "
          f"{100 * ekf['precision']:.2f} %")
    print("\n  structured VI re-associating from the same EKF-SLAM (JCBB) run, against structured VI with known "
          "association (started from Gauss-Newton's known-association MAP)")
    for seed, row in smoothers.items():
        print(f"  {seed:4d}  {_smoother_line(row, 'structured VI')}")
    worst = max(row["Gauss-Newton, re-associated"]["ate"] / row["Gauss-Newton, known"]["ate"] for row in smoothers.values())
    print(f"  over seeds 0..{args.other_draws}: worst ATE ratio to known {worst:.3f}; "
          f"re-association's precision below the filter's on seeds "
          f"{[s for s, row in smoothers.items() if row['Gauss-Newton, re-associated']['precision'] < row['EKF-SLAM, jcbb']['precision']] or 'none'}")
    fast = fastslam_part(args.fastslam_steps or n_steps)
    sys.stdout.flush()
    mrclam = mrclam_part()
    sys.stdout.flush()
    lagged = fixed_lag_part(n_steps)

    # every target of issue 23 in one place, with its number
    def line(name, number, met):
        print(f"  {name:86s} {number:34s} {'reported' if met is None else 'met' if met else 'NOT met'}")
    print(f"\nIssue 23's targets ({command})")
    median_ms = float(np.median(times_ms))
    line("JCBB, 10 measurements x 100 landmarks, < 5 ms (median; nodes median, worst)",
         f"{median_ms:.2f} ms; {np.median(step['nodes']):.0f}, {step['nodes'].max()} nodes", median_ms < 5)
    line(f"EKF + JCBB precision >= 99 % ({n_steps}-step circuit, seed 0)", f"{100 * jc['precision']:.2f} %",
         jc["precision"] >= 0.99)
    line("EKF + JCBB recall >= 95 %", f"{100 * jc['recall']:.2f} %", jc["recall"] >= 0.95)
    line("EKF + JCBB ATE within 15 % of known", f"{100 * (jc['ate_ratio'] - 1):+.1f} %", jc["ate_ratio"] <= 1.15)
    nn = next(r for r in rows if r["association"] == "nn")
    line("  (nearest neighbour beside it: precision, recall, ATE / known)",
         f"{100 * nn['precision']:.2f} %, {100 * nn['recall']:.2f} %, {nn['ate_ratio']:.2f}x", None)
    line(f"FastSLAM 2.0 (N = 100) ATE within 25 % of known ({args.fastslam_steps or n_steps} steps, filter seed 0)",
         f"{100 * (fast - 1):+.1f} %", fast <= 1.25)
    line("Gauss-Newton re-associated within 10 % of known", f"{100 * (re['ate'] / kn['ate'] - 1):+.1f} %",
         re["ate"] <= 1.10 * kn["ate"])
    line("Gauss-Newton re-associated no worse than its filter (ATE)", f"{re['ate']:.3f} vs {ekf['ate']:.3f} m",
         re["ate"] <= ekf["ate"])
    for robot, result in mrclam.items():
        for name in ("EKF-SLAM", "Gauss-Newton", "FastSLAM 2.0", "GN from FastSLAM", "GN grown start"):
            row = result["rows"][name]
            ratio = row["ate"] / row["known"]
            line(f"MR.CLAM 6 robot {robot}, no barcodes: {name} within 25 % of known",
                 f"{row['ate']:.3f} vs {row['known']:.3f} m ({100 * (ratio - 1):+.0f} %)", ratio <= 1.25)
        for name in ("EKF-SLAM", "Gauss-Newton", "GN grown start"):
            row = result["rows"][name]
            line(f"MR.CLAM 6 robot {robot}: {name}'s mapped landmarks against the {result['n_landmarks']} true "
                 f"({result['n_clusters']} clusters)", f"{row['mapped']} (covering {row['clusters_covered']} clusters)",
                 None)
    fixed_lag_lines(lagged, n_steps)


def fixed_lag_lines(result, n_steps, command=None) -> None:
    """The fixed-lag smoother's rows of the targets' table (``result``: :func:`fixed_lag_part`'s)."""
    if command:
        print(f"\nIssue 23's targets, the fixed-lag smoother ({command})")
    rows = result["circuit"]
    for strategy in ("jcbb", "nn"):
        row = rows[strategy]
        print(f"  {'fixed-lag (L=10) + ' + strategy + f', {n_steps}-step circuit: precision, recall, ATE / known':86s} "
              f"{100 * row['precision']:.2f} %, {100 * row['recall']:.2f} %, {row['ate_ratio']:.2f}x"
              f" ({row['ate']:.3f} vs {rows['known']['ate']:.3f} m)")

    def number(row):
        return f"{row['ate']:.3f} vs {row['known']:.3f} m ({100 * (row['ate_ratio'] - 1):+.0f} %)"

    for robot, robot_rows in result.get("mrclam", {}).items():
        row = robot_rows["fixed-lag"]
        print(f"  {f'MR.CLAM 6 robot {robot}, no barcodes: fixed-lag + jcbb within 25 % of known':86s} "
              f"{number(row):34s} {'met' if row['ate_ratio'] <= 1.25 else 'NOT met'}")


def fastslam_part(n_steps: int, other_seeds: int = 3) -> float:
    print(f"\nFastSLAM on the {n_steps}-step circuit (the same world and draws, seed 0); the target is "
          "FastSLAM 2.0 (the registry's default), N = 100; FastSLAM 1.0 with N = 100 beside it")
    header = "  version  N    association       precision  recall  mapped  spurious  missed   ATE (m)  ATE / known  run (s)"
    print(header)
    target = None
    for version, n_particles in ((2, 100), (1, 100)):
        rows = circuit_fastslam(n_steps, n_particles=n_particles, version=version)
        for row in rows:
            print(f"  {version:7d}  {n_particles:3d}  {row['association']:16s}  {100 * row['precision']:8.2f}%  "
                  f"{100 * row['recall']:5.2f}%  {row['n_mapped']:6d}  {row['n_spurious']:8d}  {row['n_missed']:6d}  "
                  f"{row['ate']:8.3f}  {row['ate_ratio']:11.3f}  {row['runtime_s']:7.2f}")
        sys.stdout.flush()
        target = rows[1]["ate_ratio"] if target is None else target
    print(f"  target: FastSLAM (2.0, N = 100) ATE within 25 % of known: {100 * (target - 1):+.1f} % "
          f"({'met' if target <= 1.25 else 'NOT met'})")
    if other_seeds:
        print(f"\n  FastSLAM 2.0, N = 100, other filter seeds (the same data): known ATE | per particle")
        print("  filter seed  known ATE  precision  recall  spurious   ATE (m)  ATE / known")
        for seed in range(1, other_seeds + 1):
            known, mine = circuit_fastslam(n_steps, filter_seed=seed)
            print(f"  {seed:11d}  {known['ate']:9.3f}  {100 * mine['precision']:8.2f}%  {100 * mine['recall']:5.2f}%  "
                  f"{mine['n_spurious']:8d}  {mine['ate']:8.3f}  {mine['ate_ratio']:11.3f}")
            sys.stdout.flush()
    sys.stdout.flush()
    return target


if __name__ == "__main__":
    main()
