# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     notebook_metadata_filter: kernelspec,jupytext
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lesson 3 — EKF-SLAM
#
# The first estimator of the course is the oldest: the extended Kalman filter.
# It keeps one Gaussian over *everything* it does not know (the pose of the car
# and the position of every landmark it has seen) and updates it one step at a
# time, as the controls and the measurements arrive. It is a *filter*: at step
# $t$ it uses the data up to $t$ and nothing later.
#
# **What you will learn**
#
# - the joint Gaussian over pose and map, and the two steps that move it: prediction and update;
# - why prediction grows the uncertainty and re-sighting a landmark shrinks it ([loop closure](../docs/glossary.md#loop-closure));
# - why the landmarks become correlated with one another, seen in the covariance matrix;
# - how much better than dead reckoning the filter does on the seed world, with the numbers;
# - how to tell an honest filter from an overconfident one: [NEES](../docs/glossary.md#nees) and its chi-square band,
#   and where and why the EKF loses consistency even with the right noise;
# - where the textbook filter lives in the package, and that the fast one gives its numbers;
#   in the capstone exercise you write the whole filter yourself.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import finish_map, plot_estimate, plot_world
from slamedu.plotting import correlation_matrix, plot_covariance_image, plot_nees, plot_position_std

N_RUNS = 50  # Monte Carlo runs for NEES (cheap on the seed world)
plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## The joint Gaussian
#
# The state is the pose and the map stacked in one vector,
# $x = (s, m_0, \dots, m_{M-1})$ with $s = (x, y, \theta)$ and $m_j = (m_{j,x}, m_{j,y})$,
# and the belief is $N(\mu, P)$. The covariance $P$ has blocks: $P_{ss}$ (how unsure the
# car is of itself), $P_{m_j m_j}$ (of landmark $j$), and the cross terms $P_{s m_j}$ and
# $P_{m_i m_j}$ that say how errors go *together*. Those cross terms are what make it SLAM
# rather than two separate problems.
#
# **Prediction.** Only the car moves: $\mu_s \leftarrow f(\mu_s, u_t)$ and, with
# $F = \partial f / \partial s$,
#
# $$P_{ss} \leftarrow F P_{ss} F^\top + Q, \qquad P_{s m} \leftarrow F P_{s m}, \qquad P_{mm} \text{ unchanged.}$$
#
# This touches three rows and columns: $O(M)$, not the $O(M^3)$ of multiplying the full
# matrix by a $(3+2M)$-square Jacobian.
#
# **Update.** A measurement $z = (r, \beta)$ of landmark $j$ depends on the pose and on
# $m_j$ only, so its Jacobian $H$ has two non-zero blocks. With the innovation
# $y = z - h(\mu_s, \mu_j)$ (bearing wrapped to $[-\pi, \pi)$):
#
# $$S = H P H^\top + R, \qquad K = P H^\top S^{-1}, \qquad \mu \leftarrow \mu + K y,
# \qquad P \leftarrow (I - KH) P (I - KH)^\top + K R K^\top.$$
#
# $K$ has a row for *every* landmark: seeing one landmark moves all those correlated with
# the pose. That costs $O(M^2)$ per measurement (the [Joseph form](../docs/glossary.md#joseph-form) above is written so that
# it stays $O(M^2)$ and keeps $P$ symmetric).
#
# **A new landmark** enters at its first sighting through the inverse sensor model
# $m = g(s, z)$ with Jacobians $G_s, G_z$: $P_{mm} = G_s P_{ss} G_s^\top + G_z R G_z^\top$ and
# $P_{m x} = G_s P_{s x}$ for every block $x$ already there, so it is correlated with the
# pose, and through it with the map, from the start.
#
# ## The textbook version, and the fast one
#
# These three steps, written as above with dense matrices, are
# [`slamedu/textbook/ekf.py`](../slamedu/textbook/ekf.py): each function is the formula of this
# section, with a check of its input and, in `update`, an optional gate on the NIS (exercise 3)
# that rejects a measurement too far from its prediction (here without the docstrings, which
# repeat the formulas):

# %%
import inspect
import re

from slamedu.textbook import ekf as textbook_ekf


def code(function):
    """The source of ``function`` without its docstring."""
    return re.sub(r'\n\s+r?"""[\s\S]*?"""\n', "\n", inspect.getsource(function), count=1)


for step in (textbook_ekf.predict, textbook_ekf.update, textbook_ekf.add_landmark):
    print(code(step))

