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
# # Lesson 8 — Real data
#
# Six lessons ran on worlds the package simulates: the noise was Gaussian,
# white, and exactly what the model said (or wrong in a way we chose). Here
# the data come from real robots. Nobody tells us the noise; the odometry log
# has holes; the camera misreads a barcode now and then; and the errors of
# one step are not independent of the next. The estimators are the same.
# What changes is everything around them.
#
# The data are the **UTIAS Multi-Robot Cooperative Localization and Mapping
# dataset** (MR.CLAM): K. Y. K. Leung, Y. Halpern, T. D. Barfoot and
# H. H. T. Liu, "The UTIAS multi-robot cooperative localization and mapping
# dataset", *International Journal of Robotics Research* 30(8):969-974, 2011.
# Five small wheeled robots drove for about 15 minutes among 15 landmarks
# (paper tubes with barcodes) in a 15 m × 8 m room. Each robot logged its
# commanded speed and turn rate (odometry) and the range and bearing of every
# barcode its monocular camera read; a Vicon motion-capture system recorded
# where every robot and landmark really was. Robots 2 and 3 of dataset 6 are
# bundled with the package.
#
# **What you will learn**
#
# - how a recorded run becomes a `Dataset`: fixed steps, held commands, gaps, measurements to their nearest pose;
# - how to calibrate the noise from ground truth, robustly, and why the one-step spread is not enough;
# - how EKF-SLAM and FastSLAM do on robot 2, and what their NEES says there;
# - what a chi-square gate does, on a run that needs it (robot 3) and one that hardly does (robot 2);
# - what changes from the simulated worlds.

# %%
import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.datasets.calibration import grouped_obs_std, windowed_std
from slamedu.plotting import finish_map, plot_estimate, plot_landmarks, plot_world

N_PARTICLES = 100
plt.rcParams["figure.dpi"] = 100


def legend_below(fig, axes, ncol=5):
    """One legend for a row of maps (every label once), below them, where it covers no landmark."""
    entries = {}
    for ax in np.atleast_1d(axes):
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    fig.legend(entries.values(), entries.keys(), loc="lower center", ncol=ncol, fontsize="small", frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))

# %% [markdown]
# ## Loading a recorded run
#
# `se.datasets.mrclam(6, robot=2)` reads the bundled copy of the published
# files and bins them to steps of 0.2 s, the velocity model's `dt`:
#
# - **controls**: each logged command holds until the next one (the log holds
#   commands, which the robot executes until told otherwise), and a step's
#   control is the time average of the held command over the step;
# - **gaps**: the odometry log has holes of up to a second. They are found
#   and reported; over them the last command is held (at most 2 s), and the
#   Vicon motion over the gaps agrees with that (`gap_check`, the median ratio
#   of the true distance to the held command's);
# - **measurements** go to the pose nearest in time (at most 0.1 s away);
#   barcodes of the other robots are not landmarks and are dropped;
# - **ground truth**: the Vicon pose interpolated at each step, the landmarks
#   from the Vicon survey.
#
# The same function for a dataset you download is
# `se.datasets.load_mrclam(folder, robot)`.

# %%
run2 = se.datasets.mrclam(6, robot=2)
run3 = se.datasets.mrclam(6, robot=3)
print(run2.citation)
for run in (run2, run3):
    info = run.info
    print(f"\n{run}\n  {run.data}")
    print(f"  odometry gaps: {len(info['gaps'])} (longest {info['gaps'][:, 1].max():.2f} s, touching "
          f"{len(info['gap_steps'])} steps); Vicon distance / held command over them: {info['gap_check']:.2f}")
    print(f"  dropped: {info['dropped_robot_barcodes']} sightings of other robots, "
          f"{info['dropped_unknown_barcodes']} of unknown barcodes; a landmark seen twice in one step: "
          f"{info['repeated_in_step']} times")
    print(f"  bearings within ±{info['max_abs_bearing']:.2f} rad (the camera's field of view), "
          f"ranges up to {info['max_range']:.1f} m")
    sighted = np.unique(run.data.obs_step)
    print(f"  longest stretch without a landmark: {np.diff(sighted).max() * run.dt:.0f} s")

