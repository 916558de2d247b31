r"""EKF-SLAM written densely with filterpy's ``ExtendedKalmanFilter``: the reference and the baseline.

This is the filter of :mod:`slamedu.estimators.filters.ekf` as one would first write it
with filterpy: the state holds the pose and all M landmarks (a landmark not
seen yet has zero rows and columns), the motion Jacobian is the dense
:math:`(3+2M)^2` matrix :math:`\mathrm{diag}(F, I)`, each measurement calls
``ExtendedKalmanFilter.update`` with a dense :math:`2 \times (3+2M)` Jacobian,
and a new landmark is inserted with the dense augmentation Jacobian
:math:`Y` (identity, with :math:`G_s` in the new landmark's rows):
:math:`P \leftarrow Y P Y^\top + (G_z R G_z^\top \text{ in the new block})`.
Each update and each prediction costs :math:`O(M^3)`. It processes the
measurements in the same order as :class:`~slamedu.EKFSLAM` (re-sightings,
then first sightings), so the two give the same numbers: that equality is
the test of the block algorithm, and the time difference is the benchmark.
"""
from __future__ import annotations

import time

import numpy as np

from ...data import Dataset
from ...geometry import wrap_angle
from ...models import SlamModel


def dense_filterpy_ekf(model: SlamModel, data: Dataset, n_steps: int | None = None, first_step: int = 0,
                       initial=None) -> dict:
    """Run the dense filterpy EKF-SLAM for ``n_steps`` steps (to the end by default) from ``first_step``.

    ``initial = (mean, cov, seen)`` is the joint state after step ``first_step - 1`` (e.g. taken
    from :class:`~slamedu.EKFSLAM`'s ``state_cov_at``), so a benchmark can time a few steps with
    the full map without running the slow filter from the start. Returns a dict: ``poses`` (n, 3), ``pose_covs`` (n, 3, 3), ``mean`` and ``cov`` (the final
    joint state, landmark ``j`` at rows ``3 + 2j``), ``seen`` (M,) bool and ``step_times_s`` (n,).
    """
    from filterpy.kalman import ExtendedKalmanFilter  # here: filterpy imports scipy.stats (50-80 MB resident)

    if not isinstance(model, SlamModel):
        raise TypeError(f"model: expected a SlamModel, got {type(model).__name__}")
    model.check_dataset(data)
    n_steps = data.n_steps - first_step if n_steps is None else int(n_steps)
    n_landmarks = data.n_landmarks
    dim = 3 + 2 * n_landmarks
    motion, sensor, obs_noise = model.motion, model.sensor, model.obs_noise

    kf = ExtendedKalmanFilter(dim_x=dim, dim_z=2)
    kf.x = np.zeros(dim)
    kf.x[:3] = data.start_pose
    kf.P = np.zeros((dim, dim))
    kf.Q = np.zeros((dim, dim))
    kf.Q[:3, :3] = model.motion_noise
    kf.R = obs_noise
    seen = np.zeros(n_landmarks, dtype=bool)
    if initial is not None:
        mean, cov, seen = (np.array(a, dtype=dtype) for a, dtype in zip(initial, (float, float, bool)))
        kf.x, kf.P = mean, cov

    def rows(j):
        return slice(3 + 2 * j, 5 + 2 * j)

    def measurement(x, j):
        return sensor.h(x[:3], x[rows(j)])

    def measurement_jacobian(x, j):
        h_pose, h_landmark = sensor.jacobians(x[:3], x[rows(j)])
        jac = np.zeros((2, dim))
        jac[:, :3] = h_pose
        jac[:, rows(j)] = h_landmark
        return jac

    poses, pose_covs, step_times = [], [], []
    for t in range(first_step, first_step + n_steps):
        tick = time.perf_counter()
        control = data.controls[t]
        kf.F = np.eye(dim)
        kf.F[:3, :3] = motion.jacobian_state(kf.x[:3], control)
        pose = motion.f(kf.x[:3], control)

        def move(u, pose=pose):
            kf.x[:3] = pose

        kf.predict_x = move
        kf.predict()
        indices, zs = data.observations_at(t)
        for j, z in zip(indices, zs):
            if seen[j]:
                kf.update(z, measurement_jacobian, measurement, R=obs_noise, args=(j,), hx_args=(j,),
                          residual=model.sensor.residual)
                kf.x[2] = wrap_angle(kf.x[2])
        for j, z in zip(indices, zs):
            if not seen[j]:
                g_pose, g_z = sensor.inverse_jacobians(kf.x[:3], z)
                kf.x[rows(j)] = sensor.inverse(kf.x[:3], z)
                augment = np.eye(dim)
                augment[rows(j), rows(j)] = 0.0
                augment[rows(j), :3] = g_pose
                kf.P = augment @ kf.P @ augment.T
                kf.P[rows(j), rows(j)] += g_z @ obs_noise @ g_z.T
                seen[j] = True
        poses.append(kf.x[:3].copy())
        pose_covs.append(kf.P[:3, :3].copy())
        step_times.append(time.perf_counter() - tick)
    return {"poses": np.array(poses), "pose_covs": np.array(pose_covs), "mean": kf.x.copy(),
            "cov": kf.P.copy(), "seen": seen, "step_times_s": np.array(step_times)}
