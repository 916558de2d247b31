# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     notebook_metadata_filter: kernelspec,jupytext
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lesson 4 — The seed, reproduced and improved
#
# This course grew out of a 2017 notebook that solved this exact SLAM problem
# with PyMC3's automatic variational inference (ADVI): a mean-field Gaussian
# fitted by stochastic gradient ascent, 200,000 iterations, seven minutes. Here
# we fit the same posterior with the same family, explain what the notebook's
# objective (the ELBO) measures, see why it needed so many iterations, and do
# it in a fraction of a second. Then we keep the correlations the mean field
# throws away, and fix the model the notebook got wrong.
#
# **What you will learn**
#
# - what the seed's model assumes, where it disagrees with the simulation, and what that does to the estimate;
# - what the evidence lower bound (ELBO) is, term by term, and why maximising it fits a Gaussian to the posterior;
# - why plain ADVI needs hundreds of thousands of steps here (conditioning) and how second-order updates need tens;
# - why the heading residual has to be wrapped;
# - how much uncertainty the mean-field family hides, against a structured (sparse) Gaussian and the Laplace approximation.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import finish_map, plot_estimate, plot_world
from slamedu.plotting import (plot_elbo, plot_posterior_samples, plot_std_ratio,
                                          plot_uncertainty_comparison)

FAST = os.environ.get("SLAMEDU_FAST") == "1"  # the test suite's fast mode: a shorter Adam run
plt.rcParams["figure.dpi"] = 100

world = se.scenarios.seed()
data = se.simulate(world, seed=0)  # seed=0 replays the notebook's random draws exactly
seed_model = world.model()                  # what the notebook assumed
matched_model = world.model(matched=True)   # what the simulation did
print(data)

# %% [markdown]
# ## The seed's model, and its mismatch
#
# The notebook simulates the car with motion noise of standard deviation 0.1 (metres and
# radians) per step, but its model says 0.01. The measurements are as precise as the model
# says (0.01 in range and bearing). A model that is ten times too sure of the odometry keeps
# the path close to dead reckoning and blames the measurements instead.

# %%
for name, model in (("seed's model", seed_model), ("matched model", matched_model)):
    print(f"{name:14s} motion sd {np.sqrt(np.diag(model.motion_noise)).round(3)}, "
          f"observation sd {np.sqrt(np.diag(model.obs_noise)).round(3)}")

map_seed = se.GaussNewtonSmoother(seed_model, progress=False).run(data)
map_matched = se.GaussNewtonSmoother(matched_model, progress=False).run(data)
for name, est in (("seed's model", map_seed), ("matched model", map_matched)):
    error = np.linalg.norm(est.poses[:, :2] - data.true_poses[:, :2], axis=1)
    spread = np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))
    print(f"{name:14s} MAP path RMSE {np.sqrt(np.mean(error**2)):.2f} m, "
          f"median error / reported std {np.median(error / spread):.1f}")

# %% [markdown]
# With the seed's model the best path (the MAP) is more than twice as far from the truth
# as with the matched model, and it is *overconfident*: its errors are about ten of its own
# standard deviations. With the matched model the errors are at most about one standard
# deviation, as they should be. Keep this in mind for the rest of the lesson: we first reproduce the
# seed faithfully, mistakes included, and fix the model at the end.

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
for ax, est, title in ((axes[0], map_seed, "seed's model (motion sd 0.01)"),
                       (axes[1], map_matched, "matched model (motion sd 0.1)")):
    plot_world(data, ax=ax, rays=False, legend=False)
    plot_estimate(est, ax=ax, ellipses_every=4, label="MAP", start_pose=data.start_pose)
    finish_map(ax, title)
plt.show()

# %% [markdown]
# ## The ELBO, term by term
#
# Variational inference picks the member $q$ of a family of distributions closest to the
# posterior in Kullback-Leibler divergence. Because the posterior's normaliser
# $p(Z \mid U)$ is unknown, it maximises instead the *evidence lower bound*
#
# $$
# \mathrm{ELBO}(q) = \mathbb E_q\big[\log p(S, M, Z \mid U)\big] + H[q]
#   = \log p(Z \mid U) - \mathrm{KL}\big(q \,\|\, p(S, M \mid Z, U)\big) .
# $$
#
# The expected log joint splits along the factors of the model: the motion factors
# $\sum_t \mathbb E_q \log N(s_t; f(s_{t-1}, u_t), Q)$ (does the path follow the controls?),
# the observation factors $\sum_k \mathbb E_q \log N(z_k; h(s_{t_k}, m_{j_k}), R)$ (does the
# map explain the measurements?), and the landmark prior. The entropy $H[q]$ rewards
# spreading out; without it the best $q$ would collapse onto the MAP point. The mean-field
# family, the seed's choice, is $q = \prod_i N(x_i; \mu_i, \sigma_i^2)$ over all $3T + 2M$
# coordinates. Its samples are *reparameterised*, $x = \mu + \sigma \odot \varepsilon$ with
# $\varepsilon \sim N(0, I)$, so the Monte Carlo ELBO has gradients with respect to $\mu$ and $\sigma$.

