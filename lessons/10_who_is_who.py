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
# # Lesson 10 — Who is who
#
# Every lesson so far told the estimators which landmark each measurement is of
# (`Dataset.obs_landmark`). That is the easy half of SLAM. A real sensor returns a range and a
# bearing and nothing else: some landmarks in view are not detected (*[missed
# detections](../docs/glossary.md#missed-detection)*), some returns come from no landmark at all
# (*[clutter](../docs/glossary.md#clutter)*), and which landmark each return is of, the **[data
# association](../docs/glossary.md#data-association)**, is the estimator's to decide. A filter
# decides at once and cannot take it back.
#
# **What you will learn**
#
# - what a dataset without identities holds, with missed detections and clutter;
# - individual compatibility: the innovation's Mahalanobis distance against a $\chi^2$ gate;
# - why nearest neighbour fails where landmarks stand close together, and how joint
#   compatibility branch and bound (JCBB, Neira and Tardós 2001) fixes it, and at what cost;
# - how to score an association: precision, recall, mapped and spurious landmarks, ATE;
# - what one wrong association at a loop closure does to a filter, to FastSLAM and to a smoother
#   with a Gaussian or a robust loss;
# - how FastSLAM's particles hold competing associations and resampling settles them;
# - how a smoother re-associates at its estimate and repairs a filter's associations;
# - why association fails on the recorded MR.CLAM run once its barcodes are withheld.

# %%
import dataclasses
import inspect

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.association import StepProblem, chi2_threshold, jcbb, joint_nis, nearest_neighbour
from slamedu.exercises import lesson10
from slamedu.plotting import method_color, method_label

plt.rcParams["figure.dpi"] = 100
EKF = method_label("ekf")

# %% [markdown]
# ## Data without identities
#
# A circuit of 20 landmarks, each with a **twin** 1.0 m away in a random direction: 40
# landmarks in close pairs, the hard case for association. The heading noise is 0.015 rad per
# step. `simulate` takes
# the association's three options: `identities=False` withholds which landmark each return is of
# (`obs_landmark` is -1; the truth is kept in `true_obs_landmark`, for the metrics only),
# `detection_probability` $p_D$ keeps each detection with that probability, and `clutter_rate`
# $\lambda$ adds Poisson($\lambda$) spurious returns a step, uniform in the sensor's field of view.

# %%
SEPARATION = 1.0
base = se.scenarios.circuit(300, 20, seed=0, motion_std=(0.1, 0.1, 0.015))
direction = np.random.default_rng(1).uniform(0, 2 * np.pi, base.n_landmarks)
twins = base.landmarks + SEPARATION * np.c_[np.cos(direction), np.sin(direction)]
world = dataclasses.replace(base, landmarks=np.r_[base.landmarks, twins], name="twin circuit")
model = world.model()
data = se.simulate(world, seed=0, identities=False, detection_probability=0.9, clutter_rate=0.5)
every_detection = se.simulate(world, seed=0)  # the same draw, p_D = 1, no clutter, identities kept
known = data.with_true_identities()  # the same returns, clutter dropped, identities given back
truth = data.true_association
print(data)
print(f"{data.n_obs} returns: {np.sum(truth >= 0)} of landmarks, {np.sum(truth < 0)} clutter; "
      f"{every_detection.n_obs - np.sum(truth >= 0)} of the {every_detection.n_obs} detections missed")
print(f"obs_landmark of the first returns: {data.obs_landmark[:6]}, their truth: {truth[:6]}")

# %%
fig, ax = plt.subplots(figsize=(7.5, 6.5))
ends = data.true_poses[data.obs_step]
rng, bearing = data.obs_z[:, 0], data.obs_z[:, 1]
points = ends[:, :2] + rng[:, None] * np.c_[np.cos(ends[:, 2] + bearing), np.sin(ends[:, 2] + bearing)]
ax.plot(data.true_poses[:, 0], data.true_poses[:, 1], color="k", lw=0.8, label="true path")
ax.scatter(*world.landmarks.T, s=70, facecolor="none", edgecolor="0.5", lw=0.8, label="true landmarks (in twins)")
ax.scatter(*points[truth >= 0].T, s=3, color="tab:blue", alpha=0.5, zorder=3, label="returns of landmarks")
ax.scatter(*points[truth < 0].T, s=10, marker="x", color="tab:red", lw=0.8, zorder=3, label="clutter")
ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="What the sensor returns, drawn from the true poses")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
plt.tight_layout()
plt.show()

# %% [markdown]
# ## Individual compatibility and the $\chi^2$ gate
#
# Could return $z_i$ be landmark $m_j$? From the belief $N(\mu, P)$ over the pose $s$ and the
# landmarks, the pairing predicts $\hat z = h(\mu_s, \mu_j)$. Its **innovation** and the
# innovation's covariance are
#
# $$y_{ij} = z_i \ominus h(\mu_s, \mu_j), \qquad S_{ij} = H_{ij} P H_{ij}^\top + R,$$
#
# with $H_{ij}$ the Jacobian of $h$ in the pose and in landmark $j$, and $\ominus$ the difference
# with the bearing wrapped. If the pairing is right, $y_{ij}$ is Gaussian with covariance $S_{ij}$,
# so its squared **Mahalanobis distance** $D^2_{ij} = y_{ij}^\top S_{ij}^{-1} y_{ij}$ is $\chi^2$
# with 2 degrees of freedom. The pairing is **[individually compatible](../docs/glossary.md#gate)**
# when $D^2_{ij} < \chi^2_2(\alpha)$, the **gate**: a right pairing fails it with probability
# $1 - \alpha$. The package computes every $D^2_{ij}$ of a step at once
# (`slamedu/association/compatibility.py`, the 2×2 inverse written out):

# %%
print(inspect.getsource(StepProblem.individual))
print(f"the gate chi2_2(0.99) = {chi2_threshold(0.99, 2):.2f}")

# %% [markdown]
# ## Nearest neighbour, and where it fails
#
# **[Nearest neighbour](../docs/glossary.md#nearest-neighbour)** takes the compatible pairings in
# increasing $D^2_{ij}$, each while its return and its landmark are free. Each pairing is judged
# alone. Here is one step, built by hand: the pose is believed to be at the origin, heading 0, with
# a heading standard deviation of 0.1 rad. Landmark A is 8 m ahead, its twin B 1 m to the left of A,
# and C further to the right. The robot's true heading is 0.09 rad to the right of the belief, so
# every landmark appears 0.09 rad further to the left than predicted. Two returns: one of A, one of
# C.