# %% [markdown]
# `textbook_ekf.ekf_slam(data, model)` loops over the steps: predict, update with each
# landmark seen before, place each new one. `se.EKFSLAM`, the estimator the rest of the course
# runs, computes the same numbers faster: it writes only the blocks of $P$ that a step changes
# (the pose rows in prediction, one low-rank correction per update) where the dense products
# above cost $O(M^3)$ each. `tests/textbook/test_textbook_ekf.py` checks that the two agree to $10^{-9}$
# on circuits and on the seed world; the second cell below does the same here. (The dense
# EKF written with filterpy's `ExtendedKalmanFilter`,
# [`ekf_reference.py`](../slamedu/estimators/filters/ekf_reference.py), is a third version of the
# same filter, tested equal as well.)
#
# We run it on the seed world with the *matched* model, the noise the simulation really used:
# the motion and sensor standard deviations below.

# %%
world = se.scenarios.seed()
data = se.simulate(world, seed=0)
matched = world.model(matched=True)
print("matched model: motion sd (x, y, heading)", np.sqrt(np.diag(matched.motion_noise)),
      "| sensor sd (range, bearing)", np.sqrt(np.diag(matched.obs_noise)))
est = se.EKFSLAM(matched, record_map_at=[0, 13, 39]).run(data)
print(est)
print("state size 3 + 2M =", 3 + 2 * data.n_landmarks, "| updates:", est.info["n_updates"],
      "| landmarks placed:", est.info["n_initialised"])

# %%
tb_poses, tb_pose_covs, tb_landmarks, tb_landmark_covs = textbook_ekf.ekf_slam(data, matched)
largest = max(np.abs(tb_poses - est.poses).max(), np.abs(tb_pose_covs - est.pose_covs).max(),
              np.abs(tb_landmarks - est.landmarks).max(), np.abs(tb_landmark_covs - est.landmark_covs).max())
print(f"textbook EKF vs se.EKFSLAM on the seed run: largest difference {largest:.1e} "
      "(poses, landmarks and their covariances, every step)")

# %% [markdown]
# ## Prediction grows the uncertainty, re-sighting shrinks it
#
# The seed's car drives a circle of about sixteen steps. Watch the standard deviation of
# its position, $\sqrt{P_{xx} + P_{yy}}$. Landmark 1 is seen at steps 0 and 1, landmark 3 at
# steps 2 to 5, then landmarks 0 and 2, which are themselves placed from an uncertain pose:
# they cannot pin the car down, and the uncertainty grows past 3 m. At step 14 the car has
# come round and sees landmark 1 again, whose position was fixed while the car was still
# sure of itself. That one measurement cuts the position uncertainty roughly in half, and
# landmark 3 at step 17 brings it below 0.5 m. This is *loop closure*.

# %%
turns = np.unwrap(data.true_poses[:, 2]) - data.true_poses[0, 2]
print(f"the true heading has turned a full circle by step {int(np.argmax(np.abs(turns) >= 2 * np.pi - 1e-9))}")
position_std = np.sqrt(est.pose_covs[:, 0, 0] + est.pose_covs[:, 1, 1])
for t in range(18):
    print(f"step {t:2d}: landmarks seen {data.observations_at(t)[0].tolist()!s:8} position sd {position_std[t]:.2f} m")
print(f"step 14 / step 13: {position_std[14] / position_std[13]:.2f}")

fig, ax = plt.subplots(figsize=(7, 3.5))
plot_position_std(ax, est, label="EKF-SLAM, seed world (matched model)")
for t, text in ((14, "landmark 1 again"), (17, "landmark 3 again")):
    ax.axvline(t, color="tab:red", ls="--", lw=0.8)
    ax.text(t + 0.3, position_std.max() * (0.9 if t == 14 else 0.75), text, color="tab:red", fontsize="small")
ax.set_title("Position uncertainty: growth while driving, drop at re-sighting")
plt.show()

# %% [markdown]
# The same on a bigger world makes the point sharper: a circuit with 30 landmarks, about
# three in view at a time, driven 1.3 laps. Through the first lap every new landmark is
# placed from an ever less certain pose, so the uncertainty climbs; when the car reaches
# its starting area again and re-sights the first landmarks, the pose *and* the whole map
# snap tighter at once, because every landmark is correlated with the pose.