# %%
mean_field = se.VariationalSmoother(seed_model, family="mean-field", progress=False, seed=0)
est_mf = mean_field.run(data)
terms = mean_field.elbo_terms(n_samples=2000)
for name, value in terms.items():
    print(f"{name:13s} {value:10.1f} nats")
print(f"fitted in {est_mf.runtime_s:.2f} s, {est_mf.info['iterations']} iterations, "
      f"converged: {est_mf.info['converged']}")

# %% [markdown]
# The motion term is the most negative part: with a motion sd of 0.01 the fitted path
# cannot follow the controls *and* the measurements, and every metre of disagreement costs
# $1/(2 \cdot 0.01^2) = 5000$ nats per squared metre. The entropy is negative: a Gaussian
# narrower than one unit in every coordinate has negative differential entropy. The seed's
# final printed loss, 1,879, is the negative of its ELBO; ours is higher by more than 200
# nats, so the seed's 200,000 iterations ended well short of the mean-field optimum.

# %% [markdown]
# ## Why the seed needed 200,000 iterations
#
# Adam, the optimiser behind ADVI, takes steps of about the learning rate in each
# coordinate, whatever the curvature. That equalises the scales of the coordinates but not
# their *correlations*. The posterior here is strongly correlated along the chain of poses:

# %%
laplace_std = np.sqrt(np.concatenate([np.diagonal(map_seed.pose_covs, axis1=1, axis2=2).ravel(),
                                      np.diagonal(map_seed.landmark_covs, axis1=1, axis2=2).ravel()]))
graph = mean_field.graph
jacobian = graph.jacobian(mean_field.posterior.mean)
information = (jacobian.T @ jacobian).toarray()
scale = 1.0 / np.sqrt(np.diag(information))
eigenvalues = np.linalg.eigvalsh(information * scale[:, None] * scale[None])
print(f"largest / smallest posterior std: {laplace_std.max() / laplace_std.min():.0f}")
print(f"condition number after scaling each coordinate: {eigenvalues.max() / eigenvalues.min():.2g}")

# %% [markdown]
# After rescaling each coordinate, the curvature still has a condition number above
# $10^4$: a first-order method moves along the chain's soft directions about that many
# times slower than along the stiff ones, and its Monte Carlo gradient noise stops it from
# taking bigger steps. A second-order method fixes this: at the optimum the ELBO's gradient
# conditions are $\mathbb E_q[\nabla \log p] = 0$ and $1/\sigma_i^2 = \mathbb E_q[-\partial^2 \log p/\partial x_i^2]$,
# so the smoother iterates
#
# $$
# \mu \leftarrow \mu + (J^\top J)^{-1}\, \mathbb E_q[\nabla \log p(x)], \qquad
# \sigma_i^{-2} \leftarrow \mathbb E_q\big[-\partial^2 \log p / \partial x_i^2\big],
# $$
#
# with $J^\top J$ the sparse Gauss-Newton matrix (the ELBO's curvature in $\mu$) and the
# second expectation estimated from gradients by Stein's lemma. The figure compares it with
# Adam, the seed's optimiser, started from the same point.

# %%
n_adam = 1000 if FAST else 5000
adam = se.VariationalSmoother(seed_model, optimizer="adam", max_iterations=n_adam, progress=False).run(data)
fig, ax = plt.subplots(figsize=(9, 5))
plot_elbo({f"mean field, natural (second-order): {est_mf.info['iterations']} iterations": est_mf.info["elbo_history"],
           f"mean field, Adam (the seed's ADVI): {adam.info['iterations']} iterations": adam.info["elbo_history"]},
          best=est_mf.info["elbo"], ax=ax, smooth=20,
          reference={"the seed's final ELBO after 200,000 Adam steps (-1,879)": -1879.0})
plt.show()
print(f"Adam after {adam.info['iterations']} steps: {adam.info['elbo_history'][-100:].mean():.0f} nats "
      f"({adam.runtime_s:.1f} s); natural: {est_mf.info['elbo']:.0f} nats ({est_mf.runtime_s:.2f} s)")

