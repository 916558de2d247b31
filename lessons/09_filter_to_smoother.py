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
# # Lesson 9 — From filter to smoother
#
# Lesson 6 set two camps against each other: filters, which estimate pose $t$ from the data up
# to $t$ and never look back, and smoothers, which use all the data at once. Between them is a
# **dial**. A *fixed-lag smoother* keeps the last $L + 1$ poses and every landmark seen so far in
# a window, re-solves the window by Gauss-Newton with every measurement it touches at each step,
# and folds the pose that leaves the window into a Gaussian prior on what remains
# (*marginalisation*). Lag 0 is a filter (an iterated EKF); a lag longer than the run is the
# batch smoother. Turning the dial, we watch accuracy, consistency and cost change together.
#
# **What you will learn**
#
# - what a fixed-lag smoother does at each step, and why lag 0 is an (iterated) EKF;
# - how the error of the online estimate, and of the estimate $L$ steps later, depends on $L$;
# - what marginalisation does to the information matrix: the *fill-in*;
# - first-estimate Jacobians (FEJ), a fix for the prior's stale linearisation, on and off;
# - what a lag costs per step;
# - what the dial does on a recorded run.

# %%
import dataclasses
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.exercises import lesson09
from slamedu.plotting import method_color, method_label, plot_nees

N_RUNS = 12
plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## The two ends of the dial
#
# Lesson 6's world: a circuit with 40 landmarks, 300 steps, heading noise 0.02 rad per step, and
# the simulation's own noise as the model. EKF-SLAM is one end, the Gauss-Newton smoother
# (started from the EKF, as lesson 6 taught) the other.

# %%
world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
data = se.simulate(world, seed=2)
model = world.model()
T = data.n_steps
ekf = se.EKFSLAM(model, progress=False).run(data)
gauss_newton = se.GaussNewtonSmoother(model, tolerance=1e-12, progress=False).run(data, initial=ekf)  # tight: the dial's far end is compared with it
lap = world.route.length / world.route.speed
ends = {"ekf": se.metrics.summary(ekf, data), "gauss-newton": se.metrics.summary(gauss_newton, data)}
print(data)
print(f"one lap is about {lap:.0f} steps")
for name, row in ends.items():
    print(f"{method_label(name):22s} pose rmse {row['pose_rmse']:.3f} m")

# %% [markdown]
# ## The fixed-lag smoother, step by step
#
# At step $t$ the window holds the poses $s_{t-L}, \dots, s_t$ and every landmark seen so far.
# Its cost is the sum of the squared whitened residuals of every factor inside it, plus a
# quadratic prior that stands for everything already folded away:
#
# 1. add $s_t = f(s_{t-1}, u_t)$ and its motion factor;
# 2. if the window holds $L + 2$ poses, **marginalise** the oldest, $s_a$: linearise the factors
#    that touch it, $\tfrac12 \delta^\top H \delta + g^\top \delta$, and replace them by the
#    Schur complement on the rest, $H' = H_{bb} - H_{ba} H_{aa}^{-1} H_{ab}$,
#    $g' = g_b - H_{ba} H_{aa}^{-1} g_a$;
# 3. add the measurements of step $t$ and run Gauss-Newton on the window.
#
# Gauss-Newton need not solve for every landmark: one that no pose of the window measures enters
# the cost only through the Gaussian prior, so its best value follows from the others in closed
# form (the Gaussian's conditional mean). Each iteration solves for the window's poses and the
# landmarks they measure, the *active* unknowns, and the prior over the whole map is kept as a
# mean and a covariance, updated at each marginalisation as an EKF updates its own.
#
# The estimate of $s_t$ right after step $t$ is the **online** estimate, what a filter reports:
# `Estimate.poses`. The estimate of $s_t$ when it leaves the window uses the data up to $t + L$:
# `Estimate.posterior.lagged_poses`. With $L = 0$ step 2 is the EKF's prediction (marginalising
# the previous pose through the motion factor) and step 3 its update, iterated.
#
# ## Turning the dial
#
# Run it for $L = 0, 1, 2, 5, 10, 20, 50$ and $T$, and record the error of both estimates, the
# NEES of the online one (lesson 6: it should be $\chi^2_3$, so inside the 95% band
# $[0.22, 9.35]$ at about 95% of the steps) and the median time per step (the faster of two
# runs for the short lags: other programs on the machine slow a run down, never speed it up).
#
# **Predict before looking (exercise 2).** The *lagged* estimate of pose $t$ uses the
# measurements up to $t + L$. Before the next cell runs, predict the lag after which the lagged
# error stops falling fast (the window still shorter than a lap). Hint: a measurement of a
# landmark helps the poses that saw the same landmark; how many consecutive steps does a landmark
# stay in view (`data.obs_step`, `data.obs_landmark`)? Your prediction is checked after the dial
# has run on several draws of the noise, against the first lag whose mean lagged error is within
# 20% of the best lag shorter than a lap.

