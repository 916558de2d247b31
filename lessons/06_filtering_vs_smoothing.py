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
# # Lesson 6 — Filtering versus smoothing
#
# Four lessons built four estimators. Here they meet on *one* dataset, with
# *one* model, and we ask the question this course is named after: what does
# an estimator gain by looking at all the data at once?
#
# A **filter** (EKF-SLAM, FastSLAM) estimates pose $t$ from the data up to
# step $t$: $p(s_t, M \mid z_{1:t}, u_{1:t})$. It can run live, on board, but
# it never revises the past. A **[smoother](../docs/glossary.md#smoother)** (Gauss-Newton, the variational
# smoother) estimates every pose from all the data:
# $p(s_{1:T}, M \mid z_{1:T}, u_{1:T})$. When the car comes back and
# recognises a landmark, a smoother fixes the whole loop it just drove.
#
# **What you will learn**
#
# - how the errors of filters and smoothers compare, step by step, on the same data;
# - what a loop closure does to past poses, in a smoother and in a filter;
# - why a smoother still needs a good starting point;
# - whose uncertainty is honest: [NEES](../docs/glossary.md#nees) against its chi-square band over many runs;
# - the maps each produces.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import finish_map, method_color, plot_comparison, plot_landmarks, plot_nees

N_RUNS = 100  # the Monte Carlo's worlds
DRAW = 25  # ... and the size of the smaller studies it is split into
plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## One dataset, every estimator
#
# The world is a closed circuit with 40 landmarks, driven for 300 steps, a
# bit under five laps. The heading noise is 0.02 rad per step, so dead
# reckoning is off by metres after a lap. Every estimator is given the
# simulation's own noise (a *matched* model): differences below come from
# the method, not from a wrong model. FastSLAM is FastSLAM 2.0, whose proposal uses each
# step's measurements (lesson 4), with 200 particles. The smoothers start from the EKF's
# estimate; we will see why.

# %%
world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
data = se.simulate(world, seed=2)
model = world.model()
print(data)
print(f"landmarks in view per step: {data.n_obs / data.n_steps:.1f};  one lap is about "
      f"{world.route.length / world.route.speed:.0f} steps")

# FastSLAM 2.0, the default of `se.compare`: over 20 noise draws of this circuit (N = 100) its
# median pose RMSE is 1.32 m against FastSLAM 1.0's 1.77 m, and below 1.0's in 15 of the 20
# (benchmarks/fastslam_versions.py, tabled in docs/theory/fastslam.md; lesson 4 runs the same
# study on its four regimes and explains when the versions differ).
# The two camps of this lesson (lesson 9 adds the estimators between them).
METHODS = ["ekf", "fastslam", "vi-mean-field", "vi-structured", "gauss-newton"]
estimates, rows = se.compare(data, model, METHODS, n_particles=200, seed=0, progress=False)
print(se.metrics.format_table(rows))
errors = {method: se.metrics.position_errors(est, data) for method, est in estimates.items()}
LABEL = {method: est.method for method, est in estimates.items()}  # the tables' names, used by every figure
filter_error = np.mean([errors["ekf"].mean(), errors["fastslam"].mean()])
SMOOTHERS = ["vi-mean-field", "vi-structured", "gauss-newton"]
smoother_error = np.mean([errors[m].mean() for m in SMOOTHERS])
print(f"mean position error: filters {filter_error:.2f} m, smoothers {smoother_error:.2f} m")
print(f"largest gap between structured VI's and Gauss-Newton's position errors: "
      f"{np.abs(errors['vi-structured'] - errors['gauss-newton']).max():.3f} m")

# %% [markdown]
# Every method beats dead reckoning, by at least a factor of three in pose error, and every
# smoother's path is closer to the truth than either filter's, by pose error and by
# [ATE](../docs/glossary.md#ate) (the error left once the whole path is aligned to the truth). The smoothers
# describe the same thing, the posterior given all the data, and differ in how
# they approximate it (a MAP point with a [Laplace](../docs/glossary.md#laplace) Gaussian, or a Gaussian
# fitted by maximising the [ELBO](../docs/glossary.md#elbo), whose mean need not be the MAP).
# Gauss-Newton and structured VI end on the same path: their position errors
# never differ by more than a centimetre. Mean-field VI has the same ATE, so
# the same shape, but a larger pose error: its path is that shape shifted and
# turned a little, the directions a long chain pins down least well. Its map
# error, 0.959 m, is above the other two smoothers' and below both filters'.
#
# Of the two filters, FastSLAM has the larger errors here: pose 2.203 m against the EKF's
# 1.113 m, map 2.717 m against 1.706 m. A particle filter's run is one draw of its
# particles, so run both FastSLAM versions again on the same data with other particle seeds
# (seed 0 is the table's):