# %%
sensor = model.sensor
belief_pose = np.zeros(3)
landmarks_abc = np.array([[8.0, 0.0], [8.0, 1.0], [8.0, -3.0]])  # A, B (A's twin), C
cov = np.diag([0.01, 0.01, 0.1**2] + [0.01] * 6)
true_pose = np.array([0.0, 0.0, -0.09])
z_step = sensor.h(true_pose, landmarks_abc[[0, 2]])  # noise-free returns of A and C
problem = StepProblem.linearise(sensor, belief_pose, landmarks_abc, cov, z_step, model.obs_noise)
d2 = problem.individual()
names = np.array(["A", "B", "C"])
print("D^2 of each pairing (rows: the return of A, the return of C; columns: A, B, C)")
print(np.round(d2, 2))
nn_assignment = nearest_neighbour(problem)
jcbb_assignment, jcbb_stats = jcbb(problem)
for label, assignment in (("nearest neighbour", nn_assignment), ("JCBB", jcbb_assignment)):
    pairs = np.stack([np.arange(2), assignment], 1)
    nis = joint_nis(problem, pairs)
    print(f"{label:>17}: return of A -> {names[assignment[0]]}, return of C -> {names[assignment[1]]}; "
          f"joint D^2 = {nis:.1f} against the gate chi2_4(0.99) = {chi2_threshold(0.99, 4):.2f}")
print(f"JCBB visited {jcbb_stats['nodes']} nodes of the search tree")

# %% [markdown]
# The return of A lies closer to B's prediction than to A's ($D^2$ 0.24 against 0.78: the heading
# error moved it to the left), so nearest neighbour pairs it with B. The return of C goes to C. Each
# pairing passes its gate. Together they are impossible: the first says the heading is a little left
# of the belief, the second that it is well to the right, and both errors come from one heading.
# Their innovations are correlated through the pose, and the **joint** distance sees it: 31.1, far
# outside its gate. JCBB finds the hypothesis that is jointly compatible, A with A and C with C, in
# 5 nodes.
#
# ## Joint compatibility branch and bound
#
# A **hypothesis** $\mathcal H$ pairs $p$ returns with distinct landmarks. Stacking its innovations,
# $y_{\mathcal H}$ has covariance
# $S_{\mathcal H} = H_{\mathcal H} P H_{\mathcal H}^\top + I_p \otimes R$, whose off-diagonal
# blocks are the correlations through the pose, and the hypothesis is **jointly compatible** when
#
# $$D^2_{\mathcal H} = y_{\mathcal H}^\top S_{\mathcal H}^{-1} y_{\mathcal H} < \chi^2_{2p}(\alpha).$$
#
# **[JCBB](../docs/glossary.md#jcbb)** (`slamedu/association/search.py`) searches the tree whose
# level $i$ decides return $i$: one of its individually compatible landmarks, nearest first, or none
# (the *star* branch, a new landmark or clutter). A branch is followed only while its hypothesis
# stays jointly compatible, and only while it can still reach the best hypothesis found so far: with
# $p$ pairings after deciding $i$ of $k$ returns, at most $p + (k - i)$ pairings are possible (the
# **bound**, exercise 2). The answer has the most pairings and, among those, the lowest
# $D^2_{\mathcal H}$. The tree grows exponentially with the returns of a step; the joint gate and
# the bound cut it down, and the filter below prints how many nodes each step visited.

# %%
print(inspect.getsource(jcbb))

# %% [markdown]
# ## The filter with unknown association
#
# `se.EKFSLAM(model, association="nn")` or `"jcbb"` decides each step's association before its
# update. A return far from every landmark (outside the gate $\chi^2_2(0.999)$ of all) starts a
# **tentative** landmark, confirmed after 3 sightings, deleted if missed twice while expected in
# view, so that clutter does not grow the map. Returns between the two gates are used for nothing.
# We score each run against the truth (`se.metrics.association_scores`): its landmarks are matched
# one-to-one to the true ones sharing the most returns; **precision** is the fraction of the returns
# it associated that went to the right landmark, **recall** the fraction of the returns of real
# landmarks it associated rightly, **mapped** the landmarks it kept that took a return, **spurious**
# those matched to no true landmark (clutter kept, or a twin mapped twice).
# [ATE](../docs/glossary.md#ate) (lesson 2) is the position error after the best rigid alignment.
# The known-association filter runs on the same returns with the clutter dropped.

# %%
def scores(est, d):
    s = se.metrics.association_scores(est, d)
    return {**s, "ate": se.metrics.ate(est, d)}


runs = {"known": se.EKFSLAM(model, progress=False).run(known)}
for strategy in ("nn", "jcbb"):
    runs[strategy] = se.EKFSLAM(model, progress=False, association=strategy).run(data)
table = {key: scores(est, known if key == "known" else data) for key, est in runs.items()}
print(f"{EKF}, twin circuit, p_D = 0.9, 0.5 clutter returns a step ({world.n_landmarks} true landmarks)")
print(f"{'association':>12} {'precision':>9} {'recall':>6} {'mapped':>6} {'spurious':>8} {'ATE [m]':>7}")
for key, row in table.items():
    print(f"{key:>12} {row['precision']:9.3f} {row['recall']:6.3f} {row['n_mapped']:6d} {row['n_spurious']:8d} "
          f"{row['ate']:7.3f}")
nodes = runs["jcbb"].info.jcbb_nodes
per_step = np.bincount(data.obs_step, minlength=data.n_steps)
print(f"JCBB's nodes per step: median {np.median(nodes):.0f}, largest {nodes.max()} "
      f"(that step had {per_step[np.argmax(nodes)]} returns; the most in any step: {per_step.max()})")

# %% [markdown]
# Nearest neighbour associates fewer than half of its returns rightly (precision 0.397), keeps 80
# landmarks for the 40 true ones, 52 of them spurious, and its ATE is 4.619 m against 1.840 m with
# the association known. JCBB, on the same returns, reaches precision 0.954 with 33 landmarks, 3
# spurious, and an ATE of 1.814 m, as good as the known association on this draw. Its search visited
# a median of 3 nodes a step and at most 63 (in a step of 9 returns).