# %% [markdown]
# ## The ground truth
#
# The room, the 15 landmarks, robot 2's true path (Vicon), and the path its
# odometry alone gives (dead reckoning). The rays are the camera's
# measurements, drawn from the true pose.

# %%
fig, axes = plt.subplots(1, 2, figsize=(14, 6))
for ax, run in zip(axes, (run2, run3)):
    plot_world(run.data, ax=ax, max_rays=300, legend=False,
               title=f"MR.CLAM 6, robot {run.robot}: {run.data.n_steps * run.dt / 60:.0f} minutes")
    dr = se.metrics.dead_reckoning_summary(run.data)
    ax.text(0.02, 0.02, f"dead reckoning: ATE {dr['ate']:.2f} m", transform=ax.transAxes)
legend_below(fig, axes[0])
plt.show()
for run in (run2, run3):
    print(f"robot {run.robot}, dead reckoning: ATE {se.metrics.dead_reckoning_summary(run.data)['ate']:.2f} m")

# %% [markdown]
# Dead reckoning is metres off (ATE 2.08 m for robot 2, 3.17 m for robot 3):
# the odometry is a command, not a measurement of the motion. We will score trajectories by the **absolute
# trajectory error** (ATE, `se.metrics.ate`): the position RMSE after the best
# rotation and translation of the whole path onto the truth. SLAM fixes the
# map only up to where its frame is anchored; a small rotation of everything
# around the start is not an error of the method, and ATE does not count it.

# %% [markdown]
# ## Calibrating the noise
#
# With the truth in hand, every factor of the SLAM posterior leaves a residual
# that would be pure noise if the model were right: the motion residual
# $w_t = s_t - f(s_{t-1}, u_t)$ and the observation residual
# $v_k = z_k - h(s_{t_k}, m_{j_k})$. Their spread is the noise to assume.
# `se.datasets.calibrate_noise` measures it **robustly**: by the median
# absolute deviation, $1.4826\,\mathrm{MAD}$, which equals the standard
# deviation for Gaussian noise and does not move when a few residuals are
# enormous. The histograms (log scale) show why that matters.

# %%
cal = run2.calibration
step = se.datasets.calibrate_noise(run2.data, se.VelocityMotion(0.2), run2.sensor, horizon=1, obs_horizon=1)
panels = [("motion x [m]", step.motion_residuals[:, 0], step.step_motion_std[0], step.plain_motion_std[0]),
          ("motion heading [rad]", step.motion_residuals[:, 2], step.step_motion_std[2], step.plain_motion_std[2]),
          ("range [m]", step.obs_residuals[:, 0], step.step_obs_std[0], step.plain_obs_std[0]),
          ("bearing [rad]", step.obs_residuals[:, 1], step.step_obs_std[1], step.plain_obs_std[1])]
fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
for ax, (title, values, robust, plain) in zip(axes, panels):
    centre = np.median(values)
    edges = np.linspace(centre - 8 * robust, centre + 8 * robust, 81)
    ax.hist(np.clip(values, edges[0], edges[-1]), bins=edges, density=True, color="0.7", label="residuals")
    grid = np.linspace(edges[0], edges[-1], 400)
    for sd, style, name in ((robust, "-", "robust (MAD)"), (plain, "--", "plain sd")):
        ax.plot(grid, np.exp(-0.5 * ((grid - centre) / sd) ** 2) / (sd * np.sqrt(2 * np.pi)), style, label=f"{name} {sd:.3g}")
    ax.set_yscale("log")
    ax.set_ylim(1e-3 / robust, 40 / robust)  # headroom: the legend sits above the histogram
    ax.set_title(title)
    ax.legend(fontsize="x-small")
fig.suptitle("Robot 2: one-step residuals against the truth (values beyond 8 robust sd piled at the edges)")
plt.tight_layout()
plt.show()
print(f"heading residual: plain sd {step.plain_motion_std[2]:.4f} rad, robust {step.step_motion_std[2]:.4f} rad; "
      f"bearing: plain {step.plain_obs_std[1]:.4f}, robust {step.step_obs_std[1]:.4f}")
core = np.abs(step.motion_residuals[:, 2] - np.median(step.motion_residuals[:, 2])) <= step.step_motion_std[2]
print(f"heading residuals within one robust sd of the median: {core.mean():.0%} (a Gaussian: 68%)")
print(f"observations beyond 5 robust sd: robot 2 {run2.info['obs_outliers']}, robot 3 {run3.info['obs_outliers']}")

