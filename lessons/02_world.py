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
# # Lesson 2 — The world
#
# A car drives among a few landmarks. It knows what it commanded (speed and
# steering) and it measures the range and bearing of the landmarks it can see.
# It does *not* know where it is, nor where the landmarks are. Every later
# lesson estimates both from the same data; this one builds that data and
# looks at it closely.
#
# **What you will learn**
#
# - the car's motion model and the range-bearing sensor model, as equations and as code;
# - how `slamedu` simulates a run, reproducing the 2017 seed notebook draw for draw;
# - why [dead reckoning](../docs/glossary.md#dead-reckoning) (trusting the controls alone) drifts, with the numbers;
# - what a single range-bearing measurement does, and does not, tell you;
# - least squares and the Gauss-Newton step, derived on a small problem: the negative log posterior as a
#   sum of squared residuals, the normal equations, the Laplace covariance, the factor graph;
# - how to check a Jacobian by finite differences (`se.check_jacobian`);
# - how an estimated path is scored: pose RMSE and the absolute trajectory error (ATE).

# %%
import inspect

import matplotlib.pyplot as plt
import numpy as np
from scipy import stats

import slamedu as se
from slamedu.plotting import (covariance_ellipse, finish_map, landmark_colors, plot_factor_graph, plot_landmarks,
                              plot_world, slam_graph)
from slamedu.textbook import gauss_newton

plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## The seed world
#
# The starting point of this course is a 2017 notebook that solved this problem
# with PyMC3. Its world is `se.scenarios.seed()`: four landmarks, a start pose,
# and forty identical controls. A `Scenario` holds everything the simulator
# needs, plus the model an estimator will be *told* to assume, which need not
# be the truth. We come back to that difference in lesson 5.

# %%
world = se.scenarios.seed()
print(world)
print("landmarks [m]:\n", world.landmarks)
print("start pose (x, y, heading):", world.start_pose)
print("first control (speed m/s, steering rad):", world.controls[0])
print("simulated noise sd: pose", np.sqrt(np.diag(world.motion_noise)), " range/bearing", np.sqrt(np.diag(world.obs_noise)))

# %% [markdown]
# ## How the car moves
#
# The state of the car at step $t$ is its pose $s_t = (x_t, y_t, \theta_t)$.
# The control $u_t = (v, \varphi)$ is a speed and a steering angle. The car
# travels $v\,\Delta t$ along its heading turned by the steering angle, and
# turns at a rate set by its wheelbase $b$:
#
# $$
# \begin{aligned}
# x_t &= x_{t-1} + v\,\Delta t\,\cos(\theta_{t-1} + \varphi) \\
# y_t &= y_{t-1} + v\,\Delta t\,\sin(\theta_{t-1} + \varphi) \\
# \theta_t &= \theta_{t-1} + \frac{v\,\Delta t}{b}\,\sin\varphi
# \end{aligned}
# $$
#
# The real car does not follow this exactly: each step adds a random
# perturbation $w_t \sim N(0, Q)$, here with standard deviation 0.1 m, 0.1 m
# and 0.1 rad. The model is `se.CarMotion`; it evaluates numpy arrays and
# torch tensors with the same formulas, for any batch of poses at once.

# %%
motion = world.motion
s0 = world.start_pose
u0 = world.controls[0]
s1 = motion.f(s0, u0)
print("one step from the start:", s1.round(4))
turn_per_step = u0[0] / motion.wheelbase * np.sin(u0[1])
lap = 2 * np.pi / turn_per_step
print(f"turn per step: {turn_per_step:.4f} rad, so a full circle takes {lap:.1f} steps; "
      f"{len(world.controls)} steps are {len(world.controls) / lap:.1f} laps")

# %% [markdown]
# With constant controls the noise-free car drives a circle, one lap every
# 16.1 steps. The forty steps of the run are about two and a half laps (2.5).
#
# ## What the sensor sees
#
# The sensor measures the range and bearing of a landmark $m = (m_x, m_y)$
# relative to the car:
#
# $$
# r = \sqrt{\Delta_x^2 + \Delta_y^2}, \qquad
# \beta = \operatorname{wrap}\big(\operatorname{atan2}(\Delta_y, \Delta_x) - \theta\big),
# \qquad (\Delta_x, \Delta_y) = m - (x, y),
# $$
#
# plus noise $N(0, R)$ with 0.01 m and 0.01 rad standard deviation. It sees a
# landmark only between 1 m and 50 m and within $\pm 0.3\pi$ (±54°) of its
# heading. Angles are always wrapped to $[-\pi, \pi)$: a bearing of $3.2$ rad
# is the same direction as $3.2 - 2\pi = -3.08$ rad, and every difference of
# angles in this course is wrapped before it is used.

# %%
sensor = world.sensor
z = sensor.h(s0, world.landmarks)
seen = sensor.visible(s0, world.landmarks)
for j, (zj, ok) in enumerate(zip(z, seen)):
    print(f"landmark {j}: range {zj[0]:6.2f} m, bearing {np.degrees(zj[1]):7.1f} deg, visible: {ok}")

# %%
fig, ax = plt.subplots(figsize=(6.5, 5.5))
reach = np.linspace(sensor.min_bearing, sensor.max_bearing, 50) + s0[2]
wedge = np.vstack([s0[:2], s0[:2] + sensor.max_range * np.column_stack([np.cos(reach), np.sin(reach)]), s0[:2]])
ax.fill(wedge[:, 0], wedge[:, 1], color="tab:orange", alpha=0.15, label="field of view (1-50 m, ±54°)")
ax.quiver(*s0[:2], np.cos(s0[2]), np.sin(s0[2]), angles="xy", scale=0.25, scale_units="xy", color="k", label="car heading")
plot_landmarks(world.landmarks, ax)
for j in np.flatnonzero(seen):
    ax.plot(*np.column_stack([s0[:2], world.landmarks[j]]), "r--", lw=1)