# %%
particle_seeds = range(8)
seed_rmse = {version: np.array([se.metrics.summary(se.FastSLAM(model, n_particles=200, version=version, seed=s,
                                                                progress=False).run(data), data)["pose_rmse"]
                                for s in particle_seeds]) for version in (1, 2)}
for version, rmse in seed_rmse.items():
    print(f"FastSLAM {version}.0 (N=200), particle seeds 0-{len(rmse) - 1}: pose RMSE {rmse.min():.2f} to "
          f"{rmse.max():.2f} m, median {np.median(rmse):.2f} m; seed 0 {rmse[0]:.2f} m, "
          f"above {np.sum(rmse[1:] < rmse[0])} of the other {len(rmse) - 1}")

# %% [markdown]
# Seed 0 is FastSLAM 2.0's worst of the eight: with other seeds its error on these data falls
# to 0.70 m. FastSLAM 1.0's spread is wider, 0.87 to 2.89 m. Eight seeds on one dataset are
# too few to rank the versions. Lesson 4 ranks them over 20 worlds per regime, and
# `benchmarks/fastslam_versions.py` over 20 noise draws of this circuit, where FastSLAM 2.0 is
# ahead (its table is in `docs/theory/fastslam.md`). So this lesson keeps the default,
# FastSLAM 2.0, with the table's seed rather than the seed that flatters it.
#
# ## Error over time
#
# Plot the position error of each estimate against the step. For a filter,
# the point at step $t$ is what it knew *at* step $t$. For a smoother, it is
# what it knows at the end about step $t$.

# %%
steps = np.arange(data.n_steps)
fig, ax = plt.subplots(figsize=(10, 4))
for method, error in errors.items():
    style = "-" if estimates[method].kind == "smoother" else "--"
    ax.plot(steps, error, style, color=method_color(method), lw=1.2,
            label=f"{LABEL[method]} ({estimates[method].kind})")
ax.set(xlabel="step t", ylabel="position error [m]", title="Position error of each estimate of pose t")
ax.set_yscale("log")
ax.legend(ncol=3, fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.18), frameon=False)
plt.show()

quarter = data.n_steps // 4
print(f"{'mean position error [m]':24s}" + "".join(f"  steps {q * quarter:3d}-{(q + 1) * quarter - 1:3d}" for q in range(4)))
for method in METHODS:
    print(f"{LABEL[method]:24s}" + "".join(f"  {errors[method][q * quarter:(q + 1) * quarter].mean():13.2f}"
                                               for q in range(4)))
ratios = [errors["ekf"][q * quarter:(q + 1) * quarter].mean() / errors["gauss-newton"][q * quarter:(q + 1) * quarter].mean()
          for q in range(4)]
print(f"{'EKF / Gauss-Newton':24s}" + "".join(f"  {r:13.2f}" for r in ratios))
half = data.n_steps // 2
segments = {"first half": slice(0, half), "second half": slice(half, None), "last quarter": slice(3 * quarter, None)}
print("EKF-SLAM / Gauss-Newton mean position error: " + ", ".join(
    f"{name} (steps {range(data.n_steps)[part][0]}-{range(data.n_steps)[part][-1]}) "
    f"{errors['ekf'][part].mean() / errors['gauss-newton'][part].mean():.2f}" for name, part in segments.items()))
for method in SMOOTHERS:
    print(f"{LABEL[method]} below EKF-SLAM at {np.mean(errors[method] < errors['ekf']):.0%} of the steps, "
          f"below FastSLAM at {np.mean(errors[method] < errors['fastslam']):.0%}")
print(f"last step: EKF-SLAM {errors['ekf'][-1]:.2f} m, Gauss-Newton {errors['gauss-newton'][-1]:.2f} m")

