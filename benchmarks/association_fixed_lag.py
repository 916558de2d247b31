"""The fixed-lag smoother with unknown association (issue 23), measured: part of ``benchmarks/association.py``.

    .venv/bin/python benchmarks/association.py --only-fixed-lag            # the 1000-step circuit and MR.CLAM
    .venv/bin/python benchmarks/association_fixed_lag.py --no-mrclam       # the circuit only
    .venv/bin/python benchmarks/association_fixed_lag.py --twins 40        # the twin circuit, 40 draws (4 min)

**The 1000-step circuit, 50 landmarks, pD = 0.9, 0.5 clutter per step** (seed 0, the circuit of
``association.py``): the fixed-lag smoother (L = 10, the registry's) with JCBB and with nearest
neighbour (:mod:`slamedu.estimators.smoothers.fixed_lag_association`: a first pass at the predicted pose,
then re-association inside the window, each step without its own measurements, and re-solves) against
the same smoother told the true association (on the same measurements, the clutter dropped), with
EKF-SLAM + JCBB beside it: precision and recall of the final associations and of the first pass,
spurious landmarks, ATE of the online path and its ratio to the known-association run's, the
measurements the re-association changed and the re-solves it made.

**MR.CLAM 6, robots 2 and 3, barcodes withheld**: the same smoother with JCBB against its run told the
barcodes, beside EKF-SLAM + JCBB; the landmarks mapped against the 15 true ones.

**The twin circuit** (``--twins N``, about 6 s a draw; lesson 10's world: 20 landmarks on a 300-step
circuit, each with a twin 1.0 m away, pD 0.9, 0.5 clutter per step, draws 0..N-1): the smoother with JCBB
with the re-association (the default, 3 rounds a step) and without it (``max_association_rounds=0``, the
first pass only), draw by draw and on average, with the paired difference of their precision. A draw is
decided by whether the first loop closure, at about step 62 with the pose some 9 m off, falls inside the
gate: any change to the trajectory before it (the re-association's included) can turn it either way.

One BLAS thread (set before numpy loads), one process.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

if __name__ == "__main__":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = "1"

from dataclasses import replace  # noqa: E402

import numpy as np  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu import metrics  # noqa: E402

LAG = 10


def _row(est, data, reference_ate=None) -> dict:
    row = {"ate": metrics.ate(est, data), "runtime_s": est.runtime_s, **metrics.association_scores(est, data)}
    info = est.info
    if info.get("start_association") is not None:
        first = metrics.association_scores(replace(est, info=replace(info, association=info.start_association)), data)
        row.update(first_precision=first["precision"], first_recall=first["recall"],
                   changes=int(info.association_changes.sum()), rounds=info.association_rounds)
    if reference_ate is not None:
        row["ate_ratio"] = row["ate"] / reference_ate
    return row


def circuit_rows(n_steps: int = 1000, n_landmarks: int = 50, seed: int = 0) -> dict:
    """Fixed-lag known / JCBB / NN and EKF-SLAM + JCBB on the cluttered circuit; rows by name."""
    scenario = se.scenarios.circuit(n_steps, n_landmarks, seed=seed)
    data = se.simulate(scenario, seed=seed, identities=False, detection_probability=0.9, clutter_rate=0.5)
    known, model = data.with_true_identities(), scenario.model()
    reference = se.FixedLagSmoother(model, lag=LAG, progress=False).run(known)
    rows = {"known": _row(reference, known)}
    for strategy in ("jcbb", "nn"):
        est = se.FixedLagSmoother(model, lag=LAG, progress=False, association=strategy).run(data)
        rows[strategy] = _row(est, data, rows["known"]["ate"])
    rows["known"]["ate_ratio"] = 1.0
    ekf_known = metrics.ate(se.EKFSLAM(model, progress=False).run(known), known)
    rows["EKF-SLAM jcbb"] = _row(se.EKFSLAM(model, progress=False, association="jcbb").run(data), data, ekf_known)
    return rows


def mrclam_rows(robots=(2, 3)) -> dict:
    """Fixed-lag known / JCBB and EKF-SLAM known / JCBB on MR.CLAM 6 without barcodes; by robot."""
    results = {}
    for robot in robots:
        run = se.datasets.mrclam(6, robot, identities=False)
        data, model = run.data, run.model()
        known = data.with_true_identities()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            fl_known = se.FixedLagSmoother(model, lag=LAG, progress=False).run(known)
            fl = se.FixedLagSmoother(model, lag=LAG, progress=False, association="jcbb").run(data)
            ekf_known = se.EKFSLAM(model, progress=False).run(known)
            ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
        results[robot] = {"fixed-lag": _row(fl, data, metrics.ate(fl_known, known)),
                          "EKF-SLAM": _row(ekf, data, metrics.ate(ekf_known, known)),
                          "n_landmarks": data.n_landmarks}
        results[robot]["fixed-lag"]["known"] = metrics.ate(fl_known, known)
        results[robot]["EKF-SLAM"]["known"] = metrics.ate(ekf_known, known)
    return results


def twin_circuit(seed: int = 0):
    """``(data, model)``: lesson 10's twin circuit (module docstring), draw ``seed``."""
    base = se.scenarios.circuit(300, 20, seed=0, motion_std=(0.1, 0.1, 0.015))
    direction = np.random.default_rng(1).uniform(0, 2 * np.pi, base.n_landmarks)
    twins = base.landmarks + 1.0 * np.c_[np.cos(direction), np.sin(direction)]
    world = replace(base, landmarks=np.r_[base.landmarks, twins], name="twin circuit")
    data = se.simulate(world, seed=seed, identities=False, detection_probability=0.9, clutter_rate=0.5)
    return data, world.model()