# %% [markdown]
# The centre of each histogram is close to Gaussian (63% of the heading
# residuals lie within one robust sd of the median, where a Gaussian puts 68%);
# the tails are not. A
# plain standard deviation is pulled out by the tails (the heading's is
# several times the core's): an estimator told that noise would trust every
# measurement too little.
#
# ### The noise is not white
#
# A simulated world draws fresh noise each step. A real robot does not: a
# wheel slightly larger than nominal, a turn-rate bias, a landmark whose range
# the camera always reads long. Sum $n$ consecutive motion residuals: white
# noise of spread $\sigma$ gives a spread $\sigma\sqrt n$. Divide the
# measured spread of the sums by $\sqrt n$ and plot it against $n$: flat means
# white; rising means correlated.

# %%
horizons = [1, 2, 5, 10, 25, 50, 100, 200]
groups = [1, 2, 3, 5, 10, 20]
fig, axes = plt.subplots(1, 2, figsize=(13, 4))
for run, marker in ((run2, "o"), (run3, "s")):
    w = run.calibration.motion_residuals
    spread = np.array([windowed_std(w, n) for n in horizons])
    axes[0].plot(horizons, spread[:, 0] / spread[0, 0], marker + "-", label=f"robot {run.robot}: position")
    axes[0].plot(horizons, spread[:, 2] / spread[0, 2], marker + "--", label=f"robot {run.robot}: heading")
    v = run.calibration.obs_residuals
    obs = np.array([grouped_obs_std(v, run.data.obs_landmark, g) for g in groups])
    axes[1].plot(groups, obs[:, 0] / obs[0, 0], marker + "-", label=f"robot {run.robot}: range")
    axes[1].plot(groups, obs[:, 1] / obs[0, 1], marker + "--", label=f"robot {run.robot}: bearing")
axes[0].axvline(100, color="0.6", lw=0.8)
axes[1].axvline(5, color="0.6", lw=0.8)
axes[0].set(xscale="log", xlabel="horizon n [steps]", ylabel="spread of n-step sums / sqrt(n), relative",
            title="motion: white noise would stay at 1")
axes[1].set(xscale="log", xlabel="consecutive sightings of one landmark",
            ylabel="spread of means x sqrt(n), relative", title="observations: the same test")
for ax in axes:
    ax.axhline(1, color="k", lw=0.8)
    ax.legend(fontsize="small")
plt.tight_layout()
plt.show()
print("robot 2, per-step std the model assumes (100-step horizon):", cal.motion_std.round(4),
      " one-step:", cal.step_motion_std.round(4))
print("robot 2, per-measurement std (5 sightings):", cal.obs_std.round(4), " one sighting:", cal.step_obs_std.round(4))

# %% [markdown]
# Both rise, a lot. Over 20 s (100 steps) the position drifts as if the
# per-step noise were about five times the one-step spread; five consecutive
# sightings of a landmark average out far less than five independent ones
# would. A filter given the one-step spreads is confident between landmark
# sightings that it has no right to be. So `calibrate_noise` measures the
# motion noise on 100-step sums (robot 3 drives up to 55 s without seeing a
# landmark) and the observation noise on means of 5 sightings, one pass by a
# landmark. `run.model()` uses that calibration, a 360° sensor out to 8 m,
# `VelocityMotion(0.2)`, and the **recommended robust settings for recorded
# runs**: a chi-square gate of 0.999 in the filters and a robust loss for
# the smoothers, the one whose density fits the residuals best.

# %%
sensor = run2.model().sensor
print(f"the model's sensor: {np.degrees(sensor.max_bearing - sensor.min_bearing):.0f}° field of view, "
      f"ranges {sensor.min_range:g} to {sensor.max_range:g} m")
for run in (run2, run3):
    model = run.model()
    scores = run.info["obs_loss_scores"]
    print(f"robot {run.robot}: gate {model.gate}, loss {model.obs_loss!r}  (mean log-likelihood of the whitened "
          f"residuals: " + ", ".join(f"{k} {v:.2f}" for k, v in scores.items()) + ")")