# %%
my_prediction = None  # your predicted lag (an integer number of steps), before the dial runs

# %%
LAGS = [0, 1, 2, 5, 10, 20, 50, T]
lo, hi = se.metrics.chi2_band(3)
dial = {}
for lag in LAGS:
    est = se.FixedLagSmoother(model, lag=lag, progress=False).run(data)
    lagged = dataclasses.replace(est, poses=est.posterior.lagged_poses, pose_covs=est.posterior.lagged_pose_covs)
    nees = se.metrics.pose_nees(est, data)
    if lag < T:
        again = se.FixedLagSmoother(model, lag=lag, progress=False).run(data)
        step_s = min(np.median(est.info["step_times_s"]), np.median(again.info["step_times_s"]))
    else:
        step_s = np.median(est.info["step_times_s"])
    dial[lag] = {
        "estimate": est,
        "online": se.metrics.summary(est, data)["pose_rmse"],
        "lagged": se.metrics.summary(lagged, data)["pose_rmse"],
        "nees": nees.mean(), "in_band": np.mean((nees >= lo) & (nees <= hi)),
        "ms": 1e3 * step_s, "window": est.info["max_window"], "active": est.info["max_active"],
    }
print(f"band [{lo:.2f}, {hi:.2f}]")
print(f"{'L':>4} {'online rmse':>11} {'lagged rmse':>11} {'mean NEES':>9} {'in band':>7} {'ms/step':>7} {'window':>6} {'active':>6}")
for lag, row in dial.items():
    print(f"{lag:>4} {row['online']:>11.3f} {row['lagged']:>11.3f} {row['nees']:>9.2f} {row['in_band']:>7.0%} "
          f"{row['ms']:>7.2f} {row['window']:>6} {row['active']:>6}")
print(f"EKF-SLAM: {1e3 * np.median(ekf.info['step_times_s']):.2f} ms per step")
gap = np.abs(dial[T]["estimate"].posterior.lagged_poses[:, :2] - gauss_newton.poses[:, :2]).max()
print(f"L = T against Gauss-Newton: largest difference in position {gap:.1e} m")

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 5))
x = np.arange(len(LAGS))
axes[0].plot(x, [dial[lag]["online"] for lag in LAGS], "o-", color=method_color("fixed-lag"), label="online: pose t given data to t")
axes[0].plot(x, [dial[lag]["lagged"] for lag in LAGS], "s--", color="k", label="lagged: pose t given data to t + L")
axes[0].axhline(ends["ekf"]["pose_rmse"], color=method_color("ekf"), ls=":", label="EKF-SLAM")
axes[0].axhline(ends["gauss-newton"]["pose_rmse"], color=method_color("gauss-newton"), ls=":", label=method_label("gauss-newton"))
axes[0].set(ylabel="pose rmse [m]", title="Accuracy")
axes[1].plot(x, [dial[lag]["nees"] for lag in LAGS], "o-", color=method_color("fixed-lag"), label="mean NEES, online")
axes[1].axhspan(lo, hi, color="0.6", alpha=0.3, label="95% χ²(3) band, one step")
axes[1].axhline(3, color="0.3", lw=0.8, ls=":")
axes[1].set(ylabel="NEES", title="Consistency")
axes[2].plot(x, [dial[lag]["ms"] for lag in LAGS], "o-", color=method_color("fixed-lag"), label="fixed-lag smoother")
axes[2].axhline(1e3 * np.median(ekf.info["step_times_s"]), color=method_color("ekf"), ls=":", label="EKF-SLAM")
axes[2].set(ylabel="median time per step [ms]", title="Cost", yscale="log")
for ax in axes:
    ax.set_xticks(x, [str(lag) if lag < T else f"T={T}" for lag in LAGS])
    ax.set_xlabel("lag L")
    ax.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)  # below: off the data