# %% [markdown]
# Structured VI's curve hides under Gauss-Newton's. Those two smoothers
# (solid) are below EKF-SLAM at most steps and below FastSLAM at nearly
# nine steps in ten (87%), and their mean error is below both filters' in every
# quarter of the run. Mean-field VI is the weak smoother: in the first quarter
# it is no better than the EKF.
#
# Read the last rows of the table: the smoother's lead over the EKF does not
# shrink as the run goes on, it grows, and it is largest at the end. The EKF's mean
# error is 1.47 times Gauss-Newton's over the first half, 1.82 times over the second
# half and 1.96 times over the last quarter. That is
# not what "the smoother sees the future" alone predicts: at the last step a
# filter and a smoother use exactly the same data, and in a linear Gaussian
# world their estimates would coincide there. Here the EKF's error at the last
# step, 2.21 m, is more than twice Gauss-Newton's, 0.88 m. The EKF linearised each step once,
# at the estimate it had then, and cannot take those linearisations back; their
# errors pile up along the run. A smoother relinearises everything at every
# iteration.
#
# So a smoother wins twice: it uses the data that came after, and it
# relinearises. The two can be told apart. Run Gauss-Newton on the data up to
# step $t$ only and keep its estimate of pose $t$: that is a filter that
# relinearises (it sees no future). Compare it with the EKF at $t$ (the gain of
# relinearising) and with the smoother on all the data at $t$ (the gain of the
# future).

# %%
checkpoints = np.arange(25, data.n_steps + 1, 25)
relinearised = []
for t in checkpoints:
    part = data.truncate(int(t))
    last = se.GaussNewtonSmoother(model, progress=False).run(part, initial=se.EKFSLAM(model, progress=False).run(part))
    relinearised.append(np.linalg.norm(last.poses[-1, :2] - data.true_poses[t - 1, :2]))
relinearised = np.array(relinearised)
print(f"{'step t':>6s} {'EKF-SLAM':>9s} {'GN, data to t':>14s} {'GN, all data':>13s}   (position error of pose t [m])")
for t, mid in zip(checkpoints, relinearised):
    print(f"{t - 1:6d} {errors['ekf'][t - 1]:9.2f} {mid:14.2f} {errors['gauss-newton'][t - 1]:13.2f}")
print(f"mean over the {len(checkpoints)} steps: EKF-SLAM {errors['ekf'][checkpoints - 1].mean():.2f} m, "
      f"GN on the data to t {relinearised.mean():.2f} m, GN on all the data {errors['gauss-newton'][checkpoints - 1].mean():.2f} m")

# %% [markdown]
# On average both gains are real: relinearising alone lowers the EKF's error,
# and the data that came after lower it again (not at every step: at a few
# steps the relinearising filter is no better than the EKF). At the last step the two
# Gauss-Newton columns are the same estimate, and the whole gap to the EKF
# there is the linearisation.
#
# ## What a loop closure does
#
# The car closes its first loop when it sees again a landmark it first saw
# at least 40 steps earlier. Run the smoother on the data up to the step
# before, and again with that one step more.

# %%
first_seen = {}
closure = None
for t, j in zip(data.obs_step, data.obs_landmark):
    if j in first_seen and t - first_seen[j] >= 40:
        closure = int(t)
        break
    first_seen.setdefault(j, t)


def smooth(upto):
    """Gauss-Newton on the first `upto` steps, started from the EKF on the same data."""
    part = data.truncate(upto)
    return part, se.GaussNewtonSmoother(model, progress=False).run(part, initial=se.EKFSLAM(model, progress=False).run(part))


before_data, before = smooth(closure)
after_data, after = smooth(closure + 1)
moved = np.linalg.norm(after.poses[:closure, :2] - before.poses[:closure, :2], axis=1)
error_before = np.linalg.norm(before.poses[:closure, :2] - data.true_poses[:closure, :2], axis=1)
error_after = np.linalg.norm(after.poses[:closure, :2] - data.true_poses[:closure, :2], axis=1)
sd_before = np.sqrt(np.trace(before.pose_covs[closure - 1, :2, :2]))
sd_after = np.sqrt(np.trace(after.pose_covs[closure - 1, :2, :2]))
print(f"loop closure at step {closure} (landmark first seen at step {first_seen[j]})")
print(f"one more step of data moves past poses by up to {moved.max():.2f} m (mean {moved.mean():.2f} m)")
print(f"mean error of poses 0..{closure - 1}: {error_before.mean():.2f} m before, {error_after.mean():.2f} m after")
print(f"position sd of pose {closure - 1}: {sd_before:.2f} m before, {sd_after:.2f} m after")