# %% [markdown]
# Robot 2's residuals have moderate tails: Huber, quadratic in the middle and
# linear outside, fits them best. Robot 3's have gross outliers (we will meet
# them): Cauchy, whose influence falls back to zero far out, fits best.
#
# ## Both filters on robot 2

# %%
data2, model2 = run2.data, run2.model()
ekf2 = se.EKFSLAM(model2, progress=False).run(data2)
fast2 = se.FastSLAM(model2, n_particles=N_PARTICLES, seed=0, progress=False).run(data2)
rows = [se.metrics.dead_reckoning_summary(data2) | {"kind": "-"}] + [se.metrics.summary(e, data2) for e in (ekf2, fast2)]
print(se.metrics.format_table(rows))
for est in (ekf2, fast2):
    print(f"{est.method}: ATE {se.metrics.ate(est, data2):.3f} m, gated {est.info['n_gated']} of {data2.n_obs} "
          f"measurements, {est.runtime_s:.1f} s")

# %%
fig, axes = plt.subplots(1, 3, figsize=(18, 5.5))
for ax, est, color in ((axes[0], ekf2, "tab:blue"), (axes[1], fast2, "tab:orange")):
    ax.plot(data2.true_poses[:, 0], data2.true_poses[:, 1], color="k", lw=0.8, label="true path (Vicon)")
    plot_estimate(est, ax=ax, color=color, ellipses_every=200, landmark_observed=data2.landmark_observed)
    plot_landmarks(data2.true_landmarks, ax, size=60)
    finish_map(ax, f"robot 2: {est.method}, ATE {se.metrics.ate(est, data2):.2f} m", legend=False)
time_s = np.arange(1, data2.n_steps + 1) * run2.dt
for est, color in ((ekf2, "tab:blue"), (fast2, "tab:orange")):
    axes[2].plot(time_s, se.metrics.position_errors(est, data2), color=color, label=est.method)
axes[2].set(xlabel="time [s]", ylabel="position error [m] (not aligned)", title="error over time")
axes[2].legend(loc="upper center")
legend_below(fig, axes[:2], ncol=4)
plt.show()
for est in (ekf2, fast2):
    errors = se.metrics.position_errors(est, data2)
    print(f"{est.method}: largest position error {errors.max():.2f} m, at {time_s[errors.argmax()]:.0f} s; "
          f"after 120 s at most {errors[time_s > 120].max():.2f} m")
first_seen = np.array([data2.obs_step[data2.obs_landmark == j].min() for j in np.unique(data2.obs_landmark)])
print(f"landmarks first seen by 120 s: {np.sum(first_seen * run2.dt <= 120)} of {len(first_seen)}")

# %% [markdown]
# Both filters keep robot 2's ATE at about two decimetres over fifteen minutes
# (0.213 m and 0.224 m, against dead reckoning's 2.08 m). The error over time
# is largest in the first two minutes, while the robot is still meeting the
# landmarks (all 15 have been seen by 120 s): 0.95 m at 58 s for EKF-SLAM,
# 1.23 m at 74 s for FastSLAM, and at most 0.86 m and 0.92 m after that. Is the
# reported uncertainty honest? On one run the NEES is a noisy per-step number; its
# running average should sit near 3, inside the band.

# %%
lo, hi = se.metrics.chi2_band(3)
fig, ax = plt.subplots(figsize=(10, 3.5))
for est, color in ((ekf2, "tab:blue"), (fast2, "tab:orange")):
    nees = se.metrics.pose_nees(est, data2)
    ax.semilogy(time_s, np.convolve(nees, np.ones(50) / 50, mode="same"), color=color,
                label=f"{est.method}: mean NEES {nees.mean():.3g}")
ax.axhspan(lo, hi, color="0.85", label="95% band of one step's NEES")
ax.axhline(3, color="k", lw=0.8)
ax.set(xlabel="time [s]", ylabel="pose NEES (10 s running mean)", title="robot 2: honest uncertainty would sit at 3")
ax.legend(fontsize="small", loc="upper left")
plt.tight_layout()
plt.show()
ekf2_nees = se.metrics.pose_nees(ekf2, data2).mean()
print(f"EKF-SLAM: mean NEES {ekf2_nees:.2f}, {ekf2_nees / 3:.1f} times the honest 3 ({np.sqrt(ekf2_nees / 3):.1f} times in "
      "standard deviation)")