ax.plot([], [], "r--", label="visible landmark")
finish_map(ax, "What the car can see from its start pose")
plt.show()

# %% [markdown]
# From the start only the landmark at (20, 0) is in view: the one behind
# the car and the ones far to the side are outside the ±54° cone.
#
# ## Simulating a run
#
# `se.simulate(world, seed=0)` drives the car with noise and records what the
# sensor reports. On the seed world it replays the 2017 notebook exactly: the
# same `RandomState(0)`, three normal draws for the motion noise of each step,
# then two (range, bearing) for each visible landmark in index order. The
# result is a `Dataset`: the controls, the observations as flat arrays in
# time order, the truth, and *dead reckoning*, the path the controls alone
# predict.

# %%
data = se.simulate(world, seed=0)
print(data)
per_step = np.bincount(data.obs_step, minlength=data.n_steps)
print("observations per step:", per_step)
print(f"at most {per_step.max()} landmarks in one step; no landmark at steps {np.flatnonzero(per_step == 0).tolist()}")
print("first five observations (step, landmark, range, bearing):")
for k in range(5):
    print(f"  {data.obs_step[k]:2d}  {data.obs_landmark[k]}  {data.obs_z[k, 0]:7.3f}  {data.obs_z[k, 1]:+.4f}")

# %%
fig, ax = plt.subplots(figsize=(9, 6.5))
plot_world(data, ax, title="The seed world: truth, dead reckoning and every measurement", legend=False)
ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# **Try it.** In a live notebook (`make lab`) the sliders below re-simulate the seed world with
# other noise levels: the standard deviation of the motion noise per step (the same for x, y
# and heading, 0.1 in the seed) and of the sensor noise (0.01 in the seed). Watch how fast the
# true path leaves dead reckoning as the motion noise grows. On the website the figure above
# stands for them.

# %%
from dataclasses import replace

from slamedu.interactive import sliders


def draw_world(motion_sd=0.1, sensor_sd=0.01):
    noisy = replace(world, motion_noise=np.eye(3) * motion_sd**2, obs_noise=np.eye(2) * sensor_sd**2)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    plot_world(se.simulate(noisy, seed=0), ax, title=f"motion sd {motion_sd:.2f}, sensor sd {sensor_sd:.3f}")
    plt.show()


sliders(draw_world, motion_sd=(0.01, 0.5, 0.1, 0.01), sensor_sd=(0.001, 0.2, 0.01, 0.001))  # variances must be > 0

# %% [markdown]
# This is the seed notebook's first figure. The car sees only one or two
# landmarks at a time, and at step 6 none at all. The grey dead-reckoning path goes
# round the same circle again and again; the true path (black) spirals
# away from it.
#
# ## Why dead reckoning drifts
#
# Dead reckoning integrates the controls and ignores the noise. The
# position noise of each step only adds up like a random walk. The heading
# noise does more damage, because a heading error turns *all of the path
# that follows*. After $t$ steps the heading error has standard deviation
# $\sigma_\theta\sqrt{t}$, and a heading error $\delta\theta$ displaces a
# point $d$ metres further along the path by about $d\,\delta\theta$. At 5 m
# per step a heading error of a tenth of a radian costs half a metre on
# every later step.

# %%
drift = np.linalg.norm(data.dead_reckoning[:, :2] - data.true_poses[:, :2], axis=1)
heading_error = se.wrap_angle(data.dead_reckoning[:, 2] - data.true_poses[:, 2])
worst = drift.argmax()
later_best = worst + drift[worst:].argmin()
print(f"this run: dead reckoning is {drift[9]:.1f} m off after 10 steps, {drift[worst]:.1f} m at worst "
      f"(after {worst + 1} steps), back to {drift[later_best]:.1f} m after {later_best + 1} steps, "
      f"{drift[-1]:.1f} m at the end")

n_runs = 300
runs = [se.simulate(world, seed=s) for s in range(n_runs)]
head_rms = np.sqrt(np.mean([se.wrap_angle(r.dead_reckoning[:, 2] - r.true_poses[:, 2]) ** 2 for r in runs], axis=0))
pos_rms = np.sqrt(np.mean([np.sum((r.dead_reckoning[:, :2] - r.true_poses[:, :2]) ** 2, 1) for r in runs], axis=0))
steps = np.arange(1, data.n_steps + 1)
theory = np.sqrt(world.motion_noise[2, 2] * steps)
print(f"over {n_runs} runs: heading error RMS after 40 steps is {head_rms[-1]:.3f} rad; the random walk predicts "
      f"0.1 * sqrt(40) = {theory[-1]:.3f} rad")
print(f"heading error RMS after 10 steps: {head_rms[9]:.3f} rad; largest departure from 0.1 sqrt(t) "
      f"over the 40 steps: {np.max(np.abs(head_rms / theory - 1)):.0%}")
print(f"position error RMS after 10 steps: {pos_rms[9]:.1f} m; the position noise alone (a random walk) "
      f"would leave sqrt(2 * 0.01 * 10) = {np.sqrt(2 * world.motion_noise[0, 0] * 10):.2f} m")
print(f"position error RMS after 10, 20, 30, 40 steps: {np.round(pos_rms[[9, 19, 29, 39]], 1).tolist()} m; "
      f"it changes by {pos_rms[18] - pos_rms[12]:+.2f} m from 13 to 19 steps and by "
      f"{pos_rms[34] - pos_rms[28]:+.2f} m from 29 to 35; its smallest value after the first lap (16 steps) "
      f"is {pos_rms[15:].min():.1f} m")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