# %%
fig, ax = plt.subplots(figsize=(7, 6))
ax.plot(*data.true_poses[:closure + 1, :2].T, "-", color="0.2", lw=1, label="true path")
ax.plot(*before.poses[:, :2].T, "-", color="tab:orange", lw=1.5, label=f"smoothed with data to step {closure - 1}")
ax.plot(*after.poses[:, :2].T, "-", color="tab:green", lw=1.5, label=f"smoothed with data to step {closure}")
ax.quiver(*before.poses[:closure, :2].T, *(after.poses[:closure, :2] - before.poses[:closure, :2]).T,
          angles="xy", scale_units="xy", scale=1, width=0.003, color="tab:green", alpha=0.7)
plot_landmarks(world.landmarks[j][None], ax, label="the landmark seen again")
finish_map(ax, "A loop closure moves the whole past path")
plt.show()

# %% [markdown]
# One measurement of a known landmark pulls the end of the loop onto it, and
# the smoother spreads the correction back along the whole loop, through the
# chain of motion factors: the arrows show each past pose moving. The
# uncertainty of the pose just before the closure collapses.
#
# A filter cannot do this. EKF-SLAM keeps only the *current* pose: its
# estimate of step 30 was reported at step 30 and is never revisited. The
# loop closure still helps it, through the correlations in its covariance:
# the current pose and the landmarks move. But its record of the past
# stays as it was. That is the whole difference between the two families,
# in one figure.
#
# ### A smoother at work
#
# A smoother does not step through time; it improves the *whole* path at once, iteration by
# iteration. Here is the structured variational smoother (lesson 5) on the data up to the
# loop closure, started from dead reckoning: each frame is the mean of $q$ and its 2σ
# ellipses after one more iteration, beside the objective it climbs, the ELBO. The whole path
# bends into place together: the first iteration leaves the ELBO far below its end (printed
# below), the second brings it within a few nats of it, and the later iterations only polish.

# %%
from slamedu.plotting.animation import show, variational_animation, variational_snapshots

loop_data = data.truncate(closure + 1)
snapshots = variational_snapshots(
    lambda k: se.VariationalSmoother(model, family="structured", max_iterations=k, seed=0, progress=False),
    loop_data, range(1, 13))
print("ELBO after each iteration [nats]:", [round(est.info["elbo"]) for _, est in snapshots])
print("converged after", next((est.info["iterations"] for _, est in snapshots if est.info["converged"]), None),
      "iterations")
show(variational_animation(snapshots, loop_data, title="The structured variational fit on the first loop"))

# %% [markdown]
# ## A smoother needs a starting point
#
# Gauss-Newton finds a *local* optimum. Started from dead reckoning, which
# is several metres off after a lap, it can settle in the wrong one: a loop
# closed onto the wrong landmark positions, consistent enough with the data
# that no small step improves it.

# %%
from_dead_reckoning = se.GaussNewtonSmoother(model, max_iterations=300, progress=False).run(data)
from_ekf = estimates["gauss-newton"]
print(f"Gauss-Newton from dead reckoning: pose RMSE {se.metrics.summary(from_dead_reckoning, data)['pose_rmse']:.2f} m "
      f"after {from_dead_reckoning.info['iterations']} iterations")
print(f"Gauss-Newton from the EKF:        pose RMSE {se.metrics.summary(from_ekf, data)['pose_rmse']:.2f} m "
      f"after {from_ekf.info['iterations']} iterations")