print(f"EKF-SLAM: {np.mean((se.metrics.pose_nees(ekf2, data2) >= lo) & (se.metrics.pose_nees(ekf2, data2) <= hi)):.0%} "
      f"of steps inside the band; FastSLAM ancestors of the final particles at step 0: "
      f"{fast2.info['distinct_ancestors'][0]}")

# %% [markdown]
# The EKF is overconfident by a factor of 2.6 in NEES (1.6 in standard
# deviation), inside the band at 73% of the steps: not perfect; the errors of real data are correlated in ways a
# per-step Gaussian cannot express. FastSLAM's NEES is astronomical: after
# fifteen minutes every particle descends from one ancestor (lesson 4's path
# degeneracy), the cloud has collapsed to a point, and its covariance says
# "certain" while the path is decimetres off (ATE 0.224 m). Its *path* is good; its
# uncertainty is not usable.
#
# ## Gating, on and off
#
# The gate rejects a re-sighting whose innovation is too unlikely under the
# filter's own prediction: NIS above the chi-square(2) quantile 0.999,
# 13.8 (printed below). On robot 2 it rejects 35 of its 3,239 measurements
# and changes little (ATE 0.213 m with it, 0.209 m without). Robot 3 is the
# run that needs it.

# %%
data3, model3 = run3.data, run3.model()
variants = {
    "EKF-SLAM, gate 0.999": se.EKFSLAM(model3, progress=False),
    "EKF-SLAM, no gate": se.EKFSLAM(model3, gating=None, progress=False),
    "FastSLAM 1.0, gate 0.999": se.FastSLAM(model3, n_particles=N_PARTICLES, seed=0, progress=False),
    "FastSLAM 1.0, no gate": se.FastSLAM(model3, n_particles=N_PARTICLES, seed=0, gating=None, progress=False),
}
runs3 = {name: estimator.run(data3) for name, estimator in variants.items()}
ekf2_open = se.EKFSLAM(model2, gating=None, progress=False).run(data2)
print(f"the gate: NIS above {ekf2.info['gate_threshold']:.1f}")
print(f"robot 2, EKF-SLAM: ATE {se.metrics.ate(ekf2, data2):.3f} m with the gate, {se.metrics.ate(ekf2_open, data2):.3f} m without")
for name, est in runs3.items():
    print(f"robot 3, {name:24s}: ATE {se.metrics.ate(est, data3):.3f} m, gated {est.info['n_gated']:4d}, "
          f"mean NEES {se.metrics.summary(est, data3)['nees']:.3g}")

# %%
residual = run3.calibration.obs_residuals
worst = np.flatnonzero(np.abs(residual[:, 1]) > 1.0)
print("robot 3's worst measurements (bearing error > 1 rad):")
for k in worst:
    subject = run3.info["landmark_subjects"][data3.obs_landmark[k]]
    print(f"  step {data3.obs_step[k]} ({data3.obs_step[k] * run3.dt:.0f} s), landmark subject {subject} "
          f"(number {data3.obs_landmark[k]} in the maps): "
          f"range {data3.obs_z[k, 0]:.2f} m, bearing {data3.obs_z[k, 1]:+.3f} rad, off by {residual[k, 1]:+.2f} rad; "
          f"NIS {runs3['EKF-SLAM, gate 0.999'].info['nis'][k]:,.0f}, gated: {runs3['EKF-SLAM, gate 0.999'].info['gated'][k]}")
fig, ax = plt.subplots(figsize=(12, 4))
time3 = np.arange(1, data3.n_steps + 1) * run3.dt
for (name, est), style in zip(runs3.items(), ("-", "--", "-", "--")):
    color = "tab:blue" if name.startswith("EKF") else "tab:orange"  # EKF-SLAM's and FastSLAM's colours
    ax.plot(time3, se.metrics.position_errors(est, data3), style, color=color, label=name)
for k in worst:
    ax.axvline(data3.obs_step[k] * run3.dt, color="tab:red", lw=0.6)