ax1.plot(steps, head_rms, "o-", ms=3, label=f"RMS over {n_runs} runs")
ax1.plot(steps, theory, "k--", label=r"random walk $0.1\sqrt{t}$")
ax1.set(xlabel="steps driven t", ylabel="heading error [rad]", title="Heading error of dead reckoning")
ax1.legend()
ax2.plot(steps, pos_rms, "o-", ms=3, color="tab:green", label=f"RMS over {n_runs} runs")
ax2.plot(steps, drift, "-", color="0.5", label="this run (seed 0)")
ax2.set(xlabel="steps driven t", ylabel="position error [m]", title="Position error of dead reckoning")
ax2.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# The heading error grows as the random walk predicts: over the 300 runs its RMS stays within
# 8 % of $0.1\sqrt{t}$ at every step (0.679 against 0.632 rad after forty steps). The position
# error grows much faster than a random walk at first: the position noise alone would leave
# 0.45 m after ten steps, and the RMS over the runs is already 6.2 m. That is the heading
# error's doing.
#
# On the seed run (grey) the error does not simply grow: it reaches 18.3 m after 26 steps and
# falls back to 3.5 m after 38, because a heading error rotates the circle the car drives about
# its current point, so the error swings back and forth as the laps go by. Averaged over the runs
# (green) the swings fall at different times, and the RMS grows in stages: it barely moves
# between 13 and 19 steps (+0.03 m) and between 29 and 35 (−0.08 m), once a lap, and reaches
# 11.8 m after forty steps. After the first lap it never falls below 7.1 m. No amount of care in
# integrating the controls fixes this: only measurements of something fixed in the world can.
#
# ## What one measurement tells you
#
# A measurement $z = (r, \beta)$ is two numbers, and it involves five
# unknowns: the pose (three) and the landmark (two). So one measurement can
# pin down neither.
#
# *If the landmark is known*, the car must be on a circle of radius $r$
# around it, and at each point of that circle the bearing fixes the heading:
# one measurement removes two of the pose's three degrees of freedom, and a
# whole circle of poses remains.

# %%
j = 1                                   # landmark 1, at (20, 0)
landmark = world.landmarks[j]


def plot_one_landmark(ax, label):
    """Landmark j as a star in its colour of the world map, numbered as there."""
    ax.scatter(*landmark, marker="*", s=180, color=landmark_colors(world.n_landmarks)[j], edgecolors="k",
               linewidths=0.5, zorder=5, label=label)
    ax.annotate(str(j), landmark, xytext=(5, 5), textcoords="offset points", fontsize=8, zorder=7)


true_pose = data.true_poses[0]
r, bearing = sensor.h(true_pose, landmark)
around = np.linspace(-np.pi, np.pi, 24, endpoint=False)
positions = landmark + r * np.column_stack([np.cos(around), np.sin(around)])
headings = np.arctan2(landmark[1] - positions[:, 1], landmark[0] - positions[:, 0]) - bearing

fig, ax = plt.subplots(figsize=(8.5, 6))
ax.quiver(positions[:, 0], positions[:, 1], np.cos(headings), np.sin(headings), angles="xy", color="tab:blue",
          scale=0.4, scale_units="xy", width=0.004, label="poses that explain the measurement")
ax.quiver(*true_pose[:2], np.cos(true_pose[2]), np.sin(true_pose[2]), angles="xy", color="k", scale=0.4,
          scale_units="xy", width=0.006, label="true pose")
plot_one_landmark(ax, "the known landmark")
finish_map(ax, f"One measurement: r = {r:.2f} m, bearing = {np.degrees(bearing):.1f}°", legend=False)
ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# *If the pose is known*, the landmark follows from the **inverse sensor
# model**, $m = (x + r\cos(\theta + \beta),\ y + r\sin(\theta + \beta))$,
# which is how every estimator in this course places a landmark the first
# time it sees it. Its uncertainty is the measurement noise pushed through
# the inverse model, $G_z R G_z^\top$ with $G_z = \partial m / \partial z$.
# Range noise moves the landmark along the ray; bearing noise moves it across
# the ray by $r\,\sigma_\beta$. The further away the landmark, the wider it gets.
#
# The pose is never really known, though. With the pose uncertain as well,
# the inverse model's pose Jacobian $G_s$ adds $G_s P G_s^\top$. Below, a
# heading uncertainty of 0.3 rad (what dead reckoning has after about ten
# steps) smears the landmark over a long arc: a banana that a Gaussian
# ellipse (the linearisation every EKF makes) describes only roughly.

# %%
rng = np.random.default_rng(0)
z_true = sensor.h(true_pose, landmark)
g_pose, g_z = sensor.inverse_jacobians(true_pose, z_true)
lateral = z_true[0] * np.sqrt(world.obs_noise[1, 1])
radial = np.sqrt(world.obs_noise[0, 0])
print(f"pose known: sd along the ray {radial:.3f} m, across it {lateral:.3f} m "
      f"({lateral / radial:.0f} times wider across)")

pose_cov = np.diag([0.5, 0.5, 0.3]) ** 2
n_samples = 2000
poses = true_pose + rng.multivariate_normal(np.zeros(3), pose_cov, n_samples)
zs = z_true + rng.multivariate_normal(np.zeros(2), world.obs_noise, n_samples)
samples = sensor.inverse(poses, zs)
linearised = g_pose @ pose_cov @ g_pose.T + g_z @ world.obs_noise @ g_z.T