# %% [markdown]
# The second-order fit converges in a few dozen iterations at most (here about ten); Adam,
# after the thousands of steps we gave it, is still more than a hundred nats below, and the
# seed, after 200,000, still about 270.
# The first iterations of the natural fit use the quadratic model of the ELBO at the mean
# (cheap Gauss-Newton steps while the mean is far away), then the sampled ELBO itself.
#
# ## Why the heading residual must be wrapped
#
# The car turns through more than two full circles, so its heading crosses $\pm\pi$. A
# motion factor compares the pose's heading with the predicted one; if the difference is
# not wrapped, a heading of $\pi - 0.01$ against a prediction of $-\pi + 0.01$ is an error of
# $6.26$ rad instead of $0.02$, with the motion sd of 0.01 that is a penalty of about
# $2 \cdot 10^5$ nats, and the optimiser bends the path to avoid it.

# %%
unwrapped = se.VariationalSmoother(seed_model, progress=False, wrap_residuals=False).run(data)
print(f"ELBO with the heading residual wrapped {est_mf.info['elbo']:.0f} nats, "
      f"unwrapped {unwrapped.info['elbo']:.0f} nats")

# %% [markdown]
# Without wrapping the fit ends far lower, more than a hundred nats below, at a path that
# is worse for reasons that have nothing to do with the data. (The Gauss-Newton smoother's
# tests show the same on longer runs as extra iterations.)
#
# ## Samples of the path and the map
#
# A posterior is more than its mean. Drawing from $q$ shows what each family believes. The
# *structured* family keeps the correlations: its precision matrix has the sparsity of the
# factor graph (each pose tied to its neighbours, each landmark to the poses that saw it).
# Because $-\log p$ is a sum of factors, its expected Hessian is non-zero exactly there, so
# the best Gaussian of all already has this sparsity: the structured family loses nothing
# against a dense one and scales linearly in the length of the run. With its default
# Gauss-Newton curvature, evaluated at the mean, its fixed point is the Laplace
# approximation, computed with sparse algebra (a Schur complement on the landmarks and a
# banded Cholesky factor of the pose chain); that also gives its samples.

# %%
structured = se.VariationalSmoother(seed_model, family="structured", progress=False)
est_st = structured.run(data)
fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
for ax, smoother, title in ((axes[0], mean_field, "mean-field samples"), (axes[1], structured, "structured samples")):
    poses, landmarks = smoother.sample(200, seed=1)
    plot_posterior_samples(data, poses, landmarks, ax=ax, n_paths=40, title=title)
plt.show()

# %% [markdown]
# The mean-field samples are a thin bundle around one path: every coordinate is
# independent, so it cannot say "the whole path may be shifted together". The structured
# samples fan out along the path the way the real uncertainty does, growing with the
# distance driven since the last good sighting.
#
# ## Mean field against structured against Laplace
#
# The Laplace approximation (a Gaussian at the MAP with the Gauss-Newton precision) is
# the reference. For a Gaussian with precision $\Lambda$ the mean-field optimum has
# variances $1/\Lambda_{ii}$, while the true marginal variances are $(\Lambda^{-1})_{ii}$,
# which is never smaller: the mean field *shrinks* the uncertainty wherever coordinates are correlated.

# %%
def stds(est):
    return np.sqrt(np.concatenate([np.diagonal(est.pose_covs, axis1=1, axis2=2).ravel(),
                                   np.diagonal(est.landmark_covs, axis1=1, axis2=2).ravel()]))


ratio_mf, ratio_st = stds(est_mf) / laplace_std, stds(est_st) / laplace_std
print(f"mean-field / Laplace std: median {np.median(ratio_mf):.3f}, largest {ratio_mf.max():.2f}")
print(f"structured / Laplace std: between {ratio_st.min():.4f} and {ratio_st.max():.4f}")
fig, axes = plt.subplots(1, 3, figsize=(16, 5))
three = {"structured": est_st, "Laplace": map_seed, "mean-field": est_mf}
plot_uncertainty_comparison(three, ax=axes[0], step=data.n_steps // 2)
plot_uncertainty_comparison(three, ax=axes[1], landmark=3)
plot_std_ratio({"mean-field / Laplace": ratio_mf, "structured / Laplace": ratio_st}, ax=axes[2],
               title="per-coordinate standard deviation ratio")
plt.show()

# %% [markdown]
# Every mean-field standard deviation is below the Laplace one, typically by a factor of
# about ten; the structured family agrees with Laplace within a few percent. The mean-field
# means, on the other hand, are within a few centimetres of the MAP: the mean field gets
# the centre right and the spread wrong.
#
# ## The matched model
#
# Finally, the fix the seed needed: tell the model the truth about the motion noise.

# %%
matched = se.VariationalSmoother(matched_model, family="structured", progress=False).run(data)
for name, est in (("seed's model", est_st), ("matched model", matched)):
    error = np.linalg.norm(est.poses[:, :2] - data.true_poses[:, :2], axis=1)
    spread = np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))
    print(f"{name:14s} structured VI: path RMSE {np.sqrt(np.mean(error**2)):.2f} m, "
          f"median error / std {np.median(error / spread):.1f}")