# %%
loop_world = se.scenarios.circuit(85, 30, landmarks_in_view=3, seed=2)
loop_data = se.simulate(loop_world, seed=0)
before = 60
loop = se.EKFSLAM(loop_world.model(), record_map_at=[before, -1]).run(loop_data)
loop_std = np.sqrt(loop.pose_covs[:, 0, 0] + loop.pose_covs[:, 1, 1])
peak = int(np.argmax(loop_std))
seen_before = np.unique(loop_data.obs_landmark[loop_data.obs_step <= before])
map_std = lambda covs: np.sqrt(covs[seen_before, 0, 0] + covs[seen_before, 1, 1]).mean()  # noqa: E731
print(f"position sd peaks at step {peak}: {loop_std[peak]:.2f} m; five steps later at most "
      f"{loop_std[peak:peak + 5].min():.2f} m (factor {loop_std[peak] / loop_std[peak:peak + 5].min():.1f})")
print(f"mean sd of the landmarks seen by step {before}: {map_std(loop.info['map_covs_at'][before]):.2f} m before "
      f"the loop closes, {map_std(loop.landmark_covs):.2f} m at the end")



def seen_part(poses, pose_covs, landmarks, landmark_covs, seen, label):
    """An Estimate holding only the landmarks in the state (the others sit at the prior, 100 m wide)."""
    return se.Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks[seen], landmark_covs=landmark_covs[seen],
                       method=label, kind="filter")


seen_end = loop_data.landmark_observed
fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
panels = [
    (seen_part(loop.poses[: before + 1], loop.pose_covs[: before + 1], loop.info["map_at"][before],
               loop.info["map_covs_at"][before], np.isin(np.arange(30), seen_before), "EKF-SLAM"),
     f"Step {before}: the loop is about to close"),
    (seen_part(loop.poses, loop.pose_covs, loop.landmarks, loop.landmark_covs, seen_end, "EKF-SLAM"),
     "After the loop closure"),
]
for ax, (estimate, title) in zip(axes, panels):
    plot_world(loop_data, ax=ax, rays=False, dead_reckoning=False, legend=False)
    plot_estimate(estimate, ax=ax, ellipses_every=6)
    finish_map(ax, title + " (2σ ellipses)", legend=False)
axes[0].legend(loc="upper center", bbox_to_anchor=(1.1, -0.12), ncol=5, fontsize="small")  # below the maps
plt.show()

# %% [markdown]
# ### Watch it happen
#
# The same run, step by step: press play, or step with the arrows. The pose's 2σ ellipse
# (blue, at the car) swells through the first lap; each landmark appears with the ellipse
# of its first sighting, inherited from the pose; the red dashes are the measurements of
# the step. When the car re-sights the first landmarks, the pose ellipse and the ellipses
# of the whole map shrink together.

# %%
from slamedu.plotting.animation import ekf_animation, show

stepwise = se.EKFSLAM(loop_world.model(), record_map_at=range(loop_data.n_steps), progress=False).run(loop_data)
show(ekf_animation(stepwise, loop_data, max_frames=30, title="EKF-SLAM on the circuit"))

# %% [markdown]
# ## Uncertainty ellipses along the path
#
# On the seed world, the 2σ ellipses of the pose along the path tell the same story in
# space: they swell on the far side of the circle and shrink again near the start.

# %%
fig, ax = plt.subplots(figsize=(7.5, 7))
plot_world(data, ax=ax, rays=False, legend=False)
plot_estimate(est, ax=ax, ellipses_every=2, start_pose=data.start_pose)
finish_map(ax, "EKF-SLAM on the seed world (matched model), 2σ ellipses")
plt.show()

# %% [markdown]
# ## The covariance matrix: the landmarks become correlated
#
# Draw the correlation matrix $P_{ik} / \sqrt{P_{ii} P_{kk}}$ as an image (grey: landmarks
# not seen yet). At step 0 only landmark 1 is in the state, and it is almost perfectly
# correlated with the heading it was placed from (above 0.9 in absolute value): 20 m away, a
# heading error of 0.1 rad moves it by 2 m. Each new landmark inherits the pose's error,
# so landmarks placed from nearby poses are correlated with one another, and every update
# through the pose spreads that further. The map is not a list of independent points; it
# is one rigid-ish object whose *shape* is known better than its *place*.