fig, ax = plt.subplots(figsize=(6.5, 6))
ax.scatter(samples[:, 0], samples[:, 1], s=2, alpha=0.3, color="tab:purple", label="landmark samples (exact)")
covariance_ellipse(ax, sensor.inverse(true_pose, z_true), linearised, 2.0, color="k", lw=1.5)
ax.plot([], [], "k-", label="2σ ellipse of the linearisation")
plot_one_landmark(ax, "true landmark")
ax.plot(*true_pose[:2], "ks", label="true pose")
finish_map(ax, "Where is the landmark, if the pose is uncertain?")
plt.show()
inside = np.einsum("ni,ij,nj->n", samples - landmark, np.linalg.inv(linearised), samples - landmark) <= 4.0
print(f"the 2σ ellipse of a Gaussian holds 1 - exp(-2) = {1 - np.exp(-2):.0%} of its samples; "
      f"this one holds {inside.mean():.0%}")
axis_sd, axes_ = np.linalg.eigh(linearised)                # minor axis first, then major
offsets = (samples - landmark) @ axes_ / np.sqrt(axis_sd)  # in units of the ellipse's own sd
towards_car = (samples - landmark) @ (true_pose[:2] - landmark) > 0
print(f"spread of the samples in units of the ellipse's sd: {offsets[:, 1].std():.2f} along its long axis, "
      f"{offsets[:, 0].std():.2f} across it; of the samples outside it, {towards_car[~inside].mean():.0%} "
      f"lie on the car's side")

# %% [markdown]
# With the pose known the landmark's sd is 0.155 m across the ray and 0.010 m along it, 15 times
# narrower. With the pose uncertain, the ellipse holds 68 % of the samples where a Gaussian's 2σ
# ellipse holds 86 %. Along the arc the linearisation has the spread right (0.96 of its own sd);
# what it misses is the bend. The heading swings the ray about the car, so the samples lie on an arc of radius $r$ around it, and
# the ellipse is only that arc's tangent: across the ellipse the samples spread 2.11 times wider
# than it says, and 97 % of those that fall outside it lie on the car's side, where the arc curves.
#
# ## Many measurements: least squares
#
# One measurement leaves a circle of poses. Suppose instead that the car stops after ten steps
# and turns its sensor to each of the four landmarks in turn, whose positions we know. That is
# eight numbers about three unknowns: now the pose is over-determined, and because of the noise
# no pose explains all eight exactly. Which pose is best?
#
# Bayes answers. With a flat prior on the pose $s$, the posterior is the likelihood of the
# measurements, $p(s \mid z) \propto \prod_k N\big(z_k;\ h(s, m_k),\ R\big)$, and its negative
# logarithm is, up to a constant, half a sum of squares:
#
# $$
# -\log p(s \mid z) = \tfrac12 \sum_k \big(h(s, m_k) - z_k\big)^\top R^{-1} \big(h(s, m_k) - z_k\big)
# = \tfrac12 \lVert r(s) \rVert^2, \qquad r_k(s) = L^{-1}\big(h(s, m_k) - z_k\big),\quad LL^\top = R,
# $$
#
# with the bearing difference wrapped. Each $r_k$ is a **whitened residual**, an error in units
# of its own standard deviation (lesson 1), and the most probable pose minimises the sum of their
# squares: a **least-squares** problem, weighted by the inverse noise. In lesson 1 the residuals
# were linear in the unknowns and one linear solve found the minimum. Here $h$ bends (a square
# root, an atan2), so we **linearise** at the current guess $s$,
#
# $$
# r(s + \delta) \approx r(s) + J\,\delta, \qquad J = \frac{\partial r}{\partial s}
# = \begin{pmatrix} L^{-1} H_1 \\ \vdots \\ L^{-1} H_4 \end{pmatrix}, \quad H_k = \frac{\partial h(s, m_k)}{\partial s},
# $$
#
# and minimise the quadratic $\tfrac12 \lVert r + J\delta \rVert^2$ over the step $\delta$. Its
# gradient $J^\top (r + J\delta)$ vanishes where
#
# $$
# J^\top J\, \delta = -J^\top r \qquad \text{(the normal equations)},
# $$
#
# then $s \leftarrow s + \delta$, and repeat. That is **[Gauss-Newton](../docs/glossary.md#gauss-newton)**: one linear least-squares
# solve per iteration, at a new point each time. Here are the residuals and their Jacobian:

# %%
stop = 9                                                # the pose after ten steps
true_stop = data.true_poses[stop]
rng = np.random.default_rng(1)
z_all = sensor.h(true_stop, world.landmarks) + rng.multivariate_normal(np.zeros(2), world.obs_noise, world.n_landmarks)
whiten = np.linalg.inv(np.linalg.cholesky(world.obs_noise))   # L^-1


def errors(pose):
    """h(s, m_k) - z_k for the four landmarks, stacked (8,): bearings wrapped."""
    return -sensor.residual(z_all, sensor.h(pose, world.landmarks)).ravel()


def error_jacobian(pose):
    """d errors / d pose (8, 3): the sensor's pose Jacobians H_k, stacked."""
    return sensor.jacobians(pose, world.landmarks)[0].reshape(-1, 3)


def residuals_and_jacobian(pose):
    """The whitened residuals r (8,) and J = dr/ds (8, 3)."""
    r = errors(pose).reshape(-1, 2) @ whiten.T
    J = np.einsum("ij,kjl->kil", whiten, sensor.jacobians(pose, world.landmarks)[0])
    return r.ravel(), J.reshape(-1, 3)


# %% [markdown]
# ### Check the Jacobian before you trust it
#
# A sign slip in a hand-derived Jacobian does not crash anything: Gauss-Newton (or an EKF) just
# converges slowly, to the wrong place, or not at all. So check every Jacobian against finite
# differences first. `se.check_jacobian(f, x, jacobian)` compares it, column by column, with the
# central difference $\big(f(x + \varepsilon e_i) - f(x - \varepsilon e_i)\big) / 2\varepsilon$
# and names the largest difference. The bearings are angles: near $\pm\pi$ a step of
# $\varepsilon$ can read as a jump of $2\pi$, so their differences are wrapped (`angle_outputs`,
# the outputs 1, 3, 5, 7 here). We check the errors' Jacobian, before whitening, since a whitened
# bearing is no longer an angle. A right Jacobian agrees to rounding; one with the classic slip,
# $\partial\beta/\partial\theta = +1$ instead of $-1$, is caught and located:

# %%
start = data.dead_reckoning[stop]
bearings = (1, 3, 5, 7)
print(se.check_jacobian(errors, start, error_jacobian, angle_outputs=bearings))
slipped = error_jacobian(start)
slipped[bearings, 2] = 1.0
print(se.check_jacobian(errors, start, slipped, angle_outputs=bearings))

# %% [markdown]
# ### Gauss-Newton, iteration by iteration
#
# We start from where dead reckoning puts the car after ten steps, 4.1 m from the truth
# (printed above), and iterate:

# %%
pose = start.copy()
print(f"start: {np.round(pose, 3)}, {np.linalg.norm(pose[:2] - true_stop[:2]):.2f} m from the truth")
costs, path = [], [pose.copy()]
for iteration in range(1, 8):
    r, J = residuals_and_jacobian(pose)
    step = np.linalg.solve(J.T @ J, -J.T @ r)            # the normal equations
    costs.append(0.5 * r @ r)
    print(f"iteration {iteration}: cost ½‖r‖² = {costs[-1]:14,.4f}, step {np.abs(step).max():.1e}")
    pose = pose + step
    pose[2] = se.wrap_angle(pose[2])
    path.append(pose.copy())
    if np.abs(step).max() < 1e-9:
        break
r, J = residuals_and_jacobian(pose)
print(f"minimum: {np.round(pose, 3)}, cost {0.5 * r @ r:.4f}, {np.linalg.norm(pose[:2] - true_stop[:2]):.3f} m "
      f"from the truth")
low, high = 0.5 * stats.chi2.ppf([0.05, 0.95], 8 - 3)
print(f"noise alone leaves a minimum cost of ½χ² with 8 - 3 = 5 degrees of freedom: mean 2.5, "
      f"90 % of draws between {low:.2f} and {high:.2f}")

path = np.array(path)
circle = np.linspace(-np.pi, np.pi, 400)
fig, axs = plt.subplots(1, 2, figsize=(12, 5.2))
for ax, half_width in zip(axs, (None, 3.0)):
    for k, (m_k, z_k) in enumerate(zip(world.landmarks, z_all)):   # each range: "the car is on this circle"
        ax.plot(m_k[0] + z_k[0] * np.cos(circle), m_k[1] + z_k[0] * np.sin(circle), "--", lw=0.8,
                color=landmark_colors(world.n_landmarks)[k])
    ax.plot(*true_stop[:2], "s", ms=11, mfc="none", mec="k", mew=1.5, label="true pose")
    ax.plot(path[:, 0], path[:, 1], "o-", color="tab:blue", ms=5, zorder=3, label="Gauss-Newton iterates")
    ax.plot(*path[0, :2], "o", color="0.5", ms=8, zorder=3, label="start (dead reckoning)")
    if half_width is None:
        plot_landmarks(world.landmarks, ax)
        finish_map(ax, "Four measured ranges: four circles", legend=False)
    else:
        for i, point in enumerate(path[:3]):
            ax.annotate(f"{i}", point[:2], xytext=(6, 4), textcoords="offset points", fontsize=9)
        centre = (path[0, :2] + true_stop[:2]) / 2
        ax.set(xlim=(centre[0] - half_width, centre[0] + half_width),
               ylim=(centre[1] - half_width, centre[1] + half_width))
        finish_map(ax, "Zoomed: the start (0) and the first two steps", legend=False)
axs[0].plot([], [], "k--", lw=0.8, label="measured range about each landmark")
axs[0].legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), fontsize="small", frameon=False, ncol=2)
fig.tight_layout()
plt.show()
print(f"after the first step the car is {np.linalg.norm(path[1, :2] - true_stop[:2]):.2f} m from the truth, "
      f"after the second {np.linalg.norm(path[2, :2] - true_stop[:2]):.3f} m")

# %% [markdown]
# Each measured range puts the car on a circle about its landmark, and the four circles cross near
# the true pose: that crossing is what the least-squares minimum finds (the bearings fix the
# heading). The first step, one linear solve, already jumps from 4.14 m off to 0.25 m; the second
# to 0.008 m. The cost falls from 158,195 to 1.445 after two steps and to 1.444 after three, and then stops
# changing. The steps shrink from 3.9 m to 0.19, $2.6\times10^{-4}$ and $1.9\times10^{-8}$: each
# about the square of the one before or smaller, until rounding stops it near $10^{-12}$. That is
# how Gauss-Newton behaves near a minimum where the linearisation is good and the residuals are
# small. The minimum is not zero,
# nor should it be: eight noisy numbers fitted with three unknowns leave five degrees of freedom
# of noise, and 1.444 is well inside the range (0.57 to 5.54) that noise alone leaves.
#
# ### How sure: the Laplace covariance
#
# Near the minimum $\hat s$ the negative log posterior is the quadratic
# $\tfrac12 \lVert r(\hat s) \rVert^2 + \tfrac12 \delta^\top J^\top J\, \delta$ (the gradient
# vanishes there): the exponent of a Gaussian with covariance
#
# $$
# \Sigma = (J^\top J)^{-1},
# $$
#
# $J$ taken at the minimum. This is the **[Laplace approximation](../docs/glossary.md#laplace)**, and $J^\top J$ is the
# **information matrix** of lesson 1. Is it right here? We repeat the experiment with 500 fresh
# draws of the noise, solve each, and compare the spread of the answers with $\Sigma$:

# %%
laplace_sd = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
solutions = []
for _ in range(500):
    z_all = sensor.h(true_stop, world.landmarks) + rng.multivariate_normal(np.zeros(2), world.obs_noise,
                                                                           world.n_landmarks)
    guess = true_stop.copy()
    for _ in range(6):
        r_k, J_k = residuals_and_jacobian(guess)
        guess = guess + np.linalg.solve(J_k.T @ J_k, -J_k.T @ r_k)
    solutions.append(guess)
spread = np.array(solutions) - true_stop
spread[:, 2] = se.wrap_angle(spread[:, 2])
print("sd of x [m], y [m], heading [rad]")
print(f"  Laplace (JᵀJ)⁻¹:           {np.round(laplace_sd, 4)}")
print(f"  spread over 500 solutions: {np.round(spread.std(axis=0), 4)}")
print(f"  ratio: {np.round(laplace_sd / spread.std(axis=0), 2)}, largest disagreement "
      f"{np.abs(laplace_sd / spread.std(axis=0) - 1).max():.1%}; a sd from 500 draws is itself uncertain "
      f"by about 1/sqrt(2 × 499) = {1 / np.sqrt(2 * 499):.1%}")

# %% [markdown]
# The two agree to within 3.9 %, about what 500 draws can resolve (a standard deviation
# estimated from them is itself uncertain by 3.2 %): with four landmarks all round and
# centimetre noise the problem is nearly linear over the spread of its answers, and the Laplace Gaussian describes it. Compare the banana above,
# where a 0.3 rad heading uncertainty bent the problem far beyond its linearisation.
#
# ## The whole run: a factor graph, and the textbook loop
#
# SLAM is the same problem with every pose and every landmark unknown. The negative log posterior
# has one squared term per **factor**: a motion factor
# $\lVert s_t - f(s_{t-1}, u_t) \rVert^2_Q$ between consecutive poses, a measurement factor
# $\lVert h(s_{t_k}, m_{j_k}) - z_k \rVert^2_R$ for each observation, and a weak prior on each
# landmark ($s_{-1}$ is the known start pose, so the first motion factor acts as a prior on $s_0$):
#
# $$
# -\log p(S, M \mid Z, U) = \tfrac12 \sum_t \lVert s_t - f(s_{t-1}, u_t) \rVert^2_Q
# + \tfrac12 \sum_k \lVert h(s_{t_k}, m_{j_k}) - z_k \rVert^2_R
# + \tfrac12 \sum_j \lVert m_j - \mu_0 \rVert^2_{\sigma_0^2 I} + \text{const}.
# $$
#
# Still half a sum of squared whitened residuals, and still solved by the normal equations, now
# with one column of $J$ per unknown. The **[factor graph](../docs/glossary.md#factor-graph)** draws which unknowns each term ties: on
# the left the pose we just found (a known landmark is an unknown with a prior so tight it does
# not move), on the right the first eight steps of the seed run, with the landmarks they see.

# %%
ring = {"$s$": (0.0, 0.0)} | {f"$m_{{{k}}}$": (3.0 * k - 4.5, 2.6) for k in range(world.n_landmarks)}
one_pose = [("measurement", ["$s$", f"$m_{{{k}}}$"]) for k in range(world.n_landmarks)]
one_pose += [("prior", [f"$m_{{{k}}}$"]) for k in range(world.n_landmarks)]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 3.2), gridspec_kw={"width_ratios": [1, 2.2]})
plot_factor_graph(ring, one_pose, ax=ax1, title="one pose, four known landmarks")
variables, factors = slam_graph(data, n_steps=8)
factors += [("prior", [name]) for name in variables if name.startswith("$m")]   # the weak landmark priors
plot_factor_graph(variables, factors, ax=ax2, title="SLAM: the first eight steps of the seed run")
ax1.get_legend().remove()
fig.tight_layout()
plt.show()
n_unknowns = 3 * data.n_steps + 2 * data.n_landmarks
print(f"the seed run: {n_unknowns} unknowns (3 × {data.n_steps} pose numbers, 2 × {data.n_landmarks} landmark "
      f"numbers), {3 * data.n_steps + 2 * data.n_obs + 2 * data.n_landmarks} whitened residuals")
model = world.model(matched=True)            # the simulation's own noise: the model is right
_, J_run = gauss_newton.residuals_and_jacobian(gauss_newton.initial_guess(data, model), data, model)
print(f"J is {J_run.shape[0]} × {J_run.shape[1]}: {np.mean(J_run != 0):.1%} of its entries are non-zero, "
      f"{np.mean(J_run.T @ J_run != 0):.1%} of those of JᵀJ")

# %% [markdown]
# A pose touches only its neighbours and the landmarks it sees, so most entries of $J$ and of
# $J^\top J$ are zero (only 2.6 % and 8.2 % are not): the sparsity that lessons 5 to 7 exploit.
# `slamedu.textbook.gauss_newton` is the loop above on the whole run, written as on the board: the residuals and $J$ built factor
# by factor into dense arrays, the normal equations solved, the full step taken.

# %%
print(inspect.getsource(gauss_newton.gauss_newton))

# %%
poses, landmarks_hat, iterations = gauss_newton.gauss_newton(data, model)
fast = se.GaussNewtonSmoother(model, tolerance=1e-13, gradient_tolerance=1e-7, progress=False).run(data)
print(f"textbook Gauss-Newton: {iterations} iterations, converged")
print(f"GaussNewtonSmoother:   {fast.info['iterations']} iterations, converged: {fast.info['converged']}")
print(f"largest difference: {np.abs(poses[:, :2] - fast.poses[:, :2]).max():.1e} m in the poses, "
      f"{np.abs(landmarks_hat - fast.landmarks).max():.1e} m in the landmarks")