fig, ax = plt.subplots(figsize=(7, 6))
plot_world(data, ax=ax, rays=False, legend=False)
plot_estimate(matched, ax=ax, ellipses_every=4, label="structured VI, matched model", start_pose=data.start_pose)
finish_map(ax, "matched model: honest ellipses")
plt.show()

# %% [markdown]
# With the matched model the path error drops by more than a third and the reported
# uncertainty is honest: the errors are at most about one standard deviation, not ten.
#
# One warning before you trust the mean field with it. "The mean field gets the centre
# right" held above because the seed's narrow posterior is nearly Gaussian, and for a
# Gaussian the mean-field mean *is* the posterior mean. The matched posterior is wide
# (0.1 rad of heading noise per step) and far from Gaussian along the chain.

# %%
matched_mf = se.VariationalSmoother(matched_model, family="mean-field", progress=False).run(data)
shift = np.linalg.norm(matched_mf.poses[:, :2] - matched.poses[:, :2], axis=1)
mf_error = np.linalg.norm(matched_mf.poses[:, :2] - data.true_poses[:, :2], axis=1)
print(f"matched model, mean-field VI: path RMSE {np.sqrt(np.mean(mf_error**2)):.2f} m; its path lies up to "
      f"{shift.max():.1f} m from the structured (Laplace) one")

# %% [markdown]
# The mean field now sits metres away from the centre. Its ELBO is
# $\mathbb E_q[\log p] + \sum_i \log \sigma_i + 	ext{const}$, and its best $\sigma_i$ are the
# posterior's *conditional* standard deviations, which depend on where $q$ sits because the
# model is nonlinear. Moving the whole path can buy more entropy than it costs in
# log-probability, and on this posterior it does. The structured family, which keeps the
# correlations, has no such incentive. Read the mean field's centre with care whenever the
# posterior is wide.
#
# ## Summary
#
# - The seed's model assumes motion noise ten times smaller than the simulation's; its
#   estimate is worse and about ten times overconfident. Matching the model fixes both.
# - The ELBO is the expected log joint (motion, observations, prior) plus the entropy of $q$;
#   it is a lower bound on the evidence in nats, so runs can be compared by it.
# - The posterior is badly conditioned along the chain of poses. First-order ADVI crawls
#   (the seed ended about 270 nats short after 200,000 steps); second-order updates of the
#   same mean-field family converge in a few dozen iterations, in a fraction of a second.
# - Angles must be compared modulo $2\pi$: wrap every angle residual.
# - The mean field shrinks the variances (here by about ten times); a structured Gaussian
#   with the factor graph's sparsity keeps the correlations and matches Laplace. On a wide,
#   non-Gaussian posterior (the matched model) the mean field's centre moves too.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells
# you what is right and what is wrong.
#
# **1. The entropy of a diagonal Gaussian.** Write `diagonal_entropy(log_std)` returning
# $H[q]$ in nats for $q = \prod_i N(\mu_i, \sigma_i^2)$, $\sigma_i = e^{\text{log\_std}_i}$.

# %%
from slamedu.exercises import lesson04


def diagonal_entropy(log_std):
    raise NotImplementedError  # your code here


lesson04.check_diagonal_entropy(diagonal_entropy)

# %% [markdown]
# **2. The reparameterised sample.** Write `reparameterised_sample(mean, log_std, eps)`
# returning $x = \mu + \sigma \odot \varepsilon$ for one $\varepsilon$ (shape $(n,)$) or a batch ($(S, n)$).

# %%
def reparameterised_sample(mean, log_std, eps):
    raise NotImplementedError  # your code here


lesson04.check_reparameterised_sample(reparameterised_sample)

# %% [markdown]
# **3. The mean-field variance.** For a 2-D Gaussian with precision matrix $\Lambda$, write
# `mean_field_variance(precision)` returning the two variances of the mean-field optimum.
# Compare them with the true marginal variances for $\Lambda = \begin{pmatrix} 101 & -99 \\ -99 & 101 \end{pmatrix}$.

# %%
def mean_field_variance(precision):
    raise NotImplementedError  # your code here


lesson04.check_mean_field_variance(mean_field_variance)