# %%
corr0 = correlation_matrix(est.info["state_cov_at"][0])
print("step 0: correlation of landmark 1 (x, y) with the heading:", np.round(corr0[5:7, 2], 3))
fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
for ax, t in zip(axes, (0, 13, 39)):
    plot_covariance_image(ax, est.info["state_cov_at"][t], title=f"seed world, step {t}", colorbar=t == 39)
plt.tight_layout()
plt.show()

# %% [markdown]
# On the 30-landmark circuit the picture is bigger and the effect stronger: after the loop
# closure the landmarks' $x$ coordinates are clearly correlated with one another: about one
# half in absolute value on average, between landmarks up to 70 m apart (printed below). (The
# checkerboard comes from the alternating $x$ and $y$ entries.)

# %%
corr = correlation_matrix(loop.info["state_cov_at"][loop_data.n_steps - 1])
x_rows = 3 + 2 * np.flatnonzero(loop_data.landmark_observed)
off_diagonal = ~np.eye(len(x_rows), dtype=bool)
print(f"mean |correlation| between landmark x coordinates after the loop: "
      f"{np.abs(corr[np.ix_(x_rows, x_rows)][off_diagonal]).mean():.2f}")
seen_xy = loop_world.landmarks[loop_data.landmark_observed]
print(f"the farthest two of these landmarks are {np.linalg.norm(seen_xy[:, None] - seen_xy[None], axis=2).max():.0f} m apart")
fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
plot_covariance_image(axes[0], loop.info["state_cov_at"][before], title=f"circuit, step {before}", colorbar=False)
plot_covariance_image(axes[1], loop.info["state_cov_at"][loop_data.n_steps - 1], title="circuit, end")
plt.tight_layout()
plt.show()

# %% [markdown]
# ## Against dead reckoning
#
# Dead reckoning integrates the controls and ignores the sensor; lesson 2 showed it drifting
# by metres. The filter uses the same controls plus the range-bearing measurements. On the
# seed run its position error is about five times smaller:

# %%
rows = [se.metrics.summary(est, data), se.metrics.dead_reckoning_summary(data)]
print(se.metrics.format_table(rows))
ratio = rows[1]["pose_rmse"] / rows[0]["pose_rmse"]
print(f"\nposition RMSE: EKF {rows[0]['pose_rmse']:.2f} m, dead reckoning {rows[1]['pose_rmse']:.2f} m "
      f"(factor {ratio:.1f})")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(se.metrics.position_errors(est, data), label="EKF-SLAM (matched)")
ax.plot(np.linalg.norm(data.dead_reckoning[:, :2] - data.true_poses[:, :2], axis=1), label="dead reckoning")
ax.set_xlabel("step")
ax.set_ylabel("position error [m]")
ax.legend()
ax.set_title("Seed world: position error against the truth")
plt.show()

# %% [markdown]
# ## Is the filter honest? NEES and its chi-square band
#
# A filter reports an error *and* how unsure it is. The normalised estimation error
# squared, $\epsilon_t = e_t^\top P_t^{-1} e_t$ with $e_t$ the pose error, checks the two
# against each other: if the filter is consistent, $\epsilon_t \sim \chi^2_3$, mean 3. The
# average over $N$ independent runs, times $N$, is $\chi^2_{3N}$, which gives a band that a
# consistent filter's average stays inside 95% of the time.
#
# The seed notebook *assumed* a motion noise of 0.01 (m, m, rad) per step while simulating
# 0.1: ten times too small. We run 50 simulations of the seed world and compare four
# filters: the seed's overconfident model, the matched one, the matched one on a world
# whose every noise is ten times smaller, and the matched one on a world where only the
# motion noise is ten times smaller.

# %%
import dataclasses


def average_nees(world, model, n_runs=N_RUNS):
    runs = []
    for seed in range(n_runs):
        run_data = se.simulate(world, seed=seed)
        runs.append(se.metrics.pose_nees(se.EKFSLAM(model, progress=False).run(run_data), run_data))
    return np.mean(runs, axis=0)


quiet_world = dataclasses.replace(world, motion_noise=world.motion_noise * 0.01, obs_noise=world.obs_noise * 0.01)
smooth_world = dataclasses.replace(world, motion_noise=world.motion_noise * 0.01)
nees = {
    "seed model (motion sd 0.01 assumed, 0.1 true)": average_nees(world, world.model()),
    "matched model": average_nees(world, matched),
    "matched, all noise ÷10": average_nees(quiet_world, quiet_world.model(matched=True)),
    "matched, motion noise ÷10": average_nees(smooth_world, smooth_world.model(matched=True)),
}
lo, hi = se.metrics.chi2_band(3, N_RUNS)
print(f"95% band for the mean of {N_RUNS} runs: [{lo:.2f}, {hi:.2f}]")
for label, curve in nees.items():
    inside = (curve >= lo) & (curve <= hi)
    print(f"{label:48s} mean NEES {curve.mean():8.1f}   steps in band {inside.sum():2d}/40   "
          f"first 5 in band: {inside[:5].all()}")