# %% [markdown]
# The textbook loop took 40 iterations, every one a full step. `se.GaussNewtonSmoother`, the fast
# version (lesson 1 ran it on the linear world; lessons 5 to 9 run it on SLAM), minimises the same
# objective: it builds $J$ sparse, factorises $J^\top J$ on its structure, and controls each step
# with a trust region, so that it also converges from a far start; here it took 26 iterations. It
# reaches the same optimum, here to about a micrometre (the printed differences), and
# `tests/textbook/test_textbook_gauss_newton.py` proves it on another world. When a later lesson calls
# the Gauss-Newton smoother "the [MAP](../docs/glossary.md#map-estimate)", this is what it means: the minimum of this sum of
# squares; its Laplace covariance is $(J^\top J)^{-1}$ at that minimum.
#
# Why forty iterations, when one pose took five? Watch the cost and the step, and look at the
# direction in which $J^\top J$ is weakest (its eigenvector of the smallest eigenvalue), against
# the whole estimate, path and map, turned about the start:

# %%
x, sizes = gauss_newton.initial_guess(data, model), []
for iteration in range(1, iterations + 1):
    r, J = gauss_newton.residuals_and_jacobian(x, data, model)
    step = np.linalg.solve(J.T @ J, -J.T @ r)
    sizes.append(np.abs(step).max())
    if iteration in (1, 5, 10, 20, 30, iterations):
        print(f"iteration {iteration:2d}: cost {0.5 * r @ r:14,.4f}, step {sizes[-1]:.1e}")
    x = x + step
print(f"from iteration 20 to 40 each step is {(sizes[-1] / sizes[19]) ** (1 / (iterations - 20)):.2f} times the one before")
eigenvalues, eigenvectors = np.linalg.eigh(J.T @ J)
points = np.vstack([poses[:, :2], landmarks_hat]) - data.start_pose[:2]
turn = np.column_stack([-points[:, 1], points[:, 0]])             # d(point)/d(angle) of a turn about the start
turn = np.concatenate([np.column_stack([turn[:data.n_steps], np.ones(data.n_steps)]).ravel(),
                       turn[data.n_steps:].ravel()])
print(f"eigenvalues of JᵀJ: smallest {eigenvalues[0]:.4f}, largest {eigenvalues[-1]:,.0f}; "
      f"|cos| between the weakest direction and a turn about the start: "
      f"{abs(eigenvectors[:, 0] @ turn) / np.linalg.norm(turn):.2f}")


def gradient(x):
    r, J = gauss_newton.residuals_and_jacobian(x, data, model)
    return J.T @ r


eps = 1e-5                                  # the true Hessian: central differences of the gradient Jᵀr
hessian = np.column_stack([(gradient(x + eps * e) - gradient(x - eps * e)) / (2 * eps) for e in np.eye(x.size)])
hessian = (hessian + hessian.T) / 2
rate = np.abs(np.linalg.eigvals(np.linalg.solve(J.T @ J, hessian - J.T @ J))).max()
print(f"smallest eigenvalue: JᵀJ {eigenvalues[0]:.4f}, the true Hessian {np.linalg.eigvalsh(hessian)[0]:.4f}; "
      f"the rate this predicts, the largest |eigenvalue| of (JᵀJ)⁻¹(Hessian − JᵀJ): {rate:.2f}")

# %% [markdown]
# The cost has stopped changing by iteration 10 (44.5164, then 44.5163); the last thirty
# iterations only polish the estimate, by steps that shrink by a constant factor, 0.52 each time,
# instead of squaring: **linear** convergence, where the one-pose problem converged
# quadratically. Two things meet here. The problem has a nearly flat direction: $J^\top J$'s
# smallest eigenvalue is 0.0083 against a largest of 145,003, and its direction is nearly
# (|cos| 0.95) the whole estimate, path and map, turned about the start, which changes no
# measurement and no motion step but the first. And Gauss-Newton's $J^\top J$ is not the whole
# curvature of the cost: it drops the residuals' second derivatives, weighted by the residuals,
# which are not zero here (the cost is 44.5, against 1.444 for the one pose). The dropped part is
# small, but along the flat direction so is everything: there the true Hessian $H$ (the cost's
# second derivatives, by central differences of its gradient $J^\top r$) has its smallest
# eigenvalue 0.0067 where $J^\top J$ says 0.0083, and each step misses by a fixed fraction.
# Theory predicts the fraction, the largest eigenvalue of $(J^\top J)^{-1}(H - J^\top J)$ in
# size: 0.52, as measured. The same flat direction is why the next section needs two error
# measures.
#
# ## How far off? Pose RMSE and ATE
#
# The comparison tables of the later lessons score each estimated path with two numbers.
#
# - **Pose RMSE**: the root mean square, over the steps, of the distance between the estimated and
#   the true position, $\sqrt{\tfrac1T \sum_t \lVert \hat p_t - p_t \rVert^2}$.
# - **[ATE](../docs/glossary.md#ate)**, the absolute trajectory error (Sturm et al., 2012): the same RMSE after the best
#   rigid alignment of the whole path, $\min_{R, t} \sqrt{\tfrac1T \sum_t \lVert R\hat p_t + t - p_t
#   \rVert^2}$ over rotations $R$ and translations $t$ (no scaling); `se.metrics.ate`.
#
# Why both? The data tie the map and the path to each other, and to the world only through the
# start: turn the whole estimate, path and map together, about the start, and the measurement
# factors and every motion factor but the first are unchanged; only that first one, and barely the
# weak landmark priors, object. So an estimate can have the right
# shape in a slightly turned frame. The ATE scores the shape; the pose RMSE scores the shape and
# the frame. The ATE is never larger. First, the truth itself turned by 2° about the start:

# %%
def ate(xy, truth):
    """Position RMSE after the best rotation and translation of xy onto truth (no scale)."""
    rotation, shift = se.metrics.align_rigid(xy, truth)
    return np.sqrt(np.mean(np.sum((xy @ rotation.T + shift - truth) ** 2, axis=1)))


def pose_rmse(xy, truth):
    return np.sqrt(np.mean(np.sum((xy - truth) ** 2, axis=1)))


truth_xy = data.true_poses[:, :2]
turn = np.radians(2.0)
turned = (truth_xy - data.start_pose[:2]) @ np.array([[np.cos(turn), np.sin(turn)],
                                                       [-np.sin(turn), np.cos(turn)]]) + data.start_pose[:2]
print(f"the truth turned by 2°:  pose RMSE {pose_rmse(turned, truth_xy):.3f} m, ATE {ate(turned, truth_xy):.1e} m")
for name, xy in (("dead reckoning", data.dead_reckoning[:, :2]), ("Gauss-Newton", fast.poses[:, :2])):
    print(f"{name:23s} pose RMSE {pose_rmse(xy, truth_xy):.3f} m, ATE {ate(xy, truth_xy):.3f} m")
row = se.metrics.summary(fast, data)
print(f"se.metrics.summary of Gauss-Newton: pose_rmse {row['pose_rmse']:.3f} m, ate {row['ate']:.3f} m; "
      f"the alignment removes {1 - (row['ate'] / row['pose_rmse']) ** 2:.0%} of its squared error")
rotation, _ = se.metrics.align_rigid(fast.poses[:, :2], truth_xy)
print(f"the best alignment turns Gauss-Newton's path by {np.degrees(np.arctan2(rotation[1, 0], rotation[0, 0])):.1f}°")

# %% [markdown]
# Turning the truth by 2° costs 0.593 m of pose RMSE and nothing of ATE (rounding). Gauss-Newton's
# pose RMSE is 0.904 m but its ATE 0.135 m: the alignment removes 98 % of its squared error, so
# almost all of it is one rigid motion of the whole run: its frame, tied to the world only through
# the first motion factor, is turned by 3.0°, and its shape is right to 0.135 m RMS. Dead
# reckoning's ATE is still 6.699 m: its shape is wrong (a circle driven again and again where the
# car spiralled), and no rigid motion fixes that. Read a table's pose column as "where, in the
# world's frame" and its ATE column as "what shape".
#
# ## Summary
#
# - The car's pose follows $s_t = f(s_{t-1}, u_t) + w_t$; the sensor reports
#   $z = h(s, m) + v$ for the landmarks within its range and field of view.
#   `se.CarMotion` and `se.RangeBearingSensor` hold these formulas and their
#   Jacobians, and every estimator uses them.
# - `se.simulate(se.scenarios.seed(), seed=0)` reproduces the 2017 notebook's data exactly.
# - Dead reckoning drifts: its heading error is a random walk
#   ($0.1\sqrt{t}$ rad here), and a heading error displaces the rest of the path.
#   On the seed run it is off by metres within ten steps.
# - One measurement gives two numbers about five unknowns. With the landmark
#   known it leaves a circle of poses; with the pose known it places the
#   landmark, uncertain mostly *across* the ray.
# - Many measurements together: the negative log posterior is half a sum of squared whitened
#   residuals. Gauss-Newton linearises, $r(x + \delta) \approx r + J\delta$, solves the normal
#   equations $J^\top J\,\delta = -J^\top r$, and repeats; $(J^\top J)^{-1}$ at the minimum is the
#   Laplace covariance. With every pose and landmark unknown, over the whole run, that is SLAM as
#   a smoother sees it, drawn as a factor graph.
# - Check every Jacobian by finite differences (`se.check_jacobian`, angles wrapped) before
#   trusting it.
# - Pose RMSE scores an estimate in the world's frame; ATE scores its shape, after the best rigid
#   alignment, and is never larger.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells you what is right
# and what is wrong. `se.exercises.solution(2, "car_step")` (and the other names) shows a worked
# solution when you are stuck.
#
# **1. The car step.** Write `car_step(state, control, dt, wheelbase)` that returns the next
# pose from the equations above, with the heading wrapped to $[-\pi, \pi)$.

# %%
from slamedu.exercises import lesson02  # noqa: E402


def car_step(state, control, dt, wheelbase):
    raise NotImplementedError  # your code here


lesson02.check_car_step(car_step)

# %% [markdown]
# **2. The sensor Jacobian.** Derive $\partial(r, \beta) / \partial(x, y, \theta)$ by hand and
# write `bearing_jacobian(pose, landmark)` returning the 2×3 matrix. (Hint: $\partial r/\partial x = -\Delta_x / r$.)

# %%
def bearing_jacobian(pose, landmark):
    raise NotImplementedError  # your code here


lesson02.check_bearing_jacobian(bearing_jacobian)

# %% [markdown]
# **3. Check it yourself.** The checker above knows the answer; on your own problems nobody does.
# Write `jacobian_error(jacobian, pose, landmark)` that returns the largest difference between
# `jacobian(pose, landmark)` and the finite differences of `sensor.h` over the pose, using
# `se.check_jacobian` (mind the bearing). The checker tries it on the right Jacobian, on one with a
# sign slip, and on a landmark straight behind the car, where the bearing is $-\pi$. Then run it on
# your `bearing_jacobian` from exercise 2.

# %%
def jacobian_error(jacobian, pose, landmark):
    raise NotImplementedError  # your code here


lesson02.check_jacobian_error(jacobian_error)

# %% [markdown]
# **4. The inverse model.** Write `inverse_model(pose, z)` that returns the landmark position
# that produces measurement `z = (range, bearing)` from `pose`.

# %%
def inverse_model(pose, z):
    raise NotImplementedError  # your code here


lesson02.check_inverse_model(inverse_model)