plt.tight_layout()
plt.show()

# %% [markdown]
# ### One draw, or many
#
# On this draw of the noise $L = 1$ is *worse* than $L = 0$ and than the EKF (the table's first
# two rows), although it uses more data. Is that what a lag of 1 does, or what this draw does?
# The error of one run is dominated by a few large errors that the whole path shares (a heading
# error early on turns everything after it), so one run cannot tell. Run the short lags, the EKF
# and the iterated EKF again on 12 draws of the noise (this draw among them).

# %%
SHORT = [lag for lag in LAGS if lag < lap]
draws = {"ekf": [], "iekf": [], **{lag: [] for lag in SHORT}}
for draw_seed in range(2, 2 + N_RUNS):
    draw = se.simulate(world, seed=draw_seed)
    draws["ekf"].append(se.metrics.summary(se.EKFSLAM(model, progress=False).run(draw), draw)["pose_rmse"])
    draws["iekf"].append(se.metrics.summary(se.IteratedEKF(model, progress=False).run(draw), draw)["pose_rmse"])
    for lag in SHORT:
        est = se.FixedLagSmoother(model, lag=lag, progress=False).run(draw)
        lagged = dataclasses.replace(est, poses=est.posterior.lagged_poses, pose_covs=est.posterior.lagged_pose_covs)
        draws[lag].append(se.metrics.summary(lagged, draw)["pose_rmse"])
draws = {key: np.array(values) for key, values in draws.items()}
print(f"pose rmse over {N_RUNS} draws (simulation seeds 2..{1 + N_RUNS}; this lesson's draw is seed 2), "
      "the fixed-lag smoother's lagged estimate")
print(f"{'':>27} {'mean':>6} {'median':>6}")
for key, values in draws.items():
    name = method_label(key) if isinstance(key, str) else f"fixed-lag smoother (L={key})"
    print(f"{name:>27} {values.mean():6.3f} {np.median(values):6.3f}")
print(f"L = 1 worse than L = 0 on {np.sum(draws[1] > draws[0])} of {N_RUNS} draws; "
      f"L = 2 worse than L = 1 on {np.sum(draws[2] > draws[1])} of {N_RUNS}")
runs_in_view = []  # how many consecutive steps a landmark stays in view, on this lesson's draw
for j in range(data.n_landmarks):
    seen_at = np.unique(data.obs_step[data.obs_landmark == j])
    runs_in_view += [len(run) for run in np.split(seen_at, np.flatnonzero(np.diff(seen_at) > 1) + 1) if len(run)]
print(f"a landmark stays in view for {np.median(runs_in_view):.0f} consecutive steps (median over its passes)")
mean_lagged = [draws[lag].mean() for lag in SHORT]
lesson09.check_flattening_prediction(my_prediction, SHORT, mean_lagged, tolerance=0.2)

