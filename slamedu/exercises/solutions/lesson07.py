"""Worked solutions of lesson 7's exercises (shown by `slamedu.exercises.solution(7, name)`)."""
import numpy as np


def loglog_slope(sizes, times):
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def information_pattern(n_steps, n_landmarks, obs_step, obs_landmark):
    n = 3 * n_steps + 2 * n_landmarks
    jac = np.zeros((3 * n_steps + 2 * len(obs_step) + 2 * n_landmarks, n), bool)
    for t in range(n_steps):
        jac[3 * t:3 * t + 3, 3 * t:3 * t + 3] = True
        if t:
            jac[3 * t:3 * t + 3, 3 * t - 3:3 * t] = True
    for k, (t, j) in enumerate(zip(obs_step, obs_landmark)):
        row = 3 * n_steps + 2 * k
        jac[row:row + 2, 3 * t:3 * t + 3] = True
        jac[row:row + 2, 3 * n_steps + 2 * j:3 * n_steps + 2 * j + 2] = True
    prior = 3 * n_steps + 2 * len(obs_step)
    for j in range(n_landmarks):  # the prior factor of each landmark: one 2x2 block
        jac[prior + 2 * j:prior + 2 * j + 2, 3 * n_steps + 2 * j:3 * n_steps + 2 * j + 2] = True
    return (jac.T.astype(int) @ jac.astype(int)) > 0


def ekf_memory(n_landmarks):
    return 8 * (3 + 2 * n_landmarks) ** 2


def apparent_slope(a, b, sizes):
    sizes = np.asarray(sizes, dtype=float)
    return float(np.polyfit(np.log(sizes), np.log(a + b * sizes), 1)[0])