ax.set(xlabel="time [s]", ylabel="position error [m]", yscale="log",
       title="robot 3: red lines, bearings misread by about 3 rad")
ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1))  # outside: off the data
plt.tight_layout()
plt.show()
after = np.arange(data3.n_steps) > data3.obs_step[worst].max()
open_error = se.metrics.position_errors(runs3["EKF-SLAM, no gate"], data3)
print(f"EKF-SLAM, no gate: position error above 1 m for {np.sum(open_error[after] > 1) * run3.dt:.0f} s of the "
      f"{after.sum() * run3.dt:.0f} s after the misread bearings (largest {open_error.max():.2f} m)")

# %% [markdown]
# Four readings of landmark 14 (MR.CLAM subject 20), within one second (steps 1274 to 1278), say
# it is 0.4 rad to the right of the camera, about 3.5 m away; the Vicon says
# it was *behind* the robot (the error is about 3 rad). The camera read that
# barcode off something else in front of it. To an EKF without a gate they
# are four strong measurements of an impossible geometry; it believes them,
# its pose jumps at 255 s, and it stays more than a metre off for most of
# the next ten minutes (the dashed blue line, and the time printed above;
# its ATE is 1.532 m against the gated filter's 0.211 m). With the gate their NIS is in the thousands (5,324 to 5,359,
# against the threshold 13.8) and they are rejected. FastSLAM, with or without
# the gate, is hardly moved by them (ATE 0.217 m and 0.215 m). The gate is only as good as the noise model
# behind it: exercise 3 runs the EKF on robot 3 with the one-step noise.
#
# ## Robot 3, both filters

# %%
fig, axes = plt.subplots(1, 2, figsize=(14, 5.5))
for ax, name, color in ((axes[0], "EKF-SLAM, gate 0.999", "tab:blue"), (axes[1], "FastSLAM 1.0, gate 0.999", "tab:orange")):
    est = runs3[name]
    ax.plot(data3.true_poses[:, 0], data3.true_poses[:, 1], color="k", lw=0.8, label="true path (Vicon)")
    plot_estimate(est, ax=ax, color=color, ellipses_every=200, landmark_observed=data3.landmark_observed)
    plot_landmarks(data3.true_landmarks, ax, size=60)
    finish_map(ax, f"robot 3: {name}, ATE {se.metrics.ate(est, data3):.2f} m", legend=False)
legend_below(fig, axes, ncol=4)
plt.show()

# %% [markdown]
# ## The smoothers on real data
#
# A smoother uses every measurement for every pose, so the misread bearings
# cannot be outvoted by the measurements that come later: they are in the
# same least-squares problem. The model's robust loss
# (`obs_loss`: Huber for robot 2, Cauchy for robot 3) replaces the square
# of each whitened observation residual $e$ by a function that grows more
# slowly,
#
# $$\rho_{\text{Huber}}(e) = \begin{cases} \tfrac12 e^2 & |e| \le c \\ c|e| - \tfrac12 c^2 & |e| > c \end{cases},
# \qquad \rho_{\text{Cauchy}}(e) = \tfrac{c^2}{2}\log\!\left(1 + e^2/c^2\right),$$
#
# minimised by iteratively reweighted least squares: a residual far out gets
# the weight $\rho'(e)/e$, small for Huber, vanishing for Cauchy.
#
# Every smoother starts here from **dead reckoning**, not from a filter. On
# robot 3 that is hard: its dead-reckoned heading is more than a radian off
# at 3,257 of its 4,436 steps, and one batch solve from there converges to a
# wrong local optimum (printed below the table: ATE 0.92 m, at a higher cost
# than the answer the table shows). `GaussNewtonSmoother` therefore builds
# the answer up in time (its `incremental` option): 400 steps at a time,
# each new stretch localised against the map solved so far, then the whole
# run, as incremental smoothers such as iSAM do.

# %%
options = se.estimators.Options(progress=False)
filters = {2: [ekf2, fast2], 3: [runs3["EKF-SLAM, gate 0.999"], runs3["FastSLAM 1.0, gate 0.999"]]}
smoothed = {}
print(f"{'robot':>5}  {'estimator':<24} {'ATE [m]':>8} {'converged':>10} {'time [s]':>9}")
for run in (run2, run3):
    for est in filters[run.robot]:
        print(f"{run.robot:>5}  {est.method:<24} {se.metrics.ate(est, run.data):8.3f} {'-':>10} {est.runtime_s:9.1f}")
    for spec in se.estimators.specs("smoother"):
        est = spec.build(run.model(), options).run(run.data)  # from dead reckoning
        smoothed[run.robot, spec.name] = est
        print(f"{run.robot:>5}  {est.method:<24} {se.metrics.ate(est, run.data):8.3f} "
              f"{str(est.info.get('converged', '-')):>10} {est.runtime_s:9.1f}")