# %% [markdown]
# Three things to read off the tables and the figure.
#
# - **Accuracy.** The dip at $L = 1$ is this draw's: over the 12 draws $L = 1$ is worse than
#   $L = 0$ on only 3, and the mean lagged error falls with every lag. It falls fast over the
#   first five lags (from 1.234 m to 0.985 m), about the time a landmark stays in view, and
#   slowly after that (0.848 m at $L = 50$): once the window spans the steps that see the same
#   landmarks, the older poses share few measurements with the new ones. On this draw the lagged
#   error falls again when the window is longer than a lap, so that it holds the loop closures
#   (the row $L = T$).
# - **The far end is the batch smoother.** With $L = T$ nothing is ever marginalised and the
#   final window is Gauss-Newton's problem: the smoothed path agrees with it to the solver's
#   tolerance (the printed difference). The online estimate at $L = T$ is still an online
#   estimate: pose $t$ given the data up to $t$.
# - **Cost.** The window holds every landmark seen (the `window` column), but Gauss-Newton solves
#   only for the active unknowns (the `active` column): the window's poses and the landmarks they
#   measure. They grow with the lag, and at $L = T$ the window is the whole problem and each step
#   re-solves it. The time per step (`ms/step`, measured on this machine, so it varies from run
#   to run) follows them. A small lag pays for its Gauss-Newton iterations, each of which
#   evaluates the motion and sensor models on the whole window, where the EKF evaluates them once
#   per measurement (its time is printed under the table); `benchmarks/bench_fixed_lag.py` makes
#   the same comparison on a larger map, with more landmarks in view and a larger covariance to
#   update.
#
# ## What marginalisation does to the information matrix
#
# The batch problem's information matrix $J^\top J$ is sparse: a pose touches its neighbours and
# the landmarks it sees. Marginalising a pose joins everything it touched: the landmarks it saw
# and the next pose become directly coupled. After many steps the prior couples every landmark
# with every other, a dense block, although no single factor ever linked two landmarks.

# %%
step = 120
windowed = se.FixedLagSmoother(model, lag=5, record_window_at=[step], progress=False).run(data)
window = windowed.info["window_at"][step]
upto = data.truncate(step + 1)
graph = se.FactorGraph(model, upto)
full = se.GaussNewtonSmoother(model, progress=False).information_matrix(upto, graph.initial_guess()).toarray()
seen = window.landmark_ids
order = np.concatenate([graph.pose_index(np.arange(step + 1)).ravel(), graph.landmark_index(seen).ravel()])
full = full[np.ix_(order, order)]
n_window_poses = 3 * len(window.steps)
full_landmarks = full[3 * (step + 1):, 3 * (step + 1):]
window_landmarks = window.information[n_window_poses:, n_window_poses:]
fill = {name: np.mean(np.abs(block) > 1e-12) for name, block in
        (("batch", full_landmarks), ("window", window_landmarks))}
print(f"step {step}: batch information {full.shape[0]} unknowns, window {window.information.shape[0]}")
print(f"landmark-landmark block non-zero: batch {fill['batch']:.0%}, window after marginalisation {fill['window']:.0%}")

fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
axes[0].spy(np.abs(full) > 1e-12, markersize=0.6, color="tab:blue")
axes[0].set_title(f"batch information, steps 0..{step} ({full.shape[0]} unknowns)")
axes[1].spy(np.abs(window.information) > 1e-12, markersize=1.5, color=method_color("fixed-lag"))
axes[1].set_title(f"fixed-lag window at step {step}, L = 5 ({window.information.shape[0]} unknowns)")
for ax, boundary in ((axes[0], 3 * (step + 1)), (axes[1], n_window_poses)):
    ax.axhline(boundary - 0.5, color="0.4", lw=0.8)
    ax.axvline(boundary - 0.5, color="0.4", lw=0.8)
    ax.set_xlabel("unknown (poses, then landmarks)")
    ax.set_ylabel("unknown")
plt.tight_layout()
plt.show()