# %% [markdown]
# Started from the filter, the smoother converges in a handful of
# iterations to a much better answer. This is how practical SLAM systems
# work: a filter (or an incremental smoother) keeps a good estimate as the
# data arrive, and the batch smoother refines it.
#
# ## Whose uncertainty is honest?
#
# Every estimate comes with a covariance. The normalised estimation error
# squared,
#
# $$ \epsilon_t = e_t^\top P_t^{-1} e_t, \qquad e_t = \hat s_t - s_t, $$
#
# is $\chi^2_3$-distributed if the covariance $P_t$ is right, so its average
# over $N$ runs should stay inside a band around 3. Above the band, the
# estimator claims more certainty than it has (overconfident); below, less.
# We run every estimator on the same smaller circuit with different noise
# draws.

# %%
mc_world = se.scenarios.circuit(150, 20, seed=2, motion_std=(0.1, 0.1, 0.02))
# N_RUNS noise draws of the same world, every estimator on each; n_jobs=-1 would use every core
# (the numbers are the same whatever n_jobs: each world has its own seeds).
study = se.experiments.study(mc_world, METHODS, N_RUNS, seed=100, n_jobs=1, progress=False,
                             options=se.estimators.Options(n_particles=200, progress=False))
nees = {method: np.array([world_result.pose_nees[method] for world_result in study]) for method in METHODS}
lo, hi = se.metrics.chi2_band(3, N_RUNS)
print(f"95% band for the mean of {N_RUNS} runs: [{lo:.2f}, {hi:.2f}]")
print(f"{'method':24s} {'average NEES':>12s} {'median step':>12s}   steps inside the band / above it / below it")
inside = {}
for method, values in nees.items():
    mean = values.mean(axis=0)
    inside[method] = np.mean((mean >= lo) & (mean <= hi))
    print(f"{LABEL[method]:24s} {mean.mean():12.4g} {np.median(mean):12.4g}   {inside[method]:6.0%} "
          f"{np.mean(mean > hi):6.0%} {np.mean(mean < lo):6.0%}")
# How much a smaller study would have said: the same worlds split into draws of DRAW, each against its own band
lo_draw, hi_draw = se.metrics.chi2_band(3, DRAW)
print(f"\nsteps in the band [{lo_draw:.2f}, {hi_draw:.2f}] of the mean of {DRAW} runs, in each draw of {DRAW} worlds:")
for method, values in nees.items():
    draws = [values[k:k + DRAW].mean(axis=0) for k in range(0, N_RUNS, DRAW)]
    print(f"{LABEL[method]:24s} " + "  ".join(f"{np.mean((d >= lo_draw) & (d <= hi_draw)):4.0%}" for d in draws))

# A mean over runs is pulled by a few bad runs: each world's own average NEES
print(f"\n{'method':24s} {'median world':>12s} {'worst world':>12s}  worlds averaging above 10  (a world's NEES averaged over its steps)")
for method, values in nees.items():
    per_world = values.mean(axis=1)
    print(f"{LABEL[method]:24s} {np.median(per_world):12.4g} {per_world.max():12.4g}  {np.sum(per_world > 10):4d} of {N_RUNS}")


def first_closure(run_data, gap=40):
    """The first step that sees again a landmark first seen at least `gap` steps earlier (as in the loop closure above)."""
    seen = {}
    for t, j in zip(run_data.obs_step, run_data.obs_landmark):
        if j in seen and t - seen[j] >= gap:
            return int(t)
        seen.setdefault(j, t)


closures = [first_closure(se.simulate(mc_world, seed=world_result.data_seed)) for world_result in study]
c = min(closures)
ekf_mean = nees["ekf"].mean(axis=0)
in_band = (ekf_mean >= lo) & (ekf_mean <= hi)
print(f"\nfirst loop closure of the {N_RUNS} worlds: step {min(closures)} to {max(closures)}")
print(f"EKF-SLAM's mean NEES in the band: {in_band[:c].mean():.0%} of steps 0-{c - 1}, "
      f"{in_band[c:].mean():.0%} of steps {c}-{len(ekf_mean) - 1}")
fast_mean = nees["fastslam"].mean(axis=0)
print(f"{LABEL['fastslam']}'s mean NEES: within a factor of two of 3 at "
      f"{np.mean((fast_mean[:c] > 1.5) & (fast_mean[:c] < 6)):.0%} of steps 0-{c - 1} (median {np.median(fast_mean[:c]):.3g}), "
      f"median {np.median(fast_mean[c:]):.3g} over steps {c}-{len(fast_mean) - 1}")