# %%
fig, axes = plt.subplots(1, 3, figsize=(16, 5.5), sharex=True, sharey=True)
for ax, key in zip(axes, ("known", "nn", "jcbb")):
    est = runs[key]
    ax.plot(data.true_poses[:, 0], data.true_poses[:, 1], color="k", lw=0.8, label="true path")
    ax.plot(est.poses[:, 0], est.poses[:, 1], color=method_color("ekf"), lw=1.0, label=f"{EKF} path")
    ax.scatter(*world.landmarks.T, s=40, facecolor="none", edgecolor="k", label="true landmarks")
    ax.scatter(*est.landmarks.T, s=14, marker="+", color="tab:red", label=f"{EKF} map")
    ax.set(xlabel="x [m]", aspect="equal", title=f"association: {key} (ATE {table[key]['ate']:.2f} m)")
axes[0].set_ylabel("y [m]")
axes[1].legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, frameon=False)
plt.tight_layout()
plt.show()

# %% [markdown]
# One draw can flatter or wrong a method. The same world, five more draws of the noise, the
# detections and the clutter:

# %%
draw_rows = []
for draw_seed in range(1, 6):
    draw = se.simulate(world, seed=draw_seed, identities=False, detection_probability=0.9, clutter_rate=0.5)
    row = {"known": se.metrics.ate(se.EKFSLAM(model, progress=False).run(draw.with_true_identities()),
                                   draw.with_true_identities())}
    for strategy in ("nn", "jcbb"):
        est = se.EKFSLAM(model, progress=False, association=strategy).run(draw)
        row[strategy], row[f"{strategy}_precision"] = se.metrics.ate(est, draw), \
            se.metrics.association_scores(est, draw)["precision"]
    draw_rows.append(row)
    print(f"seed {draw_seed}: ATE known {row['known']:.2f} m, nn {row['nn']:.2f} m "
          f"(precision {row['nn_precision']:.2f}), "
          f"jcbb {row['jcbb']:.2f} m (precision {row['jcbb_precision']:.2f})")
jcbb_better = sum(r["jcbb_precision"] > r["nn_precision"] for r in draw_rows)
jcbb_close = sum(r["jcbb"] <= 1.25 * r["known"] for r in draw_rows)
nn_close = sum(r["nn"] <= 1.25 * r["known"] for r in draw_rows)
print(f"JCBB more precise than nearest neighbour on {jcbb_better} of {len(draw_rows)} draws; "
      f"ATE within 25 % of known association: JCBB on {jcbb_close}, nearest neighbour on {nn_close}")

# %% [markdown]
# The first draw flattered JCBB. Over five more, it is more precise than nearest neighbour on 4 of
# 5, but its ATE comes within 25 % of the known association's on only 1 of them (nearest
# neighbour on none), and on seed 1 it does worse than nearest neighbour (9.01 m against 3.32 m).
# JCBB makes fewer wrong pairings, not none, and a filter keeps every pairing it makes.
#
# Denser clutter is harder still. The first draw again, with 2.0 spurious returns a step instead
# of 0.5:

# %%
dense = se.simulate(world, seed=0, identities=False, detection_probability=0.9, clutter_rate=2.0)
dense_known = dense.with_true_identities()
print(f"{dense.n_obs} returns, {np.sum(dense.true_association < 0)} of them clutter")
dense_rows = {"known": scores(se.EKFSLAM(model, progress=False).run(dense_known), dense_known)}
for strategy in ("nn", "jcbb"):
    dense_rows[strategy] = scores(se.EKFSLAM(model, progress=False, association=strategy).run(dense), dense)
for key, row in dense_rows.items():
    print(f"2.0 clutter a step, {key:>5}: precision {row['precision']:.3f}, spurious {row['n_spurious']}, "
          f"ATE {row['ate']:.3f} m")

# %% [markdown]
# Neither search holds: nearest neighbour's precision falls to 0.308 and JCBB's to 0.324, they
# keep 71 and 76 spurious landmarks, and their ATEs (4.291 m and 5.858 m) are far above the
# known association's 2.443 m. A clutter return that falls inside a landmark's gate passes it just
# as the landmark's own return does, and one that falls outside every gate starts a tentative
# landmark, deleted only once it has been missed. The next
# section shows what one wrong pairing does to a filter.

# %% [markdown]
# ## One wrong association at a loop closure
#
# The moment that matters most is the **[loop closure](../docs/glossary.md#loop-closure)**: the
# first time, after a lap, that the filter sees again a landmark it mapped at the start. Take the
# known-association filter and change one thing: at that moment, its return is paired with the
# landmark's twin (also mapped at the start), the mistake a search among twins can make. Everything
# else is the same data.

# %%
lap = world.route.length / world.route.speed
first_seen = np.array([known.obs_step[known.obs_landmark == j].min() if np.any(known.obs_landmark == j)
                       else known.n_steps for j in range(world.n_landmarks)])
closing = next(i for i in np.argsort(known.obs_step, kind="stable")
               if known.obs_step[i] > lap and first_seen[known.obs_landmark[i]] < 15)
t_close, landmark = int(known.obs_step[closing]), int(known.obs_landmark[closing])
twin = (landmark + base.n_landmarks) % world.n_landmarks
mislabelled = known.obs_landmark.copy()
mislabelled[closing] = twin
wrong_data = dataclasses.replace(known, obs_landmark=mislabelled)
right = runs["known"]
wrong = se.EKFSLAM(model, progress=False).run(wrong_data)
gap = np.linalg.norm(wrong.poses[:, :2] - right.poses[:, :2], axis=1)
right_error = se.metrics.position_errors(right, known)
worst = int(np.argmax(right_error[:t_close]))
print(f"the first lap's largest position error: {right_error[worst]:.2f} m at step {worst}, where the filter's "
      f"own position sd is {np.sqrt(np.trace(right.pose_covs[worst, :2, :2])):.2f} m; the twins stand "
      f"{SEPARATION} m apart")
print(f"one lap is about {lap:.0f} steps; at step {t_close} landmark {landmark} (first seen at step "
      f"{first_seen[landmark]}) is paired with its twin {twin} (first seen at step {first_seen[twin]})")
print(f"the two filters' positions: equal before step {t_close} (largest gap {gap[:t_close].max():.1e} m), "
      f"{gap[t_close]:.3f} m apart after it, {gap[-1]:.3f} m apart at the end; "
      f"smallest gap after step {t_close + 10}: {gap[t_close + 10:].min():.3f} m")
print(f"ATE: the right pairing {se.metrics.ate(right, known):.3f} m, the one wrong pairing "
      f"{se.metrics.ate(wrong, known):.3f} m")

