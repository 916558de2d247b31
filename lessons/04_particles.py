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
# # Lesson 4 — Particles
#
# EKF-SLAM keeps one Gaussian over the pose and the whole map. FastSLAM keeps
# many guesses of the *path*, called particles, and for each guess a small
# Gaussian per landmark. It needs no linearisation of the motion, it can hold
# beliefs that are not Gaussian, and its cost grows with the number of
# particles instead of the square of the map. It also has a weakness that is
# built into the way it works: over time the particles forget their own
# history. This lesson shows both.
#
# **What you will learn**
#
# - how FastSLAM factorises the SLAM posterior ([Rao-Blackwellisation](../docs/glossary.md#rao-blackwellisation)) and what one step does;
# - what the particle weights are, why they are kept as logarithms, and what the [effective sample size](../docs/glossary.md#ess) measures;
# - when and how [resampling](../docs/glossary.md#resampling) happens, and how it makes every particle descend from one ancestor ([path degeneracy](../docs/glossary.md#path-degeneracy));
# - how the accuracy depends on the number of particles, side by side with EKF-SLAM;
# - a case where the particles win (large heading noise, where the EKF's linearisation fails) and a case where they lose;
# - which version, FastSLAM 1.0 or 2.0, to use, from 20 simulated worlds of each of four regimes.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import covariance_ellipse, finish_map
from slamedu.plotting import (plot_accuracy_vs_particles, plot_ancestors, plot_ess,
                                        plot_particle_cloud, plot_weights)

plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## One path per particle, one small EKF per landmark
#
# If you knew the car's whole path $s_{1:t}$, mapping would be easy: every
# landmark is then measured from known poses, and the landmarks are
# independent of each other. FastSLAM exploits that by splitting the posterior:
#
# $$
# p(s_{1:t}, m \mid z_{1:t}, u_{1:t}) = p(s_{1:t} \mid z_{1:t}, u_{1:t})\,\prod_{j=1}^{M} p(m_j \mid s_{1:t}, z_{1:t})
# $$
#
# The path factor is represented by $N$ sampled paths; given a sampled path,
# each landmark factor is a 2-D Gaussian $N(\mu_{ij}, P_{ij})$, updated by a
# 2×2 EKF. (Sampling one part and computing the other exactly is called
# Rao-Blackwellisation.) One step, for every particle $i$:
#
# 1. **move**: draw the new pose from the motion model, $s_i \sim N(f(s_i, u_t), Q)$;
# 2. **update** each observed landmark with the usual EKF equations, in 2-D:
#    $S = H P_{ij} H^\top + R$, $K = P_{ij} H^\top S^{-1}$,
#    $\mu_{ij} \leftarrow \mu_{ij} + K(z - \hat z)$;
# 3. **weight** the particle by how well it predicted the measurements,
#    $w_i \leftarrow w_i \prod_j N(z_j;\ \hat z_{ij},\ S_{ij})$;
# 4. **resample** when too few particles carry the weight.
#
# `se.FastSLAM` does all of this with numpy arrays of shape (N, M, 2) and
# (N, M, 2, 2), without a Python loop over particles or landmarks. We run it
# on a 150-step circuit with 40 landmarks and keep the particle sets of a few
# steps for the figures.

# %%
world = se.scenarios.circuit(150, 40, seed=1)
data = se.simulate(world, seed=1)
model = world.model()
cloud_steps = [10, 60, 120]
fastslam = se.FastSLAM(model, n_particles=200, record_particles_at=cloud_steps, seed=0)
est = fastslam.run(data)
ekf = se.EKFSLAM(model, progress=False).run(data)
print(data)
rows = [se.metrics.dead_reckoning_summary(data), se.metrics.summary(est, data), se.metrics.summary(ekf, data)]
print(se.metrics.format_table(rows))

# %% [markdown]
# Both filters beat dead reckoning by a wide margin (compare the pose
# column). The figure shows what FastSLAM's estimate is made of: the path is
# the weighted mean of the particles at every step, and on the right you see
# the particles themselves at three steps, close up, each dot drawn with an
# area proportional to its weight. The width of the cloud changes a lot from
# step to step (the numbers below the figure), and the cloud need not be one
# round blob at all: a particle set can hold a belief with several clumps,
# which no single Gaussian can. Look also at where the true pose is: at step 120 it
# lies well outside the cloud (the distance is printed below, in units of
# the cloud's width). The particles agree with each other on a pose that is
# wrong; we come back to that optimism below.

