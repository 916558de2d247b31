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
# - what a single range-bearing measurement does, and does not, tell you.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import covariance_ellipse, finish_map, plot_landmarks, plot_world

plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## The seed world
#
# The starting point of this course is a 2017 notebook that solved this problem
# with PyMC3. Its world is `se.scenarios.seed()`: four landmarks, a start pose,
# and forty identical controls. A `Scenario` holds everything the simulator
# needs, plus the model an estimator will be *told* to assume, which need not
# be the truth. We come back to that difference in lesson 4.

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
print(f"turn per step: {turn_per_step:.4f} rad, so a full circle takes {2 * np.pi / turn_per_step:.1f} steps")

# %% [markdown]
# With constant controls the noise-free car drives a circle, one lap every
# sixteen steps or so. Forty steps is about two and a half laps.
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
print("observations per step:", np.bincount(data.obs_step, minlength=data.n_steps))
print("first five observations (step, landmark, range, bearing):")
for k in range(5):
    print(f"  {data.obs_step[k]:2d}  {data.obs_landmark[k]}  {data.obs_z[k, 0]:7.3f}  {data.obs_z[k, 1]:+.4f}")

# %%
fig, ax = plt.subplots(figsize=(7.5, 6.5))
plot_world(data, ax, title="The seed world: truth, dead reckoning and every measurement")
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
# landmarks at a time, and at step 6 none at all. The green dead-reckoning path goes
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
print(f"this run: dead reckoning is {drift[9]:.1f} m off after 10 steps, {drift.max():.1f} m at worst "
      f"(step {drift.argmax()}), {drift[-1]:.1f} m at the end")
print(f"RMS position error over the run: {se.metrics.dead_reckoning_summary(data)['pose_rmse']:.2f} m")

n_runs = 300
runs = [se.simulate(world, seed=s) for s in range(n_runs)]
head_rms = np.sqrt(np.mean([se.wrap_angle(r.dead_reckoning[:, 2] - r.true_poses[:, 2]) ** 2 for r in runs], axis=0))
pos_rms = np.sqrt(np.mean([np.sum((r.dead_reckoning[:, :2] - r.true_poses[:, :2]) ** 2, 1) for r in runs], axis=0))
steps = np.arange(1, data.n_steps + 1)
theory = np.sqrt(world.motion_noise[2, 2] * steps)
print(f"over {n_runs} runs: heading error RMS at step 40 is {head_rms[-1]:.3f} rad; the random walk predicts "
      f"0.1 * sqrt(40) = {theory[-1]:.3f} rad")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
ax1.plot(steps, head_rms, "o-", ms=3, label=f"RMS over {n_runs} runs")
ax1.plot(steps, theory, "k--", label=r"random walk $0.1\sqrt{t}$")
ax1.set(xlabel="step t", ylabel="heading error [rad]", title="Heading error of dead reckoning")
ax1.legend()
ax2.plot(steps, pos_rms, "o-", ms=3, color="tab:green", label=f"RMS over {n_runs} runs")
ax2.plot(steps, drift, "-", color="0.5", label="this run (seed 0)")
ax2.set(xlabel="step t", ylabel="position error [m]", title="Position error of dead reckoning")
ax2.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# The heading error grows as the random walk predicts. The position
# error grows faster than a random walk at first: within ten steps it is
# already several metres. It does not grow for ever on this circular route,
# because a heading error rotates the circle the car drives about its
# current point, so the error swings back and forth as the laps go by, but
# it never returns to zero. No amount of care in integrating the controls
# fixes this: only measurements of something fixed in the world can.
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
landmark = world.landmarks[1]
true_pose = data.true_poses[0]
r, bearing = sensor.h(true_pose, landmark)
around = np.linspace(-np.pi, np.pi, 24, endpoint=False)
positions = landmark + r * np.column_stack([np.cos(around), np.sin(around)])
headings = np.arctan2(landmark[1] - positions[:, 1], landmark[0] - positions[:, 0]) - bearing

fig, ax = plt.subplots(figsize=(6, 6))
ax.quiver(positions[:, 0], positions[:, 1], np.cos(headings), np.sin(headings), angles="xy", color="tab:blue",
          scale=0.4, scale_units="xy", width=0.004, label="poses that explain the measurement")
ax.quiver(*true_pose[:2], np.cos(true_pose[2]), np.sin(true_pose[2]), angles="xy", color="k", scale=0.4,
          scale_units="xy", width=0.006, label="true pose")
plot_landmarks(landmark[None], ax, label="the known landmark")
finish_map(ax, f"One measurement: r = {r:.2f} m, bearing = {np.degrees(bearing):.1f}°")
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
plot_landmarks(landmark[None], ax, label="true landmark")
ax.plot(*true_pose[:2], "ks", label="true pose")
finish_map(ax, "Where is the landmark, if the pose is uncertain?")
plt.show()
inside = np.einsum("ni,ij,nj->n", samples - landmark, np.linalg.inv(linearised), samples - landmark) <= 4.0
print(f"the 2σ ellipse should hold 86% of the samples; it holds {inside.mean():.0%}")

# %% [markdown]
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
#   landmark, uncertain mostly *across* the ray. With both unknown, only many
#   measurements together, in a filter or a smoother, can sort it out. That is SLAM.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells
# you what is right and what is wrong.
#
# **1. The car step.** Write `car_step(state, control, dt, wheelbase)` that returns the next
# pose from the equations above, with the heading wrapped to $[-\pi, \pi)$.

# %%
from slamedu.exercises import lesson02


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
# **3. The inverse model.** Write `inverse_model(pose, z)` that returns the landmark position
# that produces measurement `z = (range, bearing)` from `pose`.

# %%
def inverse_model(pose, z):
    raise NotImplementedError  # your code here


lesson02.check_inverse_model(inverse_model)