# %%
fig, ax = plt.subplots(figsize=(9, 4.5))
ax.plot(gap, color="tab:red", label="| wrong - right | position")
ax.plot(right_error, color=method_color("ekf"), lw=0.8, label=f"{EKF} position error (right pairing)")
ax.axvline(t_close, color="0.4", ls=":", label=f"the wrong pairing (step {t_close})")
ax.set(xlabel="step", ylabel="metres", yscale="log", ylim=(1e-4, None),
       title="One wrong pairing: the filter never returns to the path it would have had")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
plt.tight_layout()
plt.show()

# %% [markdown]
# Near the end of the first lap the filter's position error reaches 7.62 m (step 59), and its own
# position sd is 3.05 m, three times the distance between twins: this is where an association has
# twins to confuse. Before the wrong pairing the two filters are the same filter. The update at the
# loop closure moves the pose, the twin and, through their correlations, every landmark in the
# state: the two positions are 0.267 m apart right after it. Later returns pull the two filters
# closer, but never together: the smallest gap after step 76 is 0.013 m, and 0.061 m at the end. The
# filter keeps only its latest mean and covariance, and the wrong update is folded into them; no
# later measurement can single it out and remove it. Here its ATE hardly changes (1.840 m and 1.849
# m): one wrong pairing with a twin 1.0 m away is a small error, but it is there for good.
#


# %% [markdown]
# ## One wrong pairing, four estimators
#
# The twin was a mild mistake: 1.0 m from the right landmark. Give the same return a worse one,
# landmark FAR, also mapped at the start but about 20 m away, and feed the three labellings of that
# return (the right landmark, the twin, FAR) to four estimators that take the labels as given: EKF-SLAM, FastSLAM 2.0
# (N = 100), and the Gauss-Newton smoother with the Gaussian loss and with the robust
# **[Cauchy loss](../docs/glossary.md#robust-loss)**. The smoother minimises
# $\sum_k \tfrac12 \rho(e_k^2)$ over the whole path and map, $e_k^2$ the whitened squared residual of
# measurement $k$. The Gaussian loss $\rho(s) = s$ pulls with a force that grows with the residual;
# the Cauchy loss $\rho(s) = c^2 \log(1 + s / c^2)$ has the weight $\rho'(s) = 1 / (1 + s / c^2)$,
# so a residual of many standard deviations is weighted almost to nothing.

# %%
early = np.flatnonzero(first_seen < 15)
distance = np.linalg.norm(world.landmarks - world.landmarks[landmark], axis=1)
far = int(early[np.argmax(distance[early])])
far_label = known.obs_landmark.copy()
far_label[closing] = far
far_data = dataclasses.replace(known, obs_landmark=far_label)
print(f"landmark FAR = {far}, first seen at step {first_seen[far]}, {distance[far]:.1f} m from landmark {landmark}")
FS, GN = f"{method_label('fastslam')} 2.0", method_label("gauss-newton")
cauchy_model = model.replace(obs_loss="cauchy")
estimators = {
    EKF: lambda d: se.EKFSLAM(model, progress=False).run(d),
    FS: lambda d: se.FastSLAM(model, n_particles=100, version=2, seed=0, progress=False).run(d),
    GN: lambda d: se.GaussNewtonSmoother(model, progress=False).run(d),
    f"{GN}, Cauchy loss": lambda d: se.GaussNewtonSmoother(cauchy_model, progress=False).run(d),
}
wrong_runs = {name: [run(d) for d in (known, wrong_data, far_data)] for name, run in estimators.items()}
wrong_table = {name: [se.metrics.ate(est, known) for est in ests] for name, ests in wrong_runs.items()}
print(f"ATE [m] with the return at step {t_close} paired with:")
print(f"{'estimator':>35} {'right':>7} {'twin':>7} {'FAR':>7} {'FAR/right':>9}")
for name, (ok, near, bad) in wrong_table.items():
    print(f"{name:>35} {ok:7.3f} {near:7.3f} {bad:7.3f} {bad / ok:9.2f}")
robust = wrong_runs[f"{GN}, Cauchy loss"][2]
y_far = sensor.residual(known.obs_z[closing], sensor.h(robust.poses[t_close], robust.landmarks[far]))
e2_far = float(y_far @ np.linalg.solve(model.obs_noise, y_far))
c_scale = se.models.slam_model.DEFAULT_LOSS_SCALE["cauchy"]
print(f"the FAR pairing at the Cauchy smoother's estimate: e^2 = {e2_far:.0f} (squared standard deviations), "
      f"weight 1 / (1 + e^2 / c^2) = {1 / (1 + e2_far / c_scale**2):.1e} with c = {c_scale}; "
      f"a residual of one standard deviation: {1 / (1 + 1 / c_scale**2):.2f}")

# %%
fig, ax = plt.subplots(figsize=(10, 4.5))
names = list(wrong_table)
for c, (column, color) in enumerate(zip(("the right landmark", "the twin (1.0 m)", f"FAR ({distance[far]:.1f} m)"),
                                        ("0.6", "tab:orange", "tab:red"))):
    ax.bar(np.arange(len(names)) + (c - 1) * 0.27, [wrong_table[n][c] for n in names], width=0.27, color=color,
           label=f"paired with {column}")
ax.set_xticks(np.arange(len(names)), [n.replace(", ", ",\n").replace(" (", "\n(") for n in names])
ax.set(ylabel="ATE [m]", yscale="log", title=f"One return at step {t_close}, paired three ways")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
plt.tight_layout()
plt.show()

# %% [markdown]
# Paired with the twin, no estimator changes much: EKF-SLAM 1.840 m becomes 1.849 m, FastSLAM 2.0
# 2.184 m becomes 2.173 m, Gauss-Newton 0.188 m becomes 0.191 m. Paired with FAR, 20.6 m away, the
# error of EKF-SLAM grows 5.59 times, to 10.277 m: its update moves the pose and, through their
# correlations, every landmark towards an explanation of a 20 m innovation, and the filter keeps
# it. The Gauss-Newton smoother with the Gaussian loss grows 9.72 times, to 1.825 m: the quadratic
# loss lets one residual of many standard deviations pull the whole path, though the other returns
# keep its error below the filter's. With the Cauchy loss the smoother does not move at all (0.189 m
# in all three columns): at its estimate the wrong pairing's residual is 47166 squared standard
# deviations, and its weight $1/(1 + e^2/c^2)$ is 1.2e-04 (a residual of one standard deviation
# keeps 0.85), so the wrong pairing is in effect ignored. FastSLAM 2.0 moves only 1.06 times
# (2.324 m): a particle's landmarks are independent given its path, so the wrong return updates
# landmark FAR in each particle's map and, through the proposal, the pose of that step; there is
# no joint covariance to carry it to every other landmark, as in EKF-SLAM.