seed_curve, matched_curve = nees["seed model (motion sd 0.01 assumed, 0.1 true)"], nees["matched model"]
print(f"seed model: smallest NEES {seed_curve.min():.0f}, {seed_curve.min() / hi:.0f} times the band's top")
seed_run = se.EKFSLAM(world.model(), progress=False).run(data)
print(f"seed model, first run: position sd at most {np.sqrt(seed_run.pose_covs[:, 0, 0] + seed_run.pose_covs[:, 1, 1]).max():.2f} m, "
      f"position error up to {se.metrics.position_errors(seed_run, data).max():.1f} m")
outside = np.flatnonzero((matched_curve < lo) | (matched_curve > hi))
print(f"matched model: first step outside the band {outside[0]}, first NEES above 10 at step "
      f"{np.flatnonzero(matched_curve > 10)[0]}, mean NEES over steps 10 to 39 {matched_curve[10:].mean():.1f}")
print(f"matched model, heading sd of the first run: at most {np.sqrt(est.pose_covs[:14, 2, 2]).max():.2f} rad "
      f"over steps 0 to 13 (prediction alone adds 0.1 rad per step in quadrature: 0.2 rad after 4 steps)")

fig, ax = plt.subplots(figsize=(11, 4.5))
for k, (label, curve) in enumerate(nees.items()):
    plot_nees(ax, curve, dof=3, n_runs=N_RUNS, label=label, band=k == 0)
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
plt.tight_layout()
ax.set_title(f"Pose NEES on the seed world, mean of {N_RUNS} runs")
plt.show()

# %% [markdown]
# What to notice:
#
# - **The seed's model is wildly overconfident**: its NEES is more than fifty times the top
#   of the band at every step. On the first run it believes its position to within half a
#   metre while it is off by more than 3 m, so every measurement looks like a shock and is
#   trusted too little against an imagined certainty. Getting $Q$ right matters more than
#   any algorithm.
# - **The matched model is consistent for the first five steps, then it is not**: it leaves
#   the band at step 5, passes 10 at step 11, and averages 46.6 over steps 10 to 39.
#   The noise is right; the *linearisation* is what breaks. The seed's heading noise is
#   0.1 rad per step, so the heading's sd would reach 0.2 rad after four steps of prediction
#   alone, and the filter's own heading sd reaches 0.18 rad in the first lap: $h$, $f$ and $g$
#   are visibly curved over that range. The Jacobians are taken at the estimate, not the
#   truth, and the sensor is precise (1 cm, 0.01 rad), so the filter trusts each linearised
#   measurement almost fully and its linearisation error is in no term of its model. It then
#   shrinks $P$ more than the data justify.
# - **The proof that it is linearisation**: with every noise ten times smaller (the same
#   ratios), the matched filter stays inside the band at all 40 steps; making only the
#   motion noise ten times smaller (the sensor unchanged) keeps it in band on at least 90%
#   of the steps (39 of 40). Lesson 1's linear Kalman filter sat inside its band at both of its noise
#   levels; an EKF is consistent only while the uncertainty is small compared with the
#   curvature of its models.
#
# This is the EKF's known weakness, and the reason later lessons turn to particles (which
# do not linearise the pose) and to smoothers (which relinearise the whole path at the end).
#
# ## What it costs
#
# Prediction is $O(M)$ and an update $O(M^2)$, so a step with $k$ measurements costs
# $O(kM^2)$: the cost grows with the square of the map (lesson 7 counts it). Written densely
# (the textbook version above, or filterpy's `ExtendedKalmanFilter` with the full Jacobians),
# each step costs $O(M^3)$.
# `benchmarks/bench_ekf.py` times both side by side; the step times of this run are in
# `est.info["step_times_s"]`:

# %%
print(f"seed world: {1e3 * np.median(est.info['step_times_s']):.2f} ms per step (median), "
      f"{est.runtime_s * 1e3:.1f} ms in all")