# %% [markdown]
# The lines separate poses (top left) from landmarks (bottom right). In the batch matrix the
# landmark block is diagonal: landmarks are linked only through the poses. In the window it is
# dense: the fill-in of marginalisation. A fixed-lag smoother's prior *is* the EKF's Gaussian
# over the map, marginalised pose by pose, so it keeps it as the EKF does, a mean and a dense
# covariance, and pays the EKF's price for it: each marginalisation updates that covariance in
# time quadratic in the map's size. The matrix drawn here is formed only on request.
#
# ## First-estimate Jacobians
#
# The prior was linearised at the estimate its variables had when it was formed. Gauss-Newton
# later moves those variables and evaluates the new factors' Jacobians elsewhere, so the
# linearised problem combines two linearisation points. Huang, Mourikis and Roumeliotis showed
# that this can make the estimator see information that the nonlinear problem does not have
# (about the global position and heading, which no measurement determines) and become
# overconfident. Their fix, *first-estimate Jacobians*, evaluates every Jacobian of a variable in
# the prior at its first estimate (`fej=True`). We compare both over several noise draws on
# lesson 6's smaller Monte Carlo circuit.

# %%
mc_world = se.scenarios.circuit(150, 20, seed=2, motion_std=(0.1, 0.1, 0.02))
mc_model = mc_world.model()
FEJ_LAGS = [0, 5]
fej_nees = {(lag, fej): [] for lag in FEJ_LAGS for fej in (False, True)}
fej_rmse = {key: [] for key in fej_nees}
for run in range(N_RUNS):
    run_data = se.simulate(mc_world, seed=100 + run)
    for lag, fej in fej_nees:
        est = se.FixedLagSmoother(mc_model, lag=lag, fej=fej, progress=False).run(run_data)
        fej_nees[lag, fej].append(se.metrics.pose_nees(est, run_data))
        fej_rmse[lag, fej].append(se.metrics.summary(est, run_data)["pose_rmse"])
mc_lo, mc_hi = se.metrics.chi2_band(3, N_RUNS)
print(f"95% band for the mean of {N_RUNS} runs: [{mc_lo:.2f}, {mc_hi:.2f}]")
for (lag, fej), values in fej_nees.items():
    mean = np.mean(values, axis=0)
    print(f"L = {lag}, fej={fej!s:5}: average NEES {mean.mean():.2f}, steps in band {np.mean((mean >= mc_lo) & (mean <= mc_hi)):.0%}, "
          f"pose rmse {np.mean(fej_rmse[lag, fej]):.3f} m")

fig, axes = plt.subplots(1, 2, figsize=(13, 4), sharey=True)
for ax, lag in zip(axes, FEJ_LAGS):
    plot_nees(ax, np.array(fej_nees[lag, False]), label="Jacobians at the current estimate", color=method_color("fixed-lag"))
    plot_nees(ax, np.array(fej_nees[lag, True]), label="first-estimate Jacobians", color="tab:purple", band=False)
    ax.set_title(f"online NEES, L = {lag}, mean of {N_RUNS} runs")
    ax.get_legend().remove()  # one legend for both, below them
fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize="small", frameon=False)
fig.tight_layout(rect=(0, 0.08, 1, 1))  # the legend below both panels, off the data
plt.show()

# %% [markdown]
# On this world FEJ does not make the estimate more consistent: its average NEES is higher
# than without it, at both lags, and it leaves the band at more steps. With
# landmarks in view at every step and a matched model, the spurious information that FEJ removes
# is small next to the real information, while FEJ's own price is paid in full: its Jacobians no
# longer match the residuals (each landmark's Jacobians stay at its first, rough estimate), so
# Gauss-Newton settles where the *linearised* gradient is zero, not quite at the window's
# minimum. The inconsistency Huang and colleagues measured grows where the global heading is
# poorly pinned down for long stretches: sparse landmarks, long runs, large heading noise. A
# method that fixes a real problem can cost more than it saves on a problem that does not have it.
#
# ## The iterated EKF
#
# `se.IteratedEKF` is EKF-SLAM whose measurement update is Gauss-Newton (Bell and Cathey 1993):
# it relinearises the measurement model at each iterate, at most 5 times by default. It is the
# EKF's code with one method replaced. Its step is controlled as the smoothers' are: a
# Gauss-Newton step that would raise the update's cost
# $\tfrac12 \lVert x - \mu \rVert^2_{P^{-1}} + \tfrac12 \lVert z - h(x) \rVert^2_{R^{-1}}$ is
# halved until it does not (far from the answer a full step can overshoot), and the update stops
# when the next step would lower the cost by almost nothing. It matches the fixed-lag smoother at
# $L = 0$ except where they differ by construction: the EKF places a new landmark from its first
# sighting alone, the smoother also multiplies in the landmark prior
# (`tests/estimators/filters/test_iekf.py` shows the gap vanish as the prior widens).