# %%
fig, axes = plt.subplots(1, 4, figsize=(17, 4.6), gridspec_kw={"width_ratios": [2, 1, 1, 1]})
plot_particle_cloud(est, data, ax=axes[0], steps=cloud_steps, legend=False, title="FastSLAM (N = 200) on the circuit")
for ax, t in zip(axes[1:], cloud_steps):
    plot_particle_cloud(est, data, ax=ax, steps=[t], zoom=True, legend=False, title=f"step {t}, close up")
handles = {}
for ax in axes[:2]:
    handles.update(zip(*ax.get_legend_handles_labels()[::-1]))
fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=len(handles), fontsize="small")
fig.tight_layout(rect=(0, 0.08, 1, 1))
plt.show()
spread = {t: 100 * float(est.info["particle_poses"][t][:, :2].std(axis=0).max()) for t in cloud_steps}
print("particle spread (largest sd of x and y) [cm]:", {t: round(v, 1) for t, v in spread.items()})
print(f"widest / narrowest: {max(spread.values()) / min(spread.values()):.0f} times")
miss = np.linalg.norm(est.poses[120, :2] - data.true_poses[120, :2])
print(f"step 120: the truth is {100 * miss:.0f} cm from the estimate, {miss / (spread[120] / 100):.1f} cloud widths (sd)")

# %% [markdown]
# ### The cloud through the run
#
# The same filter again, keeping the particles of every step: on the left the whole map,
# on the right a close-up of the cloud, each dot sized by its weight. Play it, or step with
# the arrows, and watch the cloud stretch along the path while no landmark is in view,
# snap together at a re-sighting, and the weights concentrate on a few particles before
# each resampling.

# %%
from slamedu.plotting.animation import particle_animation, show

every_step = se.FastSLAM(model, n_particles=200, record_particles_at=range(data.n_steps), seed=0,
                         progress=False).run(data)
show(particle_animation(every_step, data, max_frames=25, title="FastSLAM (N = 200) on the circuit"))

# %% [markdown]
# ## Weights, log-weights and the effective sample size
#
# A particle's weight is a product of Gaussian densities. With ten
# measurements of 1 cm accuracy that product is easily $e^{-800}$ for a
# particle a little off, and $e^{-800}$ is 0 in floating point: if every
# particle is a little off, normalising the weights divides 0 by 0. So the
# filter keeps $\log w_i$ and normalises with the log-sum-exp trick,
#
# $$
# \log w_i \leftarrow \log w_i - \Big(a + \log \sum_j e^{\log w_j - a}\Big),\qquad a = \max_j \log w_j ,
# $$
#
# which gives the best particle $e^0 = 1$ before normalising, so nothing
# underflows. How many particles really carry the weight is measured by the
# effective sample size
#
# $$
# \mathrm{ESS} = \frac{1}{\sum_i w_i^2},
# $$
#
# which is $N$ when all weights are equal and 1 when one particle has them
# all. When it falls below $N/2$ the filter **resamples**: it draws $N$ new
# particles from the old ones with probabilities $w_i$ (systematic
# resampling: one random offset, then $N$ evenly spaced picks), copies their
# poses and maps, and resets the weights to $1/N$.

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 4))
plot_weights(est.info["particle_weights"][60], ax=axes[0],
             title=f"weights at step 60: ESS = {est.info['ess'][60]:.1f} of N = 200")
plot_ess(est, ax=axes[1], title="effective sample size over the run")
axes[1].legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3, fontsize="small")
fig.tight_layout()
plt.show()
weights60 = est.info["particle_weights"][60]
print(f"step 60: heaviest / lightest weight {weights60.max() / weights60.min():.1e}; "
      f"{np.mean(weights60 > 1 / 200):.0%} of the particles weigh more than 1/N")
print(f"resampled at {est.info['resampled'].sum()} of {data.n_steps} steps ({est.info['resampled'].mean():.0%}); "
      f"median ESS {np.median(est.info['ess']):.1f} of 200")

# %% [markdown]
# The weights span many orders of magnitude (note the log scale), and only a
# minority of the particles weigh more than $1/N$. The ESS drops below the
# threshold at most steps, so the filter resamples at most steps. Several
# precise measurements per step make a sharp likelihood, and a sample drawn
# from the motion model, which knows nothing about those measurements, mostly
# lands where the likelihood is small.

# %% [markdown]
# ## Path degeneracy: everyone descends from one ancestor
#
# Resampling duplicates heavy particles and drops light ones. Follow the
# final 200 particles back in time: two that are copies of the same parent
# merge into one line, and lines only ever merge. The number of distinct
# ancestors at each step therefore falls as we look further back.
# `info["distinct_ancestors"]` counts it.