heading_off = np.abs(se.geometry.wrap_angle(data3.dead_reckoning[:, 2] - data3.true_poses[:, 2])) > 1
print(f"\nrobot 3, dead reckoning: heading more than 1 rad off at {heading_off.sum():,} of {data3.n_steps:,} steps")
batch3 = se.GaussNewtonSmoother(model3, incremental=None, progress=False).run(data3)  # one batch solve from dead reckoning
grown3 = smoothed[3, "gauss-newton"]
for est, how in ((batch3, "one batch solve"), (grown3, "built up in time")):
    print(f"robot 3, Gauss-Newton from dead reckoning, {how:16s}: ATE {se.metrics.ate(est, data3):.2f} m, "
          f"converged {est.info['converged']}, cost {est.info['objective']:,.0f}")

# %%
gn3 = smoothed[3, "gauss-newton"]
gaussian3 = model3.replace(obs_loss="gaussian", obs_loss_scale=None)
plain3 = se.GaussNewtonSmoother(gaussian3, strategy="levenberg-marquardt", progress=False).run(data3)
fig, axes = plt.subplots(1, 2, figsize=(14, 5.5))
for ax, est, title in ((axes[0], gn3, f"{model3.obs_loss} loss"), (axes[1], plain3, "Gaussian loss")):
    ax.plot(data3.true_poses[:, 0], data3.true_poses[:, 1], color="k", lw=0.8, label="true path (Vicon)")
    plot_estimate(est, ax=ax, color="tab:green", ellipses_every=200, landmark_observed=data3.landmark_observed)
    plot_landmarks(data3.true_landmarks, ax, size=60)
    finish_map(ax, f"robot 3: {est.method}, {title}, ATE {se.metrics.ate(est, data3):.2f} m", legend=False)
legend_below(fig, axes[0])
plt.show()
for est, label in ((gn3, f"{model3.obs_loss} loss"), (plain3, "Gaussian loss")):
    z_hat = model3.sensor.h(est.poses[data3.obs_step[worst]], est.landmarks[data3.obs_landmark[worst]])
    left = model3.sensor.residual(data3.obs_z[worst], z_hat)[:, 1]
    print(f"{label:>14}: ATE {se.metrics.ate(est, data3):.2f} m, converged {est.info['converged']} "
          f"({est.info['strategy']}, {est.info['iterations']} iterations); "
          f"the misread bearings' residuals after the fit: {np.round(left, 2)} rad")
print(f"Gaussian loss, why it stopped: {plain3.info['stop_reason']}")
plain3_warm = se.GaussNewtonSmoother(gaussian3, strategy="levenberg-marquardt", progress=False).run(data3, initial=gn3)
for est, start in ((plain3, "dead reckoning"), (plain3_warm, f"the {model3.obs_loss} fit")):
    print(f"Gaussian loss from {start:15s}: ATE {se.metrics.ate(est, data3):.2f} m, converged {est.info['converged']}, "
          f"cost {est.info['objective']:,.0f}")

# %% [markdown]
# Read the table against the filters. On robot 2 the smoothers' paths are
# closer to the Vicon truth than either filter's (ATE 0.112 m against 0.213 m
# and 0.224 m), and on robot 3, the hard case, they are too, started from
# dead reckoning. The last figure is what the robust loss is for. With a
# Gaussian loss the four misread bearings are squared like every other
# residual, and the solver bends the path and the map to explain them: at its
# optimum (converged, by Levenberg-Marquardt) their residuals are zero to the
# printed precision and the ATE is 0.78 m, seven times the robust fit's 0.11 m.
# That is the Gaussian loss's answer, not a bad start: started from the Cauchy
# fit instead, Levenberg-Marquardt converges too, at a higher cost (6,366
# against 5,892 from dead reckoning) and ATE 0.75 m. With the Cauchy loss the
# fit leaves them about 3 rad off, as the Vicon says they are, and gives them
# almost no weight.