bad = nees["ekf"].mean(axis=1) > 10
before = np.array([world_result.pose_errors["ekf"][:c].max() for world_result in study])
print(f"EKF-SLAM's largest position error before step {c}: median {np.median(before[bad]):.1f} m in the {bad.sum()} "
      f"worlds averaging above 10, {np.median(before[~bad]):.1f} m in the others")

# %%
# One panel per method, each with its own axis: linear where the curve stays within a few times the
# band, logarithmic where it spans orders of magnitude. The grey strip is the band in every panel.
fig, axes = plt.subplots(len(METHODS), 1, figsize=(10, 2.1 * len(METHODS)), sharex=True)
for ax, method in zip(axes, METHODS):
    mean = nees[method].mean(axis=0)
    log = mean.max() > 10 * hi
    plot_nees(ax, nees[method], dof=3, label="mean NEES", color=method_color(method), log=log)
    ax.get_legend().remove()
    ax.set(xlabel="", ylabel="NEES" + (" (log)" if log else ""))
    if not log:
        ax.set_ylim(0, max(2 * hi, 1.1 * mean.max()))
    ax.set_title(f"{LABEL[method]}: {inside[method]:.0%} of the steps in the band", fontsize="medium", loc="left")
axes[-1].set_xlabel("step")
handles, labels = axes[0].get_legend_handles_labels()
handles[0] = plt.Line2D([], [], color="0.2", lw=1.5)  # the curve's colour is each panel's method's
fig.legend(handles, ["mean NEES (each method's colour)"] + labels[1:], loc="upper center", ncol=3, frameon=False,
           bbox_to_anchor=(0.5, 1.0))
fig.suptitle(f"Pose NEES, mean of {N_RUNS} runs, against its 95% band", y=1.03)
fig.tight_layout()
plt.show()

# %% [markdown]
# With 100 runs the band is narrow, and no estimate is below it. Read each panel with the
# printed numbers.
#
# - **Gauss-Newton's Laplace covariance** is consistent: its mean NEES is in the band at 99%
#   of the steps (3.095 on average). It keeps the correlations between consecutive poses, and
#   its Gaussian describes this posterior well.
# - **Structured VI** is a little overconfident: 4.126 on average, above the band at 92% of
#   the steps. It maximises the ELBO, which means minimising $\mathrm{KL}(q \,\|\, p)$, and
#   that divergence prefers a $q$ narrower than the posterior (lesson 5 shows the same on the
#   seed world).
# - **EKF-SLAM** is in the band at 100% of the steps before the first loop closure (step 62
#   or 63 in every world) and at none after it. A few worlds do it: in 6 of the 100 its NEES
#   averages above 10 over the run (the worst 299.8, against 3.238 for the median world). In
#   those worlds the EKF reaches the closure far off (its largest position error before the
#   closure has a median of 8.0 m there, 3.6 m in the others); the re-sighting of an old
#   landmark shrinks its covariance at once, more than its single linearised update corrects
#   the estimate. A mean over runs is that sensitive to a few bad runs, and an EKF that goes
#   wrong at a loop closure does not know it.
# - **Mean-field** variational inference and **FastSLAM** are overconfident by orders of
#   magnitude (530.8 and 2.146e+09 on average, log axes in their panels; in the median world
#   297.4 and 757.4, against the 3 of a consistent estimate). FastSLAM, like the EKF, changes
#   at the first loop closure: before it its mean NEES stays within a factor of two of 3
#   (median 3.54, just above the band), after it the median step is 594. Mean-field is a
#   known effect: a factorised Gaussian fitted by minimising $\mathrm{KL}(q \,\|\, p)$ matches
#   the *conditional* variances of the posterior, $1/\Lambda_{ii}$, which are far smaller than
#   its marginal variances when poses are strongly correlated, as along a chain (lesson 5).
#   FastSLAM's particles collapse onto few ancestors (lesson 4), and its covariance is the
#   spread of a cloud that has lost its diversity.
#
# **How many runs?** Split the same 100 worlds into four draws of 25, each read against the
# wider band of 25 runs: Gauss-Newton is in the band at 31%, 100%, 89% and 98% of the steps,
# structured VI at 1%, 67%, 97% and 75%. A verdict from 25 runs depends on which 25 worlds
# were drawn. More worlds cost only time, and `se.experiments.study(..., n_jobs=-1)` spreads
# them over every core, with the same numbers whatever the number of processes (each world has
# its own seeds).
#
# The seed world shows what a *wrong* model does: with the seed's assumed
# motion noise, ten times too small, the EKF's NEES is far above even the
# wide band of a single run, while with the matched model it sits inside it.