# %%
ancestors = est.info["distinct_ancestors"]
fig, ax = plt.subplots(figsize=(8, 4))
plot_ancestors(est, ax=ax, title="how many particles of step t are ancestors of the final 200")
plt.show()
single = int(np.flatnonzero(ancestors == 1).max()) if (ancestors == 1).any() else -1
print(f"final step: {ancestors[-1]} distinct particles; step {data.n_steps - 11}: {ancestors[-11]}; "
      f"steps 0..{single}: a single ancestor")

# %% [markdown]
# A few steps back the 200 particles already share only a handful of
# ancestors, and beyond that one single particle is the ancestor of them all.
# For the *pose* this is harmless: the filter only needs the current pose.
# For the *map* it is not: a landmark seen long ago was estimated from that
# one ancestor's path, so all 200 particles hold practically the same copy of
# it. The spread between particles, which should carry the uncertainty of the
# old path, is gone, and the map's reported uncertainty is just the
# covariance of a single 2×2 EKF that assumed its path was exact.
#
# ## Where the particles lose: a long run
#
# Over a long run this makes FastSLAM **optimistic**. The normalised error
# of a landmark, $e^\top P^{-1} e$ (NEES), is about 2 on average when the
# reported covariance $P$ is honest. We drive 400 steps, lap after lap.

# %%
long_world = se.scenarios.circuit(400, 60, seed=0)
long_data = se.simulate(long_world, seed=0)
long_fast = se.FastSLAM(long_world.model(), n_particles=100, seed=0, progress=False).run(long_data)
long_ekf = se.EKFSLAM(long_world.model(), progress=False).run(long_data)
long_rows = [se.metrics.summary(long_fast, long_data), se.metrics.summary(long_ekf, long_data)]
print(f"{long_world.n_steps * long_world.route.speed / long_world.route.length:.1f} laps of the circuit")
print(se.metrics.format_table(long_rows))
for row in long_rows:
    print(f"{row['method']:<24} landmark NEES {row['landmark_nees']:10.1f} (honest: about 2)")
print("distinct ancestors at step 0, 200, 390:", long_fast.info["distinct_ancestors"][[0, 200, 390]])
print(f"FastSLAM's map NEES is {long_rows[0]['landmark_nees'] / long_rows[1]['landmark_nees']:.0f} times the EKF's")
long_fast2 = se.FastSLAM(long_world.model(), n_particles=100, version=2, seed=0, progress=False).run(long_data)
for run in (long_fast, long_fast2):
    print(f"{run.method:<24} resampled at {run.info['resampled'].mean():.0%} of the steps, "
          f"landmark NEES {se.metrics.summary(run, long_data)['landmark_nees']:.1f}")

# %% [markdown]
# The errors of the two filters are of the same size (compare the pose and
# map columns), but FastSLAM claims far more certainty than it has: its
# landmark NEES is hundreds or thousands of times the EKF's, which sits near
# the honest value. Do more particles cure it? Try `n_particles=1000` and
# look at the NEES. What helps is resampling less often: a
# better [proposal](../docs/glossary.md#proposal) such as FastSLAM 2.0 (below) keeps the weights more even,
# so it resamples at fewer steps and is less overconfident, though still far
# from honest (the last two lines above). A smoother, which revisits the whole path,
# avoids the problem altogether (lesson 6).
#
# ## How many particles?
#
# With more particles the filter explores more paths. We run FastSLAM with
# $N$ = 10 to 1,000 particles on several simulated runs of the circuit, each
# beside EKF-SLAM on the same data.

# %%
counts = [10, 30, 100, 300, 1000]
run_seeds = range(5)
fast_rmse, ekf_rmse = [], []
for s in run_seeds:
    w = se.scenarios.circuit(150, 40, seed=s)
    d = se.simulate(w, seed=s)
    ekf_rmse.append(se.metrics.summary(se.EKFSLAM(w.model(), progress=False).run(d), d)["pose_rmse"])
    fast_rmse.append([se.metrics.summary(se.FastSLAM(w.model(), n_particles=n, seed=s, progress=False).run(d), d)["pose_rmse"]
                      for n in counts])
fast_rmse = np.array(fast_rmse)
fig, ax = plt.subplots(figsize=(8, 4.5))
plot_accuracy_vs_particles(counts, fast_rmse, ekf_rmse, ax=ax, title="pose RMSE against the number of particles")
plt.show()
median = np.median(fast_rmse, axis=0)
print("median pose RMSE [m] by N:", {n: round(float(m), 2) for n, m in zip(counts, median)},
      f"| EKF-SLAM: {np.median(ekf_rmse):.2f}")