# %% [markdown]
# ## FastSLAM: every particle its own association
#
# `se.FastSLAM(model, association="nn")` lets each particle associate against its own map: for each
# return, the landmark $j$ of particle $i$ with the highest predictive likelihood
# $\ell_{ij} = \log N(z \ominus h(s_i, m^{(i)}_j);\, 0, S_{ij})$ among those inside the gate, or a new
# landmark when the return is far from all of them (and, between the two gates, no use at all).
# The particle's weight multiplies by the likelihood of what it decided, a return called new being
# weighted by a fixed new-landmark likelihood $p_0$ (Montemerlo et al. 2003). Particles that decided
# differently are different hypotheses, and resampling, which copies particles in proportion to
# their weights, chooses among them. The filter counts, for each return, how many distinct
# decisions its particles made (`info.n_hypotheses`, a lower bound: two particles' new landmarks
# can share a track number). This run uses filter seed 1, on which the particles disagree at the
# twins.
#
# What each particle decided is recorded at the steps asked for (`record_particles_at`):
# `particle_decisions[t]` holds, for each particle and each of the step's returns, the number of the
# landmark (its *track*) the particle paired it with, or -1 where it left it unused, and
# `particle_started[t]` says which of those tracks the return started. `parents[t]` says which
# particle each particle copies when step t resamples, so a hypothesis can be followed from step to
# step. Each particle's track is named by the true landmark whose return started it: the truth names
# the hypotheses, as the metrics use it, and the filter never sees it.

# %%
recorded = list(range(int(lap) + 35))
fast = se.FastSLAM(model, n_particles=100, version=2, seed=1, association="nn", progress=False,
                   record_particles_at=recorded).run(data)
particles = fast.info
NEW, UNUSED = -2, -3
everyone = np.arange(100)[:, None]


def parents(t):
    """(N,): the particle of step t-1 each particle of step t descends from."""
    return particles.parents[t - 1]


decided = {}  # return k -> (N,): the origin of the landmark each particle paired it with, NEW or UNUSED
origins = {}  # step -> (N, C): the origin of the landmark in each particle's slots after that step (-1: none)
origin = np.full((100, 1), -1)  # per particle and track: the true landmark whose return started it (-1: clutter)
for t in recorded:
    if t:
        origin = origin[parents(t)]
    lo, hi = data.obs_offsets[t], data.obs_offsets[t + 1]
    track, started = particles.particle_decisions[t], particles.particle_started[t]
    grow = max(track.max(initial=0), particles.particle_tracks[t].max()) + 1 - origin.shape[1]
    origin = np.pad(origin, ((0, 0), (0, max(grow, 0))), constant_values=-1)
    choice = np.where(track < 0, UNUSED, np.where(started, NEW, origin[everyone, np.maximum(track, 0)]))
    origin[everyone.repeat(hi - lo, 1)[started], track[started]] = np.broadcast_to(truth[lo:hi], track.shape)[started]
    decided.update({lo + a: choice[:, a] for a in range(hi - lo)})
    slots = particles.particle_tracks[t]
    origins[t] = np.where(slots >= 0, origin[everyone, np.maximum(slots, 0)], -1)

GROUPS = ("pair it with its own landmark", "pair it with its twin's landmark", "start a new landmark",
          "pair it with another landmark", "leave it unused")


def groups(k):
    """(N,) int: what each particle did with return k, as an index into GROUPS."""
    own, twin_of = truth[k], (truth[k] + base.n_landmarks) % world.n_landmarks
    d = decided[k]
    return np.select([d == own, d == twin_of, d == NEW, d == UNUSED], [0, 1, 2, 4], 3)


# the return of a landmark on which the particles split between the first three groups most evenly
real_returns = [k for k in decided if truth[k] >= 0 and data.obs_step[k] < recorded[-1] - 10]
pick = max(real_returns, key=lambda k: (np.sum(np.bincount(groups(k), minlength=5)[:3] >= 5),
                                         100 - np.bincount(groups(k)).max()))
t_pick, split = int(data.obs_step[pick]), groups(pick)
weights = particles.particle_weights[t_pick]
counts = np.bincount(split, minlength=5)
print(f"{FS} (N = 100, per-particle association), filter seed 1; step {t_pick}, the return of landmark "
      f"{truth[pick]} (its twin: {(truth[pick] + base.n_landmarks) % world.n_landmarks}):")
for g, name in enumerate(GROUPS):
    if counts[g]:
        print(f"  {counts[g]:3d} particles {name}, holding {weights[split == g].sum():.2f} of the weight")
family = parents(t_pick)  # the particles' maps before the step: their parents'
had_own = np.any(origins[t_pick - 1][family] == truth[pick], axis=1)
print(f"held a landmark started from landmark {truth[pick]} before the step: {had_own[split == 0].sum()} of the "
      f"{counts[0]} that pair it with their own, {had_own[split == 1].sum()} of the {counts[1]} that pair it with the "
      f"twin's, {had_own[split == 2].sum()} of the {counts[2]} that start a new one")
descends, settled, history = split.copy(), None, [np.bincount(split, minlength=5)]
for t in range(t_pick + 1, recorded[-1] + 1):
    descends = descends[parents(t)]
    history.append(np.bincount(descends, minlength=5))
    if particles.resampled[t - 1] and settled is None:
        print(f"after the resampling of step {t - 1}: " + ", ".join(
            f"{c} descend from those that {GROUPS[g]}" for g, c in enumerate(history[-1]) if c))
    if settled is None and history[-1].max() == 100:
        settled = t
print(f"all 100 particles descend from those that {GROUPS[int(np.argmax(history[-1]))]} "
      f"from step {settled} on")
fast_scores = scores(fast, data)
fast_known = se.metrics.ate(se.FastSLAM(model, n_particles=100, version=2, seed=1, progress=False).run(known), known)
print(f"the whole run: the particles disagree on at least {np.sum(particles.n_hypotheses > 1)} of {data.n_obs} "
      f"returns; "
      f"precision {fast_scores['precision']:.3f}, recall {fast_scores['recall']:.3f}, {fast_scores['n_mapped']} "
      f"landmarks ({fast_scores['n_spurious']} spurious), ATE {fast_scores['ate']:.3f} m against {fast_known:.3f} m "
      f"with the association known")