# %%
iterated = se.IteratedEKF(model, progress=False)  # the default: at most 5 iterations per update
iekf = iterated.run(data)
iekf_long = se.IteratedEKF(model, iterations=50, progress=False).run(data)
lag0 = dial[0]["estimate"]
steps_taken = np.array(iekf.info["update_iterations"])
print(f"EKF-SLAM                    pose rmse {ends['ekf']['pose_rmse']:.3f} m")
print(f"iterated EKF, 5 iterations  pose rmse {se.metrics.summary(iekf, data)['pose_rmse']:.3f} m")
print(f"iterated EKF, 50 iterations pose rmse {se.metrics.summary(iekf_long, data)['pose_rmse']:.3f} m")
print(f"fixed-lag smoother (L=0)    pose rmse {dial[0]['online']:.3f} m")
print(f"iterated EKF ({iterated.iterations}): {len(steps_taken)} updates, {np.mean(steps_taken >= iterated.iterations):.0%} stopped at the "
      f"iteration limit, {int(np.sum(iekf.info['update_halvings']))} step halvings; with 50 iterations "
      f"{np.mean(np.array(iekf_long.info['update_iterations']) >= 50):.0%} at the limit")
print(f"largest position difference, iterated EKF against the fixed-lag smoother at L = 0: {np.abs(iekf.poses[:, :2] - lag0.poses[:, :2]).max():.3f} m")

# %% [markdown]
# On this draw the iterated EKF is a little behind the EKF (1.147 m against 1.113 m), and so is
# the fixed-lag smoother at $L = 0$ (1.165 m), whose positions stay within 0.107 m of its own at
# every step (they differ by construction, above). The step control did not act here: no step was halved, every full Gauss-Newton
# step lowered its update's cost. About half of the updates (49%) stopped at the 5-iteration
# limit, but iterating until every update has converged (50 iterations, none at the limit)
# changes the error little (1.151 m): each update then reaches its own optimum, which on one draw
# need not be nearer the truth. Over the 12 draws of the table above the iterated EKF is the
# better (mean 1.200 m against EKF-SLAM's 1.502 m, median 1.235 m against 1.276 m).
#
# ## The dial on a recorded run
#
# Lesson 8's recorded run, robot 2 of MR.CLAM dataset 6, with its calibrated model: the first
# 1000 steps (about 200 s of driving). The fixed-lag smoother has no gate and uses every
# measurement with the Gaussian loss (robot 2 hardly needs a gate, lesson 8); the error is the
# ATE, after the best rigid alignment.

# %%
recorded = se.datasets.mrclam(6, robot=2)
real_data, real_model = recorded.data.truncate(1000), recorded.model()
real = {"EKF-SLAM": se.EKFSLAM(real_model, gating=None, progress=False).run(real_data)}
for lag in (0, 10, 50):
    real[f"fixed-lag smoother (L={lag})"] = se.FixedLagSmoother(real_model, lag=lag, progress=False).run(real_data)
print(real_data, f"({real_data.n_steps * recorded.dt:.0f} s of driving)")
for name, est in real.items():
    row = se.metrics.summary(est, real_data)
    line = (f"{name:26s} online ATE {se.metrics.ate(est, real_data):.3f} m, mean NEES {row['nees']:.1f}, "
            f"NEES in band {row['nees_in_band']:.0%}")
    if est.posterior is not None:
        lagged = dataclasses.replace(est, poses=est.posterior.lagged_poses, pose_covs=est.posterior.lagged_pose_covs)
        line += f", lagged ATE {se.metrics.ate(lagged, real_data):.3f} m"
    print(line)