# %% [markdown]
# **Try it.** In a live notebook (`make lab`) the slider below reruns FastSLAM on the first
# circuit with another number of particles and draws its path and particles at step 60
# (the figure above is the static version of this experiment).

# %%
from slamedu.interactive import sliders


def draw_particles(n_particles=200):
    run = se.FastSLAM(model, n_particles=n_particles, record_particles_at=[60], seed=0, progress=False).run(data)
    fig, ax = plt.subplots(figsize=(7, 5))
    plot_particle_cloud(run, data, ax=ax, steps=[60],
                        title=f"N = {n_particles}: pose RMSE {se.metrics.summary(run, data)['pose_rmse']:.2f} m")
    plt.show()


sliders(draw_particles, n_particles=(10, 1000, 200, 10))

# %% [markdown]
# Ten particles are clearly worse than a thousand. Beyond a few tens,
# though, the curve is nearly flat, and it stays above EKF-SLAM's line. On
# this world, with precise sensors and small, nearly Gaussian errors, the EKF's
# linearisation is accurate, and FastSLAM 1.0 spends its particles badly:
# whatever $N$, resampling keeps only a few distinct recent histories.
#
# ## Where the particles win: large heading noise
#
# The EKF linearises the motion and the measurements at its current mean.
# That is accurate while the uncertainty is small compared with how much the
# models bend, and it fails when the heading is very uncertain: the same
# range and bearing put a landmark 15 m away in very different places for a
# car pointing 20 degrees left and for one pointing straight ahead. Below,
# the car starts next to twelve landmarks, drives a lap of a 25 m circle in
# the dark with a heading noise of 0.05 rad per step (about 3 degrees), comes
# back past the same landmarks and drives on into the dark.
#
# FastSLAM 2.0 (`version=2`) draws each particle's pose from a proposal that
# already includes the step's measurements,
# $\Sigma^{-1} = Q^{-1} + \sum_j H_{s,j}^\top S_j^{-1} H_{s,j}$, linearised
# per particle, at that particle's own pose, rather than once at the mean.
# We compare the three filters over the last 15 steps, after the return.

# %%
def dark_loop(heading_std, seed):
    """A lap of a 25 m circle; all twelve landmarks lie near the start."""
    rng = np.random.default_rng(seed)
    route = se.scenarios.EllipseRoute(semi_axes=(25.0, 25.0), speed=2.0, lookahead=4.0)
    angle, radius = rng.uniform(-0.5, 0.5, 12), 25 + rng.uniform(-8, 8, 12)
    noise, obs = np.diag([0.05, 0.05, heading_std]) ** 2, np.diag([0.1, 0.01]) ** 2
    return se.Scenario(name="dark loop", landmarks=np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]),
                       start_pose=route.start_pose(), route=route, n_steps=100, motion=se.CarMotion(),
                       sensor=se.RangeBearingSensor(0.5, 15.0, -np.pi / 3, np.pi / 3), motion_noise=noise,
                       obs_noise=obs, assumed_motion_noise=noise, assumed_obs_noise=obs)


def dark_loop_runs(seed):
    """EKF-SLAM, FastSLAM 1.0 and 2.0 (N = 1000) on one simulated dark loop."""
    w = dark_loop(0.05, seed)
    d = se.simulate(w, seed=seed)
    runs = [se.EKFSLAM(w.model(), progress=False).run(d)] + [
        se.FastSLAM(w.model(), n_particles=1000, version=v, record_particles_at=[60], seed=seed, progress=False).run(d)
        for v in (1, 2)]
    return d, runs


after_return = slice(85, 100)  # the last 15 steps, after the car has passed the start landmarks again
loop_names = ["EKF-SLAM", "FastSLAM 1.0 (N=1000)", "FastSLAM 2.0 (N=1000)"]
loop_errors, loop_headings = [], []
for s in range(8):
    d, runs = dark_loop_runs(s)
    loop_errors.append([se.metrics.rmse(se.metrics.position_errors(r, d)[after_return]) for r in runs])
    loop_headings.append([se.metrics.rmse(se.metrics.pose_errors(r, d)[after_return, 2]) for r in runs])
loop_median, heading_median = np.median(loop_errors, axis=0), np.median(loop_headings, axis=0)
for name, value, heading in zip(loop_names, loop_median, heading_median):
    print(f"{name:<24} after the return, median RMSE: position {value:5.2f} m, heading {heading:.3f} rad")
print(f"the EKF's position error is {loop_median[0] / loop_median[2]:.1f} times FastSLAM 2.0's")