# %%
fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6.5))
colors = ("tab:green", "tab:red", "tab:orange", "tab:purple", "0.5")
poses_t = particles.particle_poses[t_pick]
points = sensor.inverse(poses_t, data.obs_z[pick])
size = 15 + 300 * weights / weights.max()
for g, name in enumerate(GROUPS):
    if counts[g]:
        ax.scatter(*poses_t[split == g, :2].T, s=size[split == g], color=colors[g], alpha=0.45,
                   label=f"particles that {name} ({counts[g]})")
        ax.scatter(*points[split == g].T, s=14, marker="x", color=colors[g], lw=0.9)
own, own_twin = truth[pick], (truth[pick] + base.n_landmarks) % world.n_landmarks
maps_before, origin_before = particles.particle_landmarks[t_pick - 1][family], origins[t_pick - 1][family]
for which, marker, name in ((own, "s", f"started from landmark {own}"),
                            (own_twin, "^", f"started from its twin {own_twin}")):
    ax.scatter(*maps_before[origin_before == which].T, s=40, marker=marker, facecolor="none", edgecolor="k", lw=0.8,
               label=f"the particles' landmarks {name}, before the step")
ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal",
       title=f"Step {t_pick}: particle poses (size: weight), x: where the return puts the landmark,\n"
             "in the particles' own (drifted) frame")
ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.11), frameon=False)
steps = np.arange(t_pick, t_pick + len(history))
for g, name in enumerate(GROUPS):
    if counts[g]:
        ax2.step(steps, [h[g] for h in history], where="post", color=colors[g], lw=1.5,
                 label=f"descend from those that {name}")
for t in np.flatnonzero(particles.resampled[t_pick:steps[-1]]) + t_pick:
    ax2.axvline(t + 0.5, color="0.7", lw=0.8, ls=":")
ax2.set(xlabel="step (dotted: a resampling)", ylabel="particles (of 100)", ylim=(-3, 103),
        xlim=(t_pick - 0.5, min(steps[-1], t_pick + 15)), title="Resampling settles the disagreement")
ax2.legend(loc="upper left", bbox_to_anchor=(0.0, -0.11), frameon=False)
plt.tight_layout()
plt.show()

# %% [markdown]
# At step 57 the particles hold three hypotheses about the return of landmark 9, whose twin 29
# stands 1.0 m away: 11 particles pair it with their own landmark 9 (the one they started from a
# return of landmark 9), 19 with the landmark they started from its twin, and 70 start a new
# landmark from it. The split is inherited from what the particles did before: all 11 of the first
# held a landmark started from a return of landmark 9 before this step, and none of the others did
# (the 19 had mapped the twin instead). The weights decide at once: the 11 right particles hold
# 1.00 of the weight, the others 0.00, and after the resampling of step 57 all 100 particles
# descend from the 11 (the right panel: from step 58 on, one hypothesis). Each particle was
# weighted by the likelihood of its own decision at its own pose; the crosses show where the return
# puts the landmark from each particle's pose. This is what a filter with one hypothesis cannot do:
# EKF-SLAM decides each return once and keeps it; FastSLAM keeps the three answers until the
# weights have chosen.
#
# Resampling also forgets: once every particle descends from one group, the others' hypotheses are
# gone, as a filter's would be, and the survivors are only as right as their paths. Over the whole
# run the particles disagree on at least 287 of the 776 returns, and FastSLAM with per-particle
# association reaches a precision of 0.635, keeps 59 landmarks (30 spurious) and has an ATE of
# 3.104 m, against 1.873 m with the association known: on this twin circuit, with 100 particles,
# the right hypothesis is often not among the survivors.

# %% [markdown]
# ## The smoother repairs the filter's associations
#
# A smoother holds every measurement, so it can revisit every association.
# `se.GaussNewtonSmoother(model, association="jcbb")` starts from EKF-SLAM's associations and map
# (here the JCBB run of the first section, passed as `initial`), solves, then **re-associates**:
# every return of every step against the map at the smoothed estimate, with the joint covariance of
# the smoothed pose and landmarks in $S_{ij}$, by JCBB against the same gate; then it solves again,
# until a round changes no association (`slamedu/estimators/smoothers/reassociation.py`; the solves
# inside the loop use the Cauchy loss). The smoothed pose of a step is fitted to the measurements
# of the whole run, the loop closures' included, so it is far better than the filter's pose at that
# step, and an association made from it is better too. To separate what the re-association
# repairs from what smoothing alone gives, the smoother also runs on the filter's associations
# kept as they are.

# %%
def right_and_wrong(est, d):
    """(K,) bool twice: the returns the estimate associated, and those it associated rightly."""
    label = se.metrics.matched_landmarks(est, d)
    mine = np.asarray(est.info.association)
    associated = mine >= 0
    return associated, associated & (label[np.where(associated, mine, 0)] == d.true_association)


filter_run = runs["jcbb"]
smoother = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=filter_run)
kept = np.asarray(filter_run.info.association) >= 0
filter_labels = dataclasses.replace(data, obs_step=data.obs_step[kept], obs_z=data.obs_z[kept],
                                    obs_landmark=np.asarray(filter_run.info.association)[kept],
                                    true_obs_landmark=None, n_landmarks=len(filter_run.landmarks),
                                    true_landmarks=None)
as_filtered = se.GaussNewtonSmoother(model.replace(n_landmarks=len(filter_run.landmarks)),
                                     progress=False).run(filter_labels)
smoothed_known = se.GaussNewtonSmoother(model, progress=False).run(known)
repair = {f"{EKF} (JCBB)": scores(filter_run, data), f"{GN}, re-associated": scores(smoother, data)}
print(f"{'':>37} {'precision':>9} {'recall':>6} {'mapped':>6} {'spurious':>8} {'ATE [m]':>7}")
for name, row in repair.items():
    print(f"{name:>37} {row['precision']:9.3f} {row['recall']:6.3f} {row['n_mapped']:6d} {row['n_spurious']:8d} "
          f"{row['ate']:7.3f}")
print(f"{GN}: ATE {se.metrics.ate(as_filtered, known):.3f} m on the filter's associations kept, "
      f"{se.metrics.ate(smoothed_known, known):.3f} m with the association known")
info = smoother.info
print(f"re-associations: {info.association_rounds}, changing {info.association_changes.tolist()} returns "
      f"(converged: {info.association_converged})")