# %% [markdown]
# ## Summary
#
# - EKF-SLAM keeps one Gaussian over the pose and every landmark seen so far. Prediction
#   moves the pose block and the pose-landmark cross-covariances ($O(M)$); each measurement
#   updates everything through the gain ($O(M^2)$); a new landmark enters through the inverse
#   sensor model, correlated with the pose.
# - Uncertainty grows while the car drives and drops when it re-sights a landmark it mapped
#   while it was sure of itself: on the seed world from above 3 m to below 0.5 m, on the
#   circuit by more than a factor of five in a few steps. The map tightens with the pose.
# - The landmarks become correlated with one another (about one half on average on the
#   circuit): the filter knows the map's shape better than its position.
# - With the matched model its position error on the seed world is about five times smaller
#   than dead reckoning's.
# - NEES with its chi-square band tells an honest filter from an overconfident one. The
#   seed's assumed noise is far outside; even matched noise is inside only for the first
#   five steps, because large heading noise breaks the linearisation; ten times less noise
#   and it stays inside throughout.
# - `slamedu/textbook/ekf.py` is the filter as written on the board; `se.EKFSLAM` gives its
#   numbers (the largest difference on the seed run is printed above) by touching only the
#   blocks of $P$ that change.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells you what is
# right and what is wrong. `se.exercises.solution(3, "nis")` (and the other names) shows a
# worked solution when you are stuck. The state is ordered as in the lesson: pose
# $(x, y, \theta)$ first, then two entries per landmark.
#
# **1. The O(M) prediction.** Write `predict_covariance(cov, F, Q)` that returns the
# predicted joint covariance, touching only the pose rows and columns (no dense Jacobian).

# %%
from slamedu.exercises import lesson03


def predict_covariance(cov, F, Q):
    raise NotImplementedError  # your code here


lesson03.check_predict_covariance(predict_covariance)

# %% [markdown]
# **2. Adding a landmark.** Write `add_landmark(mean, cov, z, R)` that appends the landmark
# first seen as `z = (range, bearing)` from the pose `mean[:3]`, and returns the grown
# `(new_mean, new_cov)`. You may use `se.RangeBearingSensor().inverse(pose, z)` and
# `.inverse_jacobians(pose, z)`; the point is the covariance blocks.

# %%
def add_landmark(mean, cov, z, R):
    raise NotImplementedError  # your code here


lesson03.check_add_landmark(add_landmark)

# %% [markdown]
# **3. The [NIS](../docs/glossary.md#nis) of an innovation.** Write `nis(z, z_predicted, S)` that returns
# $y^\top S^{-1} y$ for the innovation $y = z - \hat z$, with the bearing wrapped.
# (A consistent filter's NIS follows $\chi^2_2$: mean 2.)

# %%
def nis(z, z_predicted, S):
    raise NotImplementedError  # your code here


lesson03.check_nis(nis)

# %% [markdown]
# **4. Capstone: EKF-SLAM end to end.** Write the whole filter, `ekf_slam(data, model)`: start
# from `data.start_pose` with zero covariance and a state with room for every landmark
# (`3 + 2 * data.n_landmarks` entries, landmark $j$ at rows $3 + 2j$ and $3 + 2j + 1$); at each
# step $t$ predict with `data.controls[t]`, update with every measurement
# (`data.observations_at(t)`) of a landmark seen before this step, then place each landmark new
# in this step from its first measurement and update with its other measurements of the step.
# Return the belief `(mu, P)` after every step, a list of $T$ pairs. Use the model's pieces:
# `model.motion.f`, `model.motion.jacobian_state`, `model.motion_noise`, `model.sensor.h`,
# `.jacobians`, `.residual` (the innovation with the bearing wrapped), `.inverse`,
# `.inverse_jacobians` and `model.obs_noise`. Write it yourself rather than calling
# `slamedu.textbook.ekf`. The checker runs it on a small world (25 steps, 8 landmarks, a
# sensor that sees all round) and compares every step with `se.EKFSLAM`; at the first step
# that differs it names the part (the prediction, which re-sighting, placing which landmark)
# and the quantity. `se.exercises.solution("capstone", "ekf_slam")` shows a worked loop.

# %%
from slamedu.exercises import capstone


def ekf_slam(data, model):
    raise NotImplementedError  # your code here


print("the capstone's world:", capstone.capstone_world()[0])
capstone.check_ekf_slam(ekf_slam)