# %% [markdown]
# After the return the EKF's error is several times FastSLAM 2.0's (the
# ratio printed above), and the heading errors show why: the EKF leaves the
# landmarks with a worse heading, and every step in the dark after that
# inherits it. The figure shows the first of these runs. On the left, step 60,
# just before the landmarks come back into view: the particles are spread
# over tens of metres (their sd, below the figure), and the EKF describes the same belief with one ellipse
# and linearises at one point, its mean. On the right, each filter's error
# along the run; the shaded steps are those with landmarks in view.

# %%
d, (loop_ekf, loop_fast1, loop_fast2) = dark_loop_runs(0)
fig, axes = plt.subplots(1, 2, figsize=(14, 5.5))
plot_particle_cloud(loop_fast2, d, ax=axes[0], steps=[60], max_size=20, legend=False)
covariance_ellipse(axes[0], loop_ekf.poses[60], loop_ekf.pose_covs[60], 2.0, color="tab:purple", lw=2,
                   label="EKF-SLAM at step 60: 2σ ellipse")
axes[0].plot(*loop_ekf.poses[60, :2], "P", color="tab:purple", ms=10, label="EKF-SLAM mean at step 60")
finish_map(axes[0], "step 60: FastSLAM 2.0's particles and the EKF's ellipse")
axes[0].legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
in_view = np.bincount(d.obs_step, minlength=d.n_steps) > 0
for t in np.flatnonzero(in_view):
    axes[1].axvspan(t - 0.5, t + 0.5, color="0.9", lw=0)
for run, color in zip((loop_ekf, loop_fast1, loop_fast2), ("tab:purple", "tab:green", "tab:orange")):
    axes[1].plot(se.metrics.position_errors(run, d), color=color, lw=1.5, label=run.method)
axes[1].set_xlabel("step")
axes[1].set_ylabel("position error [m]")
axes[1].set_title("error along the run (grey: landmarks in view)")
axes[1].legend(fontsize="small", loc="upper left")
fig.tight_layout()
plt.show()
loop_spread = {run.method: float(run.info["particle_poses"][60][:, :2].std(axis=0).max()) for run in (loop_fast1, loop_fast2)}
print("step 60, particle spread (largest sd of x and y) [m]:", {k: round(v, 1) for k, v in loop_spread.items()})

# %% [markdown]
# FastSLAM 1.0 holds a cloud of a similar width, but its particles were drawn without
# looking at the measurements. With precise measurements only the few that
# happen to sit in the narrow region the measurements allow keep any weight,
# and it ends up worse than FastSLAM 2.0: how the particles are proposed
# matters as much as how many there are.
#
# ## Why FastSLAM 1.0 fails on the seed world
#
# `slamedu compare` on the seed world, with the seed's model, finds FastSLAM 1.0 no better
# than dead reckoning. The seed's model says the car's motion noise is 0.01 (m, m, rad) per
# step; the car really moves with 0.1. Run both versions with that model and look at the
# effective sample size (ESS) of every step:

# %%
seed_world = se.scenarios.seed()
seed_data = se.simulate(seed_world, seed=0)
seed_model, matched_model = seed_world.model(), seed_world.model(matched=True)
seed_runs = {v: se.FastSLAM(seed_model, n_particles=100, version=v, seed=0, progress=False).run(seed_data)
             for v in (1, 2)}
seed_rmse = {v: se.metrics.summary(run, seed_data)["pose_rmse"] for v, run in seed_runs.items()}
seed_ess = {v: float(np.median(run.info["ess"])) for v, run in seed_runs.items()}
print(f"dead reckoning:        pose RMSE {se.metrics.dead_reckoning_summary(seed_data)['pose_rmse']:.2f} m")
for v in (1, 2):
    print(f"FastSLAM {v}.0 (N=100): pose RMSE {seed_rmse[v]:.2f} m, median ESS {seed_ess[v]:.1f} of 100")

# %% [markdown]
# With 1.0 one particle carries all the weight at the median step: the filter is a single
# guess, moved by the motion model alone. Why? Two effects, and it is worth telling them apart.
#
# **The likelihood is far from every particle.** FastSLAM 1.0 proposes each new pose from the
# motion model. With the seed's model that proposal assumes a step error of 0.01, but the
# true step errors are several of those standard deviations (printed below), so every
# particle predicts the measurements badly: the EKF with the same model sees a median
# normalised innovation (NIS) far above the 2 a consistent filter would show. Far out in a
# Gaussian's tail, a small difference between two particles' predictions is a large ratio of
# their likelihoods, and the normalised weights put everything on the least wrong particle.
#
# **The proposal is wider than the likelihood.** The textbook reason needs no mismatch. For a
# Gaussian proposal $N(0, Q)$ and a Gaussian likelihood of information $A = H^\top R^{-1} H$
# (the step's measurements), the expected ESS of one step, as a fraction of $N$, is
# $\sqrt{\det(I + 2QA)} / \det(I + QA)$: close to 1 when the measurements add little to what
# the proposal knows, small when they confine the pose to a region much narrower than the
# proposal. Evaluate it along the true path for the seed's model and for the matched one
# (motion 0.1, sensor 0.01), and run FastSLAM with the matched model too:

