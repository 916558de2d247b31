"""Worked solution of the capstone (shown by `slamedu.exercises.solution("capstone", "ekf_slam")`)."""
import numpy as np


def ekf_slam(data, model):
    M = data.n_landmarks
    n = 3 + 2 * M
    mu, P = np.zeros(n), np.zeros((n, n))
    mu[:3] = data.start_pose
    R = model.obs_noise
    seen = np.zeros(M, dtype=bool)
    beliefs = []

    def update(mu, P, z, j):
        rows = slice(3 + 2 * j, 5 + 2 * j)
        H_s, H_m = model.sensor.jacobians(mu[:3], mu[rows])
        H = np.zeros((2, n))
        H[:, :3], H[:, rows] = H_s, H_m
        y = model.sensor.residual(z, model.sensor.h(mu[:3], mu[rows]))  # the bearing wrapped
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        mu = mu + K @ y
        mu[2] = (mu[2] + np.pi) % (2 * np.pi) - np.pi
        I_KH = np.eye(n) - K @ H
        return mu, I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form

    for t in range(data.n_steps):
        # predict: only the pose moves; F = df/ds at the old pose
        F = np.eye(n)
        F[:3, :3] = model.motion.jacobian_state(mu[:3], data.controls[t])
        mu = mu.copy()
        mu[:3] = model.motion.f(mu[:3], data.controls[t])
        P = F @ P @ F.T
        P[:3, :3] += model.motion_noise
        landmarks, zs = data.observations_at(t)
        # update with the landmarks seen before this step
        for j, z in zip(landmarks, zs):
            if seen[j]:
                mu, P = update(mu, P, z, j)
        # place each new landmark from its first sighting, update with its others
        placed = set()
        for j, z in zip(landmarks, zs):
            if seen[j]:
                continue
            if j in placed:
                mu, P = update(mu, P, z, j)
                continue
            rows = slice(3 + 2 * j, 5 + 2 * j)
            G_s, G_z = model.sensor.inverse_jacobians(mu[:3], z)
            mu[rows] = model.sensor.inverse(mu[:3], z)
            P[rows, :] = G_s @ P[:3, :]
            P[:, rows] = P[rows, :].T
            P[rows, rows] = G_s @ P[:3, :3] @ G_s.T + G_z @ R @ G_z.T
            placed.add(j)
        seen[landmarks] = True
        beliefs.append((mu.copy(), P.copy()))
    return beliefs