# %% [markdown]
# The lagged estimate improves with the lag here too (its ATE 0.260 m at $L = 0$, 0.247 m at
# $L = 10$, 0.211 m at $L = 50$), and the online one changes little (0.234 m to 0.260 m, EKF-SLAM
# 0.240 m). The NEES is another story: its mean is 10.0 to 13.0 where an honest estimate's is 3,
# and the estimates are inside the band at 41% to 56% of the steps (EKF-SLAM 56%, the fixed-lag
# smoother 41% to 45%) where an honest one is at 95%, lag or no lag. The dial trades linearisation error for time; it cannot repair a noise model
# that is not the robot's (lesson 8: the real errors have heavier tails than any Gaussian).

# %% [markdown]
# ## The cost of lag
#
# Each Gauss-Newton iteration factors the active unknowns, $3(L + 1) + 2k$ with $k$ the landmarks
# measured in the window, so the cost per step is a curve in that size. Fit its log-log slope
# (lesson 7): 3 would be the Cholesky factorisation alone; at these sizes the fixed costs of a
# step (the calls of the motion and sensor models, the prior's update, the Python around them)
# still weigh. `benchmarks/bench_fixed_lag.py` measures the same curve on a 1000-step circuit
# with 100 landmarks, and compares the small lags with EKF-SLAM.

# %%
sizes = np.array([dial[lag]["active"] for lag in LAGS], dtype=float)
times = np.array([dial[lag]["ms"] for lag in LAGS])
slope = np.polyfit(np.log(sizes), np.log(times), 1)[0]
print(f"time per step ~ (active unknowns)^{slope:.2f}")
fig, ax = plt.subplots(figsize=(6, 4))
ax.loglog(sizes, times, "o-", color=method_color("fixed-lag"), label="fixed-lag smoother")
for i, (lag, size, ms) in enumerate(zip(LAGS, sizes, times)):  # labels below and above in turn: neighbours are close
    ax.annotate(f"L={lag}", (size, ms), textcoords="offset points", xytext=(4, -10 if i % 2 == 0 else 6),
                fontsize="small")
ax.set(xlabel="active unknowns in the window (at their most)", ylabel="median time per step [ms]",
       title=f"Cost of lag (log-log slope {slope:.2f})")
ax.legend()
plt.show()

# %% [markdown]
# ## Summary
#
# - A fixed-lag smoother is a dial: $L = 0$ is an (iterated) EKF, $L \ge T$ the batch smoother,
#   and the values between trade accuracy for time.
# - Marginalisation is the Schur complement of the information matrix; it is exact for a
#   linear-Gaussian model (`tests/estimators/smoothers/test_fixed_lag.py` checks the Kalman filter and the RTS
#   smoother) and it fills in: the prior couples every landmark with every other.
# - Averaged over draws of the noise, the lagged error falls fast until the window spans the
#   steps a landmark stays in view, and slowly after; one draw can break the pattern ($L = 1$
#   here), so a lag is judged on many.
# - The iterated EKF, whose Gauss-Newton update halves a step that would raise its cost, is lag
#   0 but for the landmark prior; here it loses to the EKF on one draw and wins on average.
# - On a recorded run the lagged error falls with the lag as well, but no lag makes an estimate
#   consistent when the noise model is not the robot's.
# - First-estimate Jacobians keep the prior's linearisation point; on this world, with
#   landmarks always in view, they do not make the estimate more consistent.
#
# ## Exercises
#
# **1. Marginalise by hand.** Write `marginal_information(information, keep)` that returns the
# information matrix of the marginal on the variables `keep` (the Schur complement). Hint:
# eliminating is not the same as deleting rows and columns.

# %%
def marginal_information(information, keep):
    raise NotImplementedError  # your code here


lesson09.check_schur_complement(marginal_information)

# %% [markdown]
# **2. Where does the error curve flatten?** You predicted it before the dial ran
# (`my_prediction`, in "Turning the dial"), and the checker under the 12 draws' table judged it.