# %%
def one_step_ess_fraction(model, data):
    """Median over steps of E[ESS]/N for proposal N(0, Q) and the step's measurements (true poses and map)."""
    fractions = []
    for t in np.unique(data.obs_step):
        information = np.zeros((3, 3))
        for j in data.obs_landmark[data.obs_step == t]:
            h_pose = model.sensor.jacobians(data.true_poses[t], data.true_landmarks[j])[0]
            information += h_pose.T @ np.linalg.solve(model.obs_noise, h_pose)
        qa = model.motion_noise @ information
        fractions.append(np.sqrt(np.linalg.det(np.eye(3) + 2 * qa)) / np.linalg.det(np.eye(3) + qa))
    return float(np.median(fractions))


def true_step_error_in_model_sd(model, data):
    """Median |true step error| / the model's motion sd, over steps and coordinates."""
    before = np.vstack([data.start_pose, data.true_poses[:-1]])
    predicted = np.array([model.motion.f(pose, control) for pose, control in zip(before, data.controls)])
    error = data.true_poses - predicted
    error[:, 2] = se.wrap_angle(error[:, 2])
    return float(np.median(np.abs(error) / np.sqrt(np.diag(model.motion_noise))))


proposal_check = {}
for name, m in (("seed's model", seed_model), ("matched model", matched_model)):
    nis = se.EKFSLAM(m, progress=False).run(seed_data).info["nis"]
    runs = {v: se.FastSLAM(m, n_particles=100, version=v, seed=0, progress=False).run(seed_data) for v in (1, 2)}
    proposal_check[name] = {
        "step error [model sd]": true_step_error_in_model_sd(m, seed_data),
        "EKF median NIS": float(np.nanmedian(nis)),
        "one-step ESS fraction": one_step_ess_fraction(m, seed_data),
        "median ESS 1.0": float(np.median(runs[1].info["ess"])),
        "median ESS 2.0": float(np.median(runs[2].info["ess"])),
        "pose RMSE 1.0 [m]": se.metrics.summary(runs[1], seed_data)["pose_rmse"],
        "pose RMSE 2.0 [m]": se.metrics.summary(runs[2], seed_data)["pose_rmse"],
    }
    print(f"{name:14s}", ", ".join(f"{key} {value:.2f}" for key, value in proposal_check[name].items()))

# %% [markdown]
# With the seed's model the one-step fraction is not small: the proposal (0.01 per step) is
# about as narrow as the measurements (0.01 in range and bearing), so the width argument
# alone would not kill the filter. What kills it is the mismatch: true steps several model
# standard deviations long and an NIS far above 2. With the matched model it is the other
# way round: the proposal is honest, but ten times wider than what one step's measurements
# allow, the one-step fraction is a few per cent, and FastSLAM 1.0's ESS again falls to
# about one or two of 100.
#
# FastSLAM 2.0 keeps many particles alive in both cases, because it does not propose
# blindly: each particle's pose is drawn from the motion model *combined with the step's
# measurements*, so every proposed pose already agrees with them. With the seed's model that
# turns a filter no better than dead reckoning into one with a fraction of its error. Even
# weights are not the whole story, though: with the matched model, on this 40-step run,
# FastSLAM 2.0's path is *less* accurate than 1.0's (the two RMSE columns above). One run
# is one draw of the noise, and it cannot say which version is better.
#
# ## Which version? The regimes side by side
#
# To decide, we run both versions and EKF-SLAM on 20 simulated worlds of each of four
# regimes and look at the spread of the results. A **regime** is a kind of world: how wide
# the motion noise is against what one step's measurements pin down.
#
# - *seed, seed's model*: the seed world with the model `slamedu compare` uses (motion sd
#   0.01 assumed, 0.1 true): draw k is `se.simulate(seed_world, seed=k)`;
# - *seed, matched model*: the same draws with the true noise (motion 0.1, sensor 0.01);
# - *this lesson's circuit*: `circuit(150, 40, seed=k)`, motion sd (0.05, 0.05, 0.01) against a
#   sensor of (0.1, 0.01);
# - *accurate sensor*: the regime of Montemerlo et al.'s FastSLAM 2.0 paper (IJCAI 2003),
#   circuits of 300 steps and 30 landmarks, motion sd (0.2, 0.2, 0.05), sensor sd (0.05, 0.005).
#
# Every FastSLAM has $N$ = 100 particles and seed k; every model but the first row's is
# the simulation's own. `se.experiments.run_worlds` runs the worlds (one after another here;
# `n_jobs=2` spreads them over two processes, with the same numbers). The table gives the
# median pose RMSE over the 20 worlds and, in brackets, its 10th and 90th percentiles
# (two worlds in 20 lie below the first, two above the second); the median over the worlds
# of each run's median ESS; and in how many of the 20 worlds FastSLAM 2.0's error is below
# 1.0's.