def twin_part(n_draws: int) -> dict:
    """Print the twin circuit's table (module docstring); ``{rounds: (draws, 4) precision, recall, spurious, ATE}``."""
    print(f"\nThe fixed-lag smoother (L = {LAG}) + JCBB on the twin circuit, draws 0..{n_draws - 1}: "
          "the first pass only (rounds 0) against the re-association (rounds 3, the default)")
    print("  draw | rounds 0: precision  recall  spurious  ATE (m) | rounds 3: precision  recall  spurious  ATE (m)")
    table = {0: [], 3: []}
    for seed in range(n_draws):
        data, model = twin_circuit(seed)
        line = f"  {seed:4d}"
        for rounds in (0, 3):
            est = se.FixedLagSmoother(model, lag=LAG, progress=False, association="jcbb",
                                      max_association_rounds=rounds).run(data)
            row = _row(est, data)
            table[rounds].append((row["precision"], row["recall"], row["n_spurious"], row["ate"]))
            line += (f" | {'':9s}{100 * row['precision']:8.1f}%  {100 * row['recall']:5.1f}%  {row['n_spurious']:8d}"
                     f"  {row['ate']:7.3f}")
        print(line, flush=True)
    table = {rounds: np.array(rows) for rounds, rows in table.items()}
    for rounds, rows in table.items():
        print(f"  mean, rounds {rounds}: precision {100 * rows[:, 0].mean():.1f} %, recall {100 * rows[:, 1].mean():.1f} %, "
              f"spurious {rows[:, 2].mean():.1f}, ATE {rows[:, 3].mean():.3f} m (median {np.median(rows[:, 3]):.3f})")
    diff = table[3][:, 0] - table[0][:, 0]
    error = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    print(f"  precision, rounds 3 - rounds 0: {100 * diff.mean():+.1f} +- {100 * error:.1f} points (standard error); "
          f"better by > 1 point on {np.sum(diff > 0.01)} draws, worse on {np.sum(diff < -0.01)}")
    sys.stdout.flush()
    return table


def fixed_lag_part(n_steps: int = 1000, mrclam: bool = True) -> dict:
    """Print both parts (module docstring); the rows."""
    print(f"\nThe fixed-lag smoother (L = {LAG}) on the {n_steps}-step circuit, 50 landmarks, pD 0.9, 0.5 clutter "
          "per step (seed 0): re-association inside the window")
    rows = circuit_rows(n_steps)
    print("  association       precision  recall  spurious  ATE (m)  ATE / known | first pass: prec.  recall | "
          "changed  re-solves  run (s)")
    for name, row in rows.items():
        extra = (f" | {100 * row['first_precision']:16.2f}%  {100 * row['first_recall']:5.2f}% | "
                 f"{row['changes']:7d}  {row['rounds']:9d}" if "changes" in row else f" | {'':25s} | {'':18s}")
        print(f"  {name:16s}  {100 * row['precision']:8.2f}%  {100 * row['recall']:5.2f}%  {row['n_spurious']:8d}  "
              f"{row['ate']:7.3f}  {row['ate_ratio']:11.3f}{extra}  {row['runtime_s']:7.2f}")
    sys.stdout.flush()
    results = {"circuit": rows}
    if mrclam:
        print("\n  MR.CLAM 6 without barcodes: JCBB against the same estimator told the barcodes")
        print("  robot  estimator   ATE (m)  known   ratio  precision  recall  mapped")
        results["mrclam"] = mrclam_rows()
        for robot, result in results["mrclam"].items():
            for name in ("fixed-lag", "EKF-SLAM"):
                row = result[name]
                print(f"  {robot:5d}  {name:10s}  {row['ate']:7.3f}  {row['known']:5.3f}  {row['ate_ratio']:6.2f}  "
                      f"{100 * row['precision']:8.1f}%  {100 * row['recall']:5.1f}%  "
                      f"{row['n_mapped']:3d}/{result['n_landmarks']}")
        sys.stdout.flush()
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--no-mrclam", action="store_true")
    parser.add_argument("--twins", type=int, default=0, metavar="N",
                        help="only the twin circuit, draws 0..N-1 (about 6 s a draw)")
    args = parser.parse_args()
    if args.twins:
        twin_part(args.twins)
    else:
        fixed_lag_part(args.steps, mrclam=not args.no_mrclam)