f_assoc, f_right = right_and_wrong(filter_run, data)
s_assoc, s_right = right_and_wrong(smoother, data)
f_wrong, s_wrong = f_assoc & ~f_right, s_assoc & ~s_right
print(f"the filter's wrong pairings: {f_wrong.sum()}; the smoother pairs {np.sum(f_wrong & s_right)} of them "
      f"rightly and leaves {np.sum(f_wrong & ~s_assoc)} unused; its own wrong pairings: {s_wrong.sum()} "
      f"({np.sum(s_wrong & ~f_wrong)} new)")
print(f"returns the filter left unused that the smoother pairs rightly: {np.sum(~f_assoc & s_right)}")
later = data.obs_step > lap  # the later laps: every return re-observes a landmark mapped a lap or more before
print(f"on the laps after the first: the filter's wrong pairings {np.sum(f_wrong & later)}, of which the smoother "
      f"pairs {np.sum(f_wrong & later & s_right)} rightly; the smoother's own wrong pairings there "
      f"{np.sum(s_wrong & later)}")

# %%
fig, axes = plt.subplots(1, 2, figsize=(15, 6), sharex=True, sharey=True)
for ax, est, name, color, wrong_mask in ((axes[0], filter_run, f"{EKF} (JCBB)", method_color("ekf"), f_wrong),
                                         (axes[1], smoother, f"{GN}, re-associated", method_color("gauss-newton"),
                                          s_wrong)):
    ax.plot(data.true_poses[:, 0], data.true_poses[:, 1], color="k", lw=0.8, label="true path")
    ax.plot(est.poses[:, 0], est.poses[:, 1], color=color, lw=1.0, label=f"{name} path")
    ax.scatter(*world.landmarks.T, s=40, facecolor="none", edgecolor="k", label="true landmarks")
    ax.scatter(*est.landmarks.T, s=16, marker="+", color="tab:red", label=f"{name} map")
    at = est.poses[data.obs_step[wrong_mask], :2]
    ax.scatter(*at.T, s=25, marker="v", color="tab:orange", zorder=4, label="pose of a wrong pairing")
    ax.set(xlabel="x [m]", aspect="equal", title=f"{name}: ATE {se.metrics.ate(est, data):.2f} m, "
           f"{wrong_mask.sum()} wrong pairings")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, frameon=False)
axes[0].set_ylabel("y [m]")
plt.tight_layout()
plt.show()

# %% [markdown]
# The same on a draw where the filter's start is confused: the second draw of the noise (seed 1),
# where EKF-SLAM with JCBB reached a precision of 0.32.

# %%
confused = se.simulate(world, seed=1, identities=False, detection_probability=0.9, clutter_rate=0.5)
confused_filter = se.EKFSLAM(model, progress=False, association="jcbb").run(confused)
confused_smoother = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(confused,
                                                                                           initial=confused_filter)
for name, est in ((f"{EKF} (JCBB)", confused_filter), (f"{GN}, re-associated", confused_smoother)):
    row = scores(est, confused)
    print(f"seed 1, {name}: precision {row['precision']:.3f}, recall {row['recall']:.3f}, "
          f"ATE {row['ate']:.3f} m")

# %% [markdown]
# Started from the filter's associations (precision 0.954, recall 0.891), the smoother
# re-associated 3 times, changing 60, 1 and then 0 returns, and stopped: converged. Its precision
# rises to 0.968 and its recall to 0.954. Of the filter's 25 wrong pairings it pairs 16 rightly and
# leaves 2 unused; it makes 12 wrong pairings of its own (19 in all), and pairs rightly 25 returns
# that the filter left unused. On the laps after the first, where every return re-observes a
# landmark mapped a lap or more before, the filter made 13 wrong pairings, and the smoother pairs 7
# of them rightly (its own wrong pairings there: 8): the loop closures that a filter got wrong and
# could not take back, repaired with the whole run in view. The ATE falls from 1.814 m to 0.286 m, most of it from smoothing
# alone: on the filter's associations kept as they are the smoother reaches 0.299 m, and the
# re-association takes it to 0.286 m, against 0.188 m with the association known.
#
# On the confused draw the re-association repairs nothing: precision 0.315 becomes 0.295 and the
# ATE 9.013 m becomes 9.258 m. It starts from the filter's map and path; when they are wrong by
# metres, the smoothed estimate built on the wrong associations is wrong too, and re-associating at
# it does not find the right pairings. A smoother repairs a filter that is mostly right, not one that
# is lost.

# %% [markdown]
# ## A recorded run without its barcodes
#
# Lesson 8's MR.CLAM dataset 6, robot 2, with the barcodes withheld
# (`se.datasets.mrclam(6, robot=2, identities=False)`): the same returns, which landmark each is
# of kept for the metrics only.

# %%
run2 = se.datasets.mrclam(6, robot=2, identities=False)
data2, model2 = run2.data, run2.model()
known2 = data2.with_true_identities()
real = {"known": se.EKFSLAM(model2, progress=False).run(known2)}
for strategy in ("nn", "jcbb"):
    real[strategy] = se.EKFSLAM(model2, progress=False, association=strategy).run(data2)
real_table = {key: scores(est, known2 if key == "known" else data2) for key, est in real.items()}
print(data2)
print(f"{EKF}, MR.CLAM 6 robot 2 ({data2.n_landmarks} true landmarks)")
print(f"{'association':>12} {'precision':>9} {'recall':>6} {'mapped':>6} {'spurious':>8} {'ATE [m]':>7}")
for key, row in real_table.items():
    print(f"{key:>12} {row['precision']:9.3f} {row['recall']:6.3f} {row['n_mapped']:6d} {row['n_spurious']:8d} "
          f"{row['ate']:7.3f}")

# %% [markdown]
# JCBB more than doubles the error of the known-association filter here (ATE 0.507 m against
# 0.213 m): it keeps 27 landmarks for the 15 true ones, 13 of them matched to no true landmark,
# and gives fewer than half of the returns it associates to the right landmark (precision
# 0.458). Nearest neighbour does worse still (0.645 m). The reason is in the landmarks and the
# sensor. Measure how far each landmark stands from its nearest neighbour, and
# compare with the range noise of the calibrated model:

# %%
spacing = np.linalg.norm(data2.true_landmarks[:, None] - data2.true_landmarks[None], axis=-1)
np.fill_diagonal(spacing, np.inf)
nearest = spacing.min(axis=1)
range_sd, bearing_sd = np.sqrt(np.diag(model2.obs_noise))
print(f"nearest other landmark: {nearest.min():.2f} to {nearest.max():.2f} m; "
      f"range noise sd {range_sd:.3f} m, bearing noise sd {bearing_sd:.4f} rad")