# %%
from scipy.stats import binom

from slamedu.experiments import run_worlds
from slamedu.plotting import method_color

REGIMES = {
    "seed, seed's model": lambda k: (se.scenarios.seed(), False),
    "seed, matched model": lambda k: (se.scenarios.seed(), True),
    "this lesson's circuit": lambda k: (se.scenarios.circuit(150, 40, seed=k), True),
    "accurate sensor": lambda k: (se.scenarios.circuit(300, 30, seed=k, motion_std=(0.2, 0.2, 0.05),
                                                      obs_std=(0.05, 0.005)), True),
}
FILTERS = ["EKF-SLAM", "FastSLAM 1.0", "FastSLAM 2.0"]
N_WORLDS = 20


def regime_world(item):
    """[(pose RMSE, median ESS)] of EKF-SLAM, FastSLAM 1.0 and 2.0 (N = 100) on world k of a regime."""
    regime, k = item
    world, matched = REGIMES[regime](k)
    data_k, model_k = se.simulate(world, seed=k), world.model(matched=matched)
    runs = [se.EKFSLAM(model_k, progress=False).run(data_k)] + [
        se.FastSLAM(model_k, n_particles=100, version=v, seed=k, progress=False).run(data_k) for v in (1, 2)]
    return [(se.metrics.summary(r, data_k)["pose_rmse"], float(np.median(r.info["ess"])) if "ess" in r.info else np.nan)
            for r in runs]


regime_results = {regime: np.array(run_worlds(regime_world, [(regime, k) for k in range(N_WORLDS)], progress=False))
                  for regime in REGIMES}  # each (worlds, filters, [pose RMSE, median ESS])
print(f"pose RMSE [m] over {N_WORLDS} worlds per regime: median (10th-90th percentile)")
print(f"{'regime':<22}" + "".join(f"{name:>20}" for name in FILTERS) + f"{'ESS 1.0':>9}{'ESS 2.0':>9}"
      f"{'2.0 < 1.0':>11}{'coin':>8}")
for regime, result in regime_results.items():
    rmse = result[:, :, 0]
    cells = "".join(f"{np.median(r):8.2f} ({np.percentile(r, 10):.2f}-{np.percentile(r, 90):.2f})"
                    for r in rmse.T)
    wins = int(np.sum(rmse[:, 2] < rmse[:, 1]))
    coin = binom.sf(wins - 1, N_WORLDS, 0.5)  # chance of at least this many wins for a fair coin
    print(f"{regime:<22}{cells}{np.median(result[:, 1, 1]):9.1f}{np.median(result[:, 2, 1]):9.1f}"
          f"{wins:>8}/{N_WORLDS}{coin:8.3f}")

fig, axes = plt.subplots(1, len(REGIMES), figsize=(16, 4))
for ax, (regime, result) in zip(axes, regime_results.items()):
    for i, (name, color) in enumerate(zip(FILTERS, (method_color("ekf"), "tab:green", method_color("fastslam")))):
        values = result[:, i, 0]
        ax.plot(np.full(N_WORLDS, i) + np.linspace(-0.15, 0.15, N_WORLDS), values, "o", ms=4, alpha=0.6,
                color=color)
        ax.plot([i - 0.3, i + 0.3], [np.median(values)] * 2, color="black", lw=2)
    ax.set_xticks(range(len(FILTERS)), [name.replace("FastSLAM ", "FastSLAM\n") for name in FILTERS])
    ax.set_ylim(0, None)
    ax.set_title(regime)
axes[0].set_ylabel("pose RMSE [m] (black: median)")
fig.suptitle(f"{N_WORLDS} worlds per regime, one dot per world")
fig.tight_layout()
plt.show()