# %% [markdown]
# ## What changes from the simulated worlds
#
# - **The noise is unknown**: it is measured against ground truth, robustly,
#   and the choice of how (one step or a horizon) changes the answer by a
#   factor of five.
# - **The noise is not white**: correlated errors make a filter with the
#   one-step noise overconfident; a longer calibration horizon is a cheap,
#   honest correction, not a perfect one.
# - **Outliers exist**: a few misread barcodes can wreck a filter that
#   believes every measurement; a gate (or, in a smoother, a robust loss)
#   is part of the model, not an afterthought.
# - **The data have holes and clocks**: commands are held over gaps,
#   measurements are assigned to the nearest step, and the ATE, not the raw
#   error, is the fair score when the map's frame floats.
#
# ## Summary
#
# - `se.datasets.mrclam(6, robot=2)` gives a binned `Dataset` with Vicon
#   truth, what binning found (`info`), and a calibrated `model()` with the
#   robust settings for recorded runs.
# - Calibrate robustly (MAD), and on the horizon the estimator works over:
#   one-step spreads are several times too small for a real robot.
# - On robot 2 both filters keep the ATE at about two decimetres for fifteen
#   minutes; the EKF's mean NEES is 7.69 (overconfident, but usable),
#   FastSLAM's cloud has collapsed.
# - Robot 3 needs the gate in the EKF: without it four misread bearings keep
#   the EKF more than a metre off for most of the rest of the run (ATE 1.532 m
#   against 0.211 m with the gate).
# - The smoothers, started from dead reckoning, beat both filters on both
#   robots; on robot 3 the robust loss is what keeps the misread bearings
#   from bending the path, and building the answer up stretch by stretch is
#   what keeps the solver out of a wrong local optimum.
#
# ## Exercises
#
# **1. A robust spread.** Write `mad_std(values)`: 1.4826 times the median absolute
# deviation from the median.

# %%
from slamedu.exercises import lesson08


def mad_std(values):
    raise NotImplementedError  # your code here


lesson08.check_mad_std(mad_std)

# %% [markdown]
# **2. The alignment behind ATE.** Write `align_rigid(estimated, reference)` returning
# `(R, t)`, the rotation (never a reflection) and translation minimising
# $\sum_i \lVert R p_i + t - q_i \rVert^2$. (Hint: centre both point sets, take the SVD
# $U \Sigma V^\top$ of $\sum_i (q_i - \bar q)(p_i - \bar p)^\top$, and use
# $R = U\,\mathrm{diag}(1, \det UV^\top)\,V^\top$.)

# %%
def align_rigid(estimated, reference):
    raise NotImplementedError  # your code here


lesson08.check_align_rigid(align_rigid)

# %% [markdown]
# **3. The one-step calibration.** Write `one_step_model(run)`: the run's model with the robust
# one-step noise instead of the lesson's calibration,
# `run.model(motion_std=step.step_motion_std, obs_std=step.step_obs_std)` where
# `step = se.datasets.calibrate_noise(run.data, se.VelocityMotion(run.dt), run.sensor, horizon=1, obs_horizon=1)`.
# The checker runs the EKF on robot 3 with it and prints how many measurements the gate rejects,
# the ATE, and when the error first passes 1 m. Where in the run does the filter lose the robot?
# Compare with the longest stretch without a landmark (printed at the top of the lesson).

# %%
def one_step_model(run):
    raise NotImplementedError  # your code here


lesson08.check_one_step_model(one_step_model)

# %% [markdown]
# **4. Does a calibration transfer?** Write `transferred_model(source, target)`: the target
# robot's model (`target.model(...)`, its gate and loss) with the noise calibrated on the source
# robot (`source.calibration.motion_std` and `obs_std`). The checker runs the EKF on robot 3
# with robot 2's calibration and on robot 2 with robot 3's, and prints their ATE and NEES next
# to each robot's own. Would you calibrate each robot, or the fleet once? (Another MR.CLAM
# dataset, downloaded, loads the same way: `se.datasets.load_mrclam(folder, robot)`.)

# %%
def transferred_model(source, target):
    raise NotImplementedError  # your code here


lesson08.check_transferred_model(transferred_model)