# from the TRUE pose, with the TRUE landmarks and only the sensor's noise R: is the measured
# landmark's nearest neighbour inside the 99 % gate too?
gate = chi2_threshold(0.99, 2)
poses = data2.true_poses[data2.obs_step]
inside_too = np.zeros(data2.n_obs, dtype=bool)
for k in range(data2.n_obs):
    j = data2.true_association[k]
    other = int(np.argmin(spacing[j]))
    y = model2.sensor.residual(data2.obs_z[k], model2.sensor.h(poses[k], data2.true_landmarks[[other]])[0])
    inside_too[k] = y @ np.linalg.solve(model2.obs_noise, y) < gate
print(f"returns whose landmark's nearest neighbour also passes the gate, from the true pose: "
      f"{inside_too.mean():.0%} of {data2.n_obs}")

# %% [markdown]
# The landmarks stand in close clusters, each 0.18 to 0.25 m from its nearest neighbour, less
# than one standard deviation of the range noise (about 0.35 m). Even from the true pose, with
# the true landmarks, most returns (68 %) would pass the gate of their landmark's nearest
# neighbour too. For those returns the gate cannot tell a landmark from its neighbour with the
# pose known, and joint compatibility adds only the correlations through an uncertain pose.
# Each wrong pairing is then kept, as the loop closure showed. The barcodes were doing work that
# the gate cannot do at this spacing.
#
# ## What comes next
#
# Each family handles association its own way. The filter commits to every pairing when it makes
# it and never sees its residual again. FastSLAM keeps
# several hypotheses in its particles and lets the resampling choose, but only among the
# hypotheses its particles still hold. The smoother revisits every pairing with the whole run in
# view and bounds what a wrong one does with the Cauchy loss, but it starts from a filter's
# associations and cannot repair a start that is lost. It need not take a filter's start:
# `se.compare(data, model, association="jcbb", initial="grown")` has Gauss-Newton grow its own,
# stretch by stretch, and turn and shift the poses after each gap without landmarks until the
# returns that follow it fit the map so far, before it pairs them. It takes minutes on this run,
# too long for a lesson: `benchmarks/association_mrclam.py` measures it on both robots, and says
# where it fails. The fixed-lag smoother
# (`se.FixedLagSmoother(model, association="jcbb")`) sits between: it re-associates only the steps
# still in its window, each judged against the window's Gaussian without that step's own returns, and
# a pairing becomes final when its pose leaves the window. With a lag of 10 steps the window never
# reaches back to the lap before, so the pairings of a loop closure are final before the rest of the
# loop's evidence arrives. Still missing from the package: FastSLAM takes no JCBB (each particle's
# search is greedy maximum likelihood). `benchmarks/association.py` measures every family on a longer
# circuit, and `benchmarks/association_fixed_lag.py --twins 40` the fixed-lag smoother on 40 draws of
# this one.
#
# ## Summary
#
# - Without identities, an estimator sees returns: some of landmarks, some clutter, and some
#   landmarks in view not returned at all.
# - A pairing is individually compatible when its innovation's squared Mahalanobis distance
#   $y^\top S^{-1} y$ lies inside the $\chi^2_2$ gate.
# - Nearest neighbour judges each pairing alone and fails where landmarks stand close together
#   and the pose is uncertain; JCBB judges the hypothesis as a whole, through the correlations
#   of the innovations. It is more precise than nearest neighbour on most draws of the twin
#   circuit, but it still makes wrong pairings, and on most draws the filter's error stays well
#   above the known association's; in dense clutter neither search holds.
# - A filter cannot take back an association: one wrong pairing at a loop closure changes the
#   estimate for the rest of the run.
# - One wrong pairing 20 m off multiplies the error of EKF-SLAM and of the Gauss-Newton smoother
#   with the Gaussian loss several times; with the Cauchy loss the smoother ignores it; FastSLAM's
#   per-particle maps keep it to one landmark and one step's pose.
# - FastSLAM with per-particle association holds competing hypotheses about a return, and
#   resampling settles them within a few steps, for better or worse.
# - Re-associating at the smoothed estimate repairs most of a mostly right filter's wrong pairings
#   and raises precision and recall; it cannot repair a filter that is lost.
# - Where landmarks are closer together than the sensor's noise (MR.CLAM 6), neither nearest
#   neighbour nor JCBB tells them apart: the filter's error more than doubles.
#
# ## Exercises
#
# **1. The gate.** Write `passes_gate(innovation, S, probability)`, returning whether a pairing
# with innovation `innovation` (2,) and innovation covariance `S` (2×2) passes the gate
# $\chi^2_2(\alpha)$ at `probability` $\alpha$ (`scipy.stats.chi2.ppf`).

# %%
def passes_gate(innovation, S, probability=0.99):
    raise NotImplementedError  # your code here


lesson10.check_gate(passes_gate)

# %% [markdown]
# **2. JCBB's bound.** Write `can_prune(paired, decided, n_measurements, best_paired)`: a partial
# hypothesis with `paired` pairings has decided the first `decided` of `n_measurements` returns;
# the best complete hypothesis found so far has `best_paired` pairings. Return True when no
# completion of this hypothesis can be the answer (JCBB drops the branch), False when it must be
# searched. Remember what JCBB does with a tie in the number of pairings.

# %%
def can_prune(paired, decided, n_measurements, best_paired):
    raise NotImplementedError  # your code here


lesson10.check_can_prune(can_prune)

# %% [markdown]
# **3. The Cauchy weight.** Write `cauchy_weight(e2, c)`: the weight $\rho'(e^2)$ that the Cauchy
# loss $\rho(s) = c^2 \log(1 + s / c^2)$ gives a measurement whose whitened squared residual is
# `e2`, with scale `c` (the package's default is 2.3849). This is the factor by which the
# Gauss-Newton smoother's iteratively reweighted least squares multiplies that measurement's
# information in the next solve.

# %%
def cauchy_weight(e2, c):
    raise NotImplementedError  # your code here


lesson10.check_cauchy_weight(cauchy_weight)

# %% [markdown]
# Stuck? `se.exercises.solution(10, "passes_gate")`, `se.exercises.solution(10, "can_prune")` and
# `se.exercises.solution(10, "cauchy_weight")` show worked solutions.