# %% [markdown]
# Read the table row by row.
#
# - Where FastSLAM 1.0's median ESS is near one particle (both seed rows and the accurate
#   sensor), FastSLAM 2.0 keeps more than ten times as many particles alive, its median
#   error is well below 1.0's, and it has the smaller error in most of the 20 worlds.
# - On this lesson's circuit, where 1.0 keeps tens of particles alive on its own, the two
#   medians are within a tenth of each other and the win count is close to 10 of 20: a tie.
# - No FastSLAM median is below EKF-SLAM's in any row; on the accurate sensor FastSLAM 2.0's
#   median is within a tenth of the EKF's.
#
# What depends on the number of worlds? The 10-90 % ranges of the two versions overlap in
# every row but the accurate sensor's, so there one world (such as the matched seed run
# above) can point either way. The column "coin" is the chance that a fair coin, tossed 20
# times, comes up heads at least as often as 2.0 won: below 0.01 for the seed's model and
# the accurate sensor, so those wins are no accident of these 20 worlds; a few in a hundred
# for the matched seed, suggestive but not conclusive; near a half on this lesson's
# circuit, where another 20 worlds could as well favour 1.0. With more worlds the medians
# move less, but the ranges do not shrink: they are the spread between worlds, not an
# uncertainty of the median.
#
# **The advice.** Look at FastSLAM 1.0's ESS (`est.info["ess"]`). A median near one means
# the step's measurements pin the pose far more tightly than the motion model proposes (or
# the model's noise is wrong): use FastSLAM 2.0. Where 1.0 keeps tens of particles alive,
# the versions tie. This is why `se.compare` and `slamedu compare` run FastSLAM 2.0 unless
# told otherwise (`fastslam_version=1`, `--fastslam-version 1`): in none of these regimes is
# it clearly behind. (`benchmarks/fastslam_versions.py` repeats the study with more regimes
# and the iterated proposal, and on the recorded run of lesson 8.)
#
# ## Summary
#
# - FastSLAM samples paths and, given a path, estimates each landmark by its own 2×2 EKF.
#   Vectorised over particles and measurements it handles 1,000 particles on a 500-landmark map
#   at tens of steps per second on a laptop (`benchmarks/bench_fastslam.py` measures it).
# - Weights are products of many small densities: keep them as logarithms and normalise with
#   log-sum-exp. The effective sample size $1/\sum_i w_i^2$ says how many particles count.
# - Resampling keeps the filter alive but merges the particles' histories: a few steps back they
#   all descend from one ancestor. The map of old landmarks loses its between-particle spread,
#   and over a long run FastSLAM becomes overconfident (landmark NEES far above 2).
# - On a world where the EKF's linearisation is good, more particles help only up to a few tens,
#   and FastSLAM 1.0 does not reach the EKF's accuracy.
# - With large heading uncertainty one linearisation at the mean is not good enough; there
#   FastSLAM 2.0, whose proposal uses the measurements and linearises per particle, beats the EKF.
# - On the seed world with the seed's model FastSLAM 1.0 collapses onto one particle (median ESS
#   1) and is no better than dead reckoning: the true steps lie far outside what the model
#   allows. With the matched model the textbook reason appears, a proposal much wider than the
#   likelihood. FastSLAM 2.0, which proposes from the measurements too, keeps its particles alive.
# - One run cannot rank the versions; 20 worlds per regime can. Where 1.0's ESS collapses
#   (a sensor much more precise than the motion, or a wrong motion model), 2.0 wins in most
#   worlds; where 1.0 keeps tens of particles alive, they tie. No FastSLAM median is below
#   EKF-SLAM's on these worlds.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells
# you what is right and what is wrong.
#
# **1. Stable weights.** Write `normalise_log_weights(log_w)` that returns the normalised weights
# (summing to 1) and the effective sample size, without ever overflowing or dividing 0 by 0, even
# when every log-weight is around $-10^4$.

# %%
from slamedu.exercises import lesson04


def normalise_log_weights(log_w):
    raise NotImplementedError  # your code here: return (weights, ess)


lesson04.check_normalise_log_weights(normalise_log_weights)

# %% [markdown]
# **2. Systematic resampling.** Write `systematic_resample(weights, u)` that returns the $N$
# indices picked by the positions $(u + k)/N$, $k = 0, \dots, N-1$, for a given offset
# $u \in [0, 1)$. (Hint: `np.cumsum` and `np.searchsorted`.)

# %%
def systematic_resample(weights, u):
    raise NotImplementedError  # your code here


lesson04.check_systematic_resample(systematic_resample)

# %% [markdown]
# **3. The mean heading.** Write `weighted_mean_heading(headings, weights)` returning the weighted
# mean of angles in $[-\pi, \pi)$, correct when the particles straddle $\pm\pi$.

# %%
def weighted_mean_heading(headings, weights):
    raise NotImplementedError  # your code here


lesson04.check_weighted_mean_heading(weighted_mean_heading)