# %%
seed_world = se.scenarios.seed()
seed_data = se.simulate(seed_world, seed=0)
for matched in (False, True):
    est = se.EKFSLAM(seed_world.model(matched=matched), progress=False).run(seed_data)
    print(f"EKF on the seed world, {'matched' if matched else 'seed'} model: average NEES "
          f"{se.metrics.summary(est, seed_data)['nees']:.1f} (band for one run: "
          f"[{se.metrics.chi2_band(3)[0]:.2f}, {se.metrics.chi2_band(3)[1]:.2f}])")

# %% [markdown]
# ## The maps
#
# Finally, the map and path of every estimate over the truth, with 2σ
# ellipses (landmarks never observed are left out: their estimate is just the
# prior). The filters' laps fan out around the true path, FastSLAM's most,
# and FastSLAM's landmarks sit furthest from the stars (its map error in the
# first table is more than three times that of Gauss-Newton and structured VI, the
# EKF's more than twice); the
# smoothers' laps lie on top of one another and of the truth. FastSLAM's
# landmark ellipses are mostly too small to see: the overconfidence of the
# NEES plot, drawn on the map.

# %%
fig = plot_comparison(data, estimates, title="Every estimate of the same run (matched model)")
plt.show()

# %% [markdown]
# ## Summary
#
# - A filter's estimate of step $t$ uses the data up to $t$; a smoother's uses
#   all of it. The smoothers' errors are lower, and their lead over the EKF
#   grows along the run: a smoother uses the data that came after *and*
#   relinearises, and at the last step only the second is left.
# - A loop closure moves the whole past path in a smoother; a filter keeps
#   only its current pose, so its past estimates never improve.
# - Gauss-Newton finds a local optimum: start it from a filter's estimate.
# - Over 100 runs Gauss-Newton's Laplace covariance is consistent; structured VI is a little
#   overconfident; EKF-SLAM is consistent until its first loop closure, where it goes wrong in
#   a few worlds that pull the mean above the band; mean-field VI and FastSLAM are
#   overconfident by orders of magnitude, each for a reason we can name. A study of 25 runs
#   can say otherwise: its verdict depends on the draw. With a wrong noise model, the EKF is
#   overconfident too.
#
# ## Exercises
#
# **1. NEES.** Write `pose_nees(estimate, cov, truth)` for one pose. Mind the heading.

# %%
from slamedu.exercises import lesson06


def pose_nees(estimate, cov, truth):
    raise NotImplementedError  # your code here


lesson06.check_pose_nees(pose_nees)

# %% [markdown]
# **2. The band.** Write `nees_band(dof, n_runs, confidence)` returning the two-sided band
# that the *average* NEES of `n_runs` independent runs stays in with probability
# `confidence`. (Hint: $N$ times the average is $\chi^2_{N \cdot \mathrm{dof}}$; use `scipy.stats.chi2.ppf`.)

# %%
def nees_band(dof, n_runs, confidence):
    raise NotImplementedError  # your code here


lesson06.check_nees_band(nees_band)

# %% [markdown]
# **3. Smoothing by hand.** For a 1-D random walk $x_t = x_{t-1} + w_t$ measured as
# $z_t = x_t + v_t$, the Kalman filter gives filtered and predicted means and variances
# (`lesson06.kalman_filter_1d`). Write the Rauch-Tung-Striebel backward pass that turns them
# into smoothed ones: from the last step back, with $C_t = P_{t|t} / P_{t+1|t}$,
# $m_t = m_{t|t} + C_t (m_{t+1} - m_{t+1|t})$ and $P_t = P_{t|t} + C_t^2 (P_{t+1} - P_{t+1|t})$.
# The checker compares your result with the exact posterior.

# %%
def rts_backward(filtered_mean, filtered_var, predicted_mean, predicted_var, q):
    raise NotImplementedError  # your code here


lesson06.check_rts_backward_pass(rts_backward)
