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
# # Lesson 5 — The seed, reproduced and improved
#
# This course grew out of a 2017 notebook that solved this exact SLAM problem
# with PyMC3's automatic variational inference (ADVI): a mean-field Gaussian
# fitted by stochastic gradient ascent, 200,000 iterations, seven minutes. Here
# we fit the same posterior with the same family, explain what the notebook's
# objective (the ELBO) measures, see why it needed so many iterations, and do
# it in about ten iterations. Then we keep the correlations the mean field
# throws away, and fix the model the notebook got wrong.
#
# **What you will learn**
#
# - what the seed's model assumes, where it disagrees with the simulation, and what that does to the estimate;
# - what the evidence lower bound (ELBO) is, term by term, and why maximising it fits a Gaussian to the posterior;
# - why plain ADVI needs hundreds of thousands of steps here (conditioning) and how second-order updates need tens;
# - why the heading residual has to be wrapped;
# - how much uncertainty the mean-field family hides, against a structured (sparse) Gaussian and the Laplace approximation.
# - how a reference posterior (Hamiltonian Monte Carlo, checked by split-R-hat) shows which error bars are honest: a higher ELBO does not mean calibrated.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.plotting import finish_map, plot_estimate, plot_world
from slamedu.plotting import (plot_elbo, plot_posterior_samples, plot_std_ratio,
                                          plot_uncertainty_comparison)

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
# as with the matched model, and it is *overconfident*: its median error is 9.5 of its own
# standard deviations. With the matched model the median error is about 0.6 of a standard
# deviation, as it should be for an honest Gaussian. Keep this in mind for the rest of the
# lesson: we first reproduce the seed faithfully, mistakes included, and fix the model at the end.

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 6.5))
for ax, est, title in ((axes[0], map_seed, "seed's model (motion sd 0.01)"),
                       (axes[1], map_matched, "matched model (motion sd 0.1)")):
    plot_world(data, ax=ax, rays=False, legend=False)
    plot_estimate(est, ax=ax, ellipses_every=4, label="MAP", start_pose=data.start_pose)
    finish_map(ax, title, legend=False)
fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize="small")
fig.subplots_adjust(bottom=0.22)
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
est_mf = se.VariationalSmoother(seed_model, family="mean-field", progress=False, seed=0).run(data)
mean_field = est_mf.posterior  # the fitted q: its samples and the ELBO's terms travel with the estimate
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
# final printed loss, 1,879, is the negative of its ELBO, but of a slightly different model:
# the seed left the heading residual unwrapped. We compare the two on the same model below.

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
jacobian = graph.jacobian(mean_field.mean)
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
# second expectation estimated from gradients by Stein's lemma.
#
# Adam, the seed's optimiser, gets a fair schedule here: it starts with each $\sigma_i$ at
# the mean-field optimum of the local Gaussian, halves its learning rate whenever three
# windows of 100 steps show no drift of the gradient beyond its Monte Carlo noise, and stops
# when that test passes at 1/64 of the starting rate. We run it twice on the model with the
# wrapped residuals: from dead reckoning, where the natural fit starts too, and from the MAP.

# %%
adam_steps = 40000
adam = se.VariationalSmoother(seed_model, optimizer="adam", max_iterations=adam_steps, progress=False).run(data)
adam_map = se.VariationalSmoother(seed_model, optimizer="adam", progress=False).run(data, initial=map_seed)
best = mean_field.elbo_terms(8192, seed=4)["elbo"]
for name, est in (("Adam from dead reckoning", adam), ("Adam from the MAP", adam_map)):
    shift = np.linalg.norm(est.poses[:, :2] - est_mf.poses[:, :2], axis=1).max()
    print(f"{name:25s}: {est.info['iterations']:5d} steps ({est.runtime_s:.1f} s), stopped by its test: "
          f"{est.info['converged']}, {best - est.posterior.elbo_terms(8192, seed=4)['elbo']:6.1f} nats below the "
          f"optimum, poses up to {shift:.2f} m from it")
print(f"natural (second-order): {est_mf.info['iterations']} iterations ({est_mf.runtime_s:.2f} s)")
adam_elbo = adam.posterior.elbo_terms(8192, seed=4)["elbo"]
pymc5_loss = 1882  # PyMC 5's ADVI on the seed's notebook: its loss after 200,000 steps (measured with PyMC 5, not run here)
print(f"Adam from dead reckoning ends at ELBO {adam_elbo:.0f} nats, {-pymc5_loss - adam_elbo:.0f} below PyMC 5's "
      f"-{pymc5_loss} (200,000 steps); {adam.info['n_samples']} samples per step")
print(f"  its last learning rate {adam.info['learning_rate']:.5f} ({0.05 / adam.info['learning_rate']:.0f} times "
      f"below the first); gradient test of its last 3 windows: "
      f"{', '.join(f'{chi:.2f}' for chi in adam.info['gradient_test'][-3:])}, threshold "
      f"{adam.info['gradient_test_threshold']:.2f}")
rescue = se.VariationalSmoother(seed_model, progress=False).run(data, initial=adam)
print(f"  the natural fit started where Adam stopped: {rescue.info['iterations']} iterations to ELBO "
      f"{rescue.info['elbo']:.0f}, poses up to "
      f"{np.linalg.norm(rescue.poses[:, :2] - est_mf.poses[:, :2], axis=1).max():.2f} m from the optimum's")

# %% [markdown]
# The second-order fit converges in about ten iterations. Adam from the MAP stops by its
# gradient test at the same optimum (within a small fraction of a nat, poses within a few
# centimetres). From dead reckoning the same schedule stops hundreds of nats below and metres
# away, and below the loss PyMC 5's ADVI reaches on the seed's notebook in 200,000 steps (1,882,
# measured with PyMC 5 outside this lesson, which does not run it). Why it stops there is printed
# above: its gradient test compares each coordinate's mean gradient over a window of steps with
# its Monte Carlo noise (about 1 for pure noise), and in the last three windows it read below the
# threshold at a learning rate 64 times below the first. Along the chain's soft directions the
# remaining pull is smaller than the noise of the 16 samples per step, so no test on these
# gradients can see it. The pull is there: started where Adam stopped, the natural fit climbs back to the optimum (printed
# above). The problem is the optimiser, not the posterior.
#
# ## Why the heading residual must be wrapped
#
# The car turns through more than two full circles, so its heading crosses $\pm\pi$. A
# motion factor compares the pose's heading with the predicted one; if the difference is
# not wrapped, a heading of $\pi - 0.01$ against a prediction of $-\pi + 0.01$ is an error of
# $6.26$ rad instead of $0.02$, with the motion sd of 0.01 that is a penalty of about
# $2 \cdot 10^5$ nats, and the optimiser bends the path to avoid it. This is the model the
# seed fitted, so it is also where its final ELBO belongs.

# %%
unwrapped = se.VariationalSmoother(seed_model, progress=False, wrap_residuals=False).run(data)
unwrapped_at_map = se.VariationalSmoother(seed_model, progress=False, wrap_residuals=False).run(data, initial=map_seed)
adam_unwrapped = se.VariationalSmoother(seed_model, optimizer="adam", wrap_residuals=False, max_iterations=adam_steps,
                                        progress=False).run(data)
print(f"wrapped residuals, natural from dead reckoning:   {est_mf.info['elbo']:10.0f} nats")
print(f"unwrapped, natural from dead reckoning:           {unwrapped.info['elbo']:10.0f} nats")
print(f"unwrapped, natural from the MAP:                  {unwrapped_at_map.info['elbo']:10.0f} nats")
print(f"unwrapped, Adam from dead reckoning:              {np.mean(adam_unwrapped.info['elbo_history'][-100:]):10.0f} nats")
print(f"the seed (unwrapped, PyMC3 ADVI, 200,000 steps):  {-1879:10.0f} nats, "
      f"{unwrapped_at_map.info['elbo'] + 1879:.0f} below the unwrapped optimum")

# %%
fig, axes = plt.subplots(1, 2, figsize=(15, 5))
plot_elbo({f"natural: {est_mf.info['iterations']} iterations": est_mf.info["elbo_history"],
           f"Adam from dead reckoning: {adam.info['iterations']} steps": adam.info["elbo_history"],
           f"Adam from the MAP: {adam_map.info['iterations']} steps": adam_map.info["elbo_history"]},
          best=est_mf.info["elbo"], ax=axes[0], smooth=20, title="wrapped residuals (this package's model)")
plot_elbo({f"natural from dead reckoning: {unwrapped.info['iterations']} iterations": unwrapped.info["elbo_history"],
           f"natural from the MAP: {unwrapped_at_map.info['iterations']} iterations": unwrapped_at_map.info["elbo_history"],
           f"Adam from dead reckoning: {adam_unwrapped.info['iterations']} steps": adam_unwrapped.info["elbo_history"]},
          best=unwrapped_at_map.info["elbo"], ax=axes[1], smooth=20,
          reference={"the seed's final ELBO after 200,000 Adam steps (-1,879)": -1879.0},
          title="unwrapped heading residual (the seed's model)")
plt.show()

# %% [markdown]
# On the seed's own (unwrapped) model the optimum is the same as with wrapping, about
# −1,608 nats, when the fit starts from a path whose headings need no 2π jumps (the MAP).
# From dead reckoning, whose headings jump by 2π where they cross ±π, the unwrapped fit ends
# about 450,000 nats lower (−451,829): the 2π penalties dominate everything, and Adam from
# dead reckoning ends lower still. The seed, after
# 200,000 steps on that model, ended about 270 nats below its optimum.
#
# ## Keeping the correlations: exactly sparse Gaussian VI
#
# A posterior is more than its mean. The *structured* family keeps the correlations: its
# precision matrix has the sparsity of the factor graph (each pose tied to its neighbours,
# each landmark to the poses that saw it). Because $-\log p = \sum_k \varphi_k$ is a sum of
# factors, the ELBO's optimum satisfies
#
# $$
# \Lambda = \mathbb E_q[\nabla^2 (-\log p)] = \sum_k P_k^\top\, \mathbb E_{q_k}[\nabla^2 \varphi_k]\, P_k ,
# \qquad \mathbb E_q[\nabla \log p] = 0,
# $$
#
# which is non-zero exactly where two unknowns share a factor: the best Gaussian of all
# already has this sparsity, so the structured family loses nothing against a dense one
# (Barfoot, Forbes and Yoon, 2020). Each factor's expectation needs only the marginal of $q$
# over that factor's unknowns (a pose pair, or a pose and a landmark), which selected
# inversion of the sparse precision gives without forming the dense covariance; the
# expectations are taken by a fifth-degree cubature rule over each marginal. This is *not*
# the Laplace approximation (the MAP with the precision $J^\top J$ there): it is the ELBO's
# optimum over all Gaussians.

# %%
est_st = se.VariationalSmoother(seed_model, family="structured", progress=False).run(data)
structured = est_st.posterior
structured_elbo, _ = structured.sampled_elbo(n_samples=4096, seed=2)
laplace_elbo, _ = map_seed.posterior.sampled_elbo(n_samples=4096, seed=2)  # the Laplace Gaussian N(MAP, (J^T J)^-1)
print(f"structured VI: {est_st.info['iterations']} iterations, {est_st.runtime_s:.2f} s, converged "
      f"{est_st.info['converged']}, ELBO {est_st.info['elbo']:.1f} (cubature), {structured_elbo:.1f} (4,096 samples)")
print(f"the Laplace Gaussian's ELBO (4,096 samples): {laplace_elbo:.1f}, {structured_elbo - laplace_elbo:.1f} nats lower")
fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
for ax, smoother, title in ((axes[0], mean_field, "mean-field VI samples"), (axes[1], structured, "structured VI samples")):
    poses, landmarks = smoother.sample(200, seed=1)
    plot_posterior_samples(data, poses, landmarks, ax=ax, n_paths=40, title=title)
    ax.get_legend().remove()
fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=4, fontsize="small")
fig.subplots_adjust(bottom=0.18)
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
# the classical reference. For a Gaussian with precision $\Lambda$ the mean-field optimum has
# variances $1/\Lambda_{ii}$, while the true marginal variances are $(\Lambda^{-1})_{ii}$,
# which is never smaller: the mean field *shrinks* the uncertainty wherever coordinates are correlated.

# %%
def stds(est):
    return np.sqrt(np.concatenate([np.diagonal(est.pose_covs, axis1=1, axis2=2).ravel(),
                                   np.diagonal(est.landmark_covs, axis1=1, axis2=2).ravel()]))


ratio_mf, ratio_st = stds(est_mf) / laplace_std, stds(est_st) / laplace_std
print(f"mean-field / Laplace std: median {np.median(ratio_mf):.3f}, largest {ratio_mf.max():.2f}")
print(f"structured / Laplace std: between {ratio_st.min():.2f} and {ratio_st.max():.2f}, median {np.median(ratio_st):.2f}")
print(f"mean-field means: poses up to {np.linalg.norm(est_mf.poses[:, :2] - map_seed.poses[:, :2], axis=1).max():.3f} m "
      f"from the MAP's")
fig, axes = plt.subplots(1, 3, figsize=(16, 5))
three = {"structured VI": est_st, "Gauss-Newton (Laplace)": map_seed, "mean-field VI": est_mf}
plot_uncertainty_comparison(three, ax=axes[0], step=data.n_steps // 2)
plot_uncertainty_comparison(three, ax=axes[1], landmark=3)
plot_std_ratio({"mean-field VI / Laplace": ratio_mf, "structured VI / Laplace": ratio_st}, ax=axes[2],
               title="per-coordinate standard deviation ratio")
plt.show()

# %% [markdown]
# Every mean-field standard deviation is below the Laplace one, typically by a factor of
# about ten. The structured family is narrower than Laplace too, most standard deviations by
# a little over a third (median ratio 0.62): with the seed's wrong model the residuals are
# large, and the expected curvature over $q$'s spread is larger than $J^\top J$ at the single
# MAP point. Its sampled ELBO is about 2 nats above that of the Laplace Gaussian (printed
# above), so it is the better Gaussian by the variational criterion. The mean-field means, on the other
# hand, are within a few centimetres of the MAP: on this narrow posterior the mean field
# gets the centre right and the spread wrong.
#
# ## The matched model
#
# Finally, the fix the seed needed: tell the model the truth about the motion noise.

# %%
matched = se.VariationalSmoother(matched_model, family="structured", progress=False).run(data)
rows = (("seed's model", "structured VI", est_st), ("seed's model", "Gauss-Newton (Laplace)", map_seed),
        ("matched model", "structured VI", matched), ("matched model", "Gauss-Newton (Laplace)", map_matched))
for name, method, est in rows:
    error = np.linalg.norm(est.poses[:, :2] - data.true_poses[:, :2], axis=1)
    spread = np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))
    print(f"{name:14s} {method:22s}: path RMSE {np.sqrt(np.mean(error**2)):.2f} m, "
          f"median error / std {np.median(error / spread):.1f}")
spread = lambda est: np.sqrt(np.trace(est.pose_covs[:, :2, :2], axis1=1, axis2=2))  # noqa: E731
print(f"matched model: structured VI / Laplace position spread, median {np.median(spread(matched) / spread(map_matched)):.2f}")
fig, ax = plt.subplots(figsize=(10.5, 6))
plot_world(data, ax=ax, rays=False, legend=False)
plot_estimate(map_matched, ax=ax, ellipses_every=4, label="Gauss-Newton (Laplace), matched model", color="tab:red",
              start_pose=data.start_pose)
plot_estimate(matched, ax=ax, ellipses_every=4, label="structured VI, matched model", color="tab:blue")
finish_map(ax, "matched model: Laplace and structured VI", legend=False)
ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
plt.tight_layout()
plt.show()

# %% [markdown]
# With the matched model the path error drops by more than half (structured VI, from 2.29 m to 0.89 m) and
# Laplace's reported uncertainty is honest: the median error is about 0.6 of its standard
# deviation, not ten. The structured fit's ellipses are about five times narrower than
# Laplace's, and its median error is about 2.4 of its standard deviations: that is not
# precision, it is overconfidence. It is the variational criterion at work:
# $\mathrm{KL}(q \,\|\, p)$ punishes $q$ for mass where the posterior has little, not the other
# way round, and this posterior is curved (with 0.01 m range and 0.01 rad bearing, a pose
# seeing one landmark may still swing around it on an arc). The best Gaussian by the ELBO sits
# inside the arc, narrow. A higher ELBO means a smaller $\mathrm{KL}(q \,\|\, p)$, not honest
# error bars. Which spread is right is a question for the posterior itself, below.
#
# One more warning before you trust the mean field with it. "The mean field gets the centre
# right" held above because the seed's narrow posterior is nearly Gaussian, and for a
# Gaussian the mean-field mean *is* the posterior mean. The matched posterior is wide
# (0.1 rad of heading noise per step) and far from Gaussian along the chain.

# %%
matched_mf = se.VariationalSmoother(matched_model, family="mean-field", progress=False).run(data)
shift = np.linalg.norm(matched_mf.poses[:, :2] - matched.poses[:, :2], axis=1)
mf_error = np.linalg.norm(matched_mf.poses[:, :2] - data.true_poses[:, :2], axis=1)
print(f"matched model, mean-field VI: path RMSE {np.sqrt(np.mean(mf_error**2)):.2f} m; its path lies up to "
      f"{shift.max():.1f} m from the structured VI one")

# %% [markdown]
# The mean field now sits metres away from the centre. Its ELBO is
# $\mathbb E_q[\log p] + \sum_i \log \sigma_i + \text{const}$, and its best $\sigma_i$ are the
# posterior's *conditional* standard deviations, which depend on where $q$ sits because the
# model is nonlinear. Moving the whole path can buy more entropy than it costs in
# log-probability, and on this posterior it does. The structured family, which keeps the
# correlations, has no such incentive. Read the mean field's centre with care whenever the
# posterior is wide.
#
# ## The reference posterior: Hamiltonian Monte Carlo
#
# Every spread above is an approximation. To know which is right we need draws from the
# posterior itself. *Hamiltonian Monte Carlo* (HMC) gives them: it treats $-\log p(x \mid Z, U)$
# as a landscape, gives the unknowns a random momentum, follows the frictionless motion for a
# while with the gradient (leapfrog steps), and accepts the end point with the probability that
# makes the chain's draws, in the long run, draws from the posterior. It is exact in the limit,
# and it says whether it got there: *split-$\hat R$* compares the spread between chains (and
# between the halves of each chain) with the spread within them, and is 1 when all chains sample
# the same distribution (chains that disagree give more; Vehtari et al., 2021, recommend at most 1.01).
#
# Three choices make it work here (`slamedu.estimators.sampling.HMC`). The whole path and map may
# rotate about pose 0, held only by the first motion factor (sd 0.1 rad): in the world's
# coordinates that is a curved direction (each landmark moves on an arc about pose 0), which HMC,
# whose leapfrog steps are straight, can follow only with small steps. Written relative to pose 0
# it is one straight coordinate, pose 0's heading. The same happens at every step that sees a
# landmark: a range and a bearing known to 0.01 pin the pose to an arc about the landmark, and the
# heading, known only to about 0.1 rad, swings it along that arc, a ridge that bends by many range
# sds. So each such pose is written as the range and bearing at which it sees a landmark (the
# farthest, whose arc bends most) and its heading: the measurement is then two of the coordinates,
# and the ridge is straight. And the chains move in the coordinates where the Laplace
# approximation is a standard normal, so where the posterior is nearly Gaussian they move freely.
#
# A trajectory *diverges* when its leapfrog steps become unstable (the energy error passes 1000
# nats at some step, Stan's test): a sign of curvature the step size cannot follow, and of a
# region the chains may be missing. HMC's verdict is "converged" only with split-$\hat R$ at most
# 1.01 and at least 400 effective draws (bulk and tail) for every coordinate, and no divergent
# trajectory. Its time is printed.

# %%
import warnings

from slamedu.estimators.sampling import HMC
from slamedu.estimators.sampling.hmc import DIVERGENCE_NATS

ranges = data.obs_z[:, 0]
bend = ranges * (1 - np.cos(np.sqrt(matched_model.motion_noise[2, 2]))) / np.sqrt(matched_model.obs_noise[0, 0])
print(f"over one heading sd the arc of a sighting bends by {bend.min():.1f} to {bend.max():.1f} range sds")
with warnings.catch_warnings(record=True) as caught:  # HMC warns when its verdict is "not converged"
    warnings.simplefilter("always")
    reference = HMC(matched_model, n_chains=32, n_draws=2000, n_warmup=300, target_accept=0.98,
                    progress=False, seed=0).run(data, initial=map_matched)
for warning in caught:
    print(f"HMC warns: {warning.message}")
info = reference.info
print(f"HMC: {info.n_chains} chains x {info.n_draws} draws after {info.n_warmup} warm-up, "
      f"{info.n_leapfrog} leapfrog steps each, {info.timings['total_s']:.0f} s")
print(f"its tests: split R-hat at most {info.rhat_threshold:g}, ESS at least {info.min_ess:.0f}, "
      f"no trajectory with an energy error above {DIVERGENCE_NATS:.0f} nats")
print(f"split R-hat at most {info.max_rhat:.3f}; ESS at least {info.min_ess_bulk:.0f} (bulk) and "
      f"{info.min_ess_tail:.0f} (tail); {info.divergences} divergent trajectories of {info.n_chains * info.n_draws}")
print(f"HMC's verdict: {info.stop_reason}")
sightings = np.bincount(data.obs_step, minlength=data.n_steps)
print(f"steps that see no landmark: {np.sum(sightings == 0)}, one: {np.sum(sightings == 1)}, "
      f"two or more: {np.sum(sightings >= 2)} (of {data.n_steps})")
print(f"so each sd below is known to about {100 / np.sqrt(2 * info.min_ess_bulk):.1f} % (one Monte Carlo standard error)")


def sd_groups(est):
    """Marginal standard deviations: pose x and y, headings, landmark x and y."""
    poses = np.sqrt(np.diagonal(est.pose_covs, axis1=1, axis2=2))
    return {"pose xy": poses[:, :2].ravel(), "heading": poses[:, 2],
            "landmarks": np.sqrt(np.diagonal(est.landmark_covs, axis1=1, axis2=2)).ravel()}


exact = sd_groups(reference)
print(f"\nmarginal sd / HMC's, median [min, max]  {'pose xy':>19s} {'heading':>19s} {'landmarks':>19s}")
sd_ratios = {}
for name, est in (("structured VI", matched), ("Gauss-Newton (Laplace)", map_matched), ("mean-field VI", matched_mf)):
    sd_ratios[name] = {group: sd / exact[group] for group, sd in sd_groups(est).items()}
    cells = [f"{np.median(r):.2f} [{r.min():.2f}, {r.max():.2f}]" for r in sd_ratios[name].values()]
    print(f"{name:38s} " + " ".join(f"{c:>19s}" for c in cells))
elbos = {name: est.posterior.sampled_elbo(n_samples=4096, seed=2)[0] for name, est in
         (("structured VI", matched), ("Gauss-Newton (Laplace)", map_matched))}
print("\nmatched model, ELBO (4,096 samples): " + ", ".join(f"{name} {value:.1f}" for name, value in elbos.items())
      + f"; structured VI higher by {elbos['structured VI'] - elbos['Gauss-Newton (Laplace)']:,.0f} nats")

# %% [markdown]
# The chains pass HMC's own test, and its verdict, printed above, is "converged": split-$\hat R$ is
# at most 1.01 for every coordinate, every coordinate has thousands of effective draws, and no
# trajectory diverged. So each spread is known to about a per cent (printed), far closer than the
# gaps between the methods below.

# %%
fig, axes = plt.subplots(1, 2, figsize=(16, 5), gridspec_kw={"width_ratios": [1.2, 1]})
names = list(sd_ratios)
for k, name in enumerate(names):
    for g, group in enumerate(exact):
        r = sd_ratios[name][group]
        axes[0].scatter(np.full(len(r), g + (k - 1) * 0.25), r, s=10, alpha=0.6,
                        color=("tab:red", "tab:green", "tab:purple")[k], label=name if g == 0 else None)
axes[0].axhline(1.0, color="k", linestyle="--", linewidth=1, label="HMC (reference)")
axes[0].set_yscale("log")
axes[0].set_xticks(range(len(exact)), list(exact))
axes[0].set_ylabel("marginal sd / HMC's (log scale)")
axes[0].set_title("matched model: each coordinate's spread against the posterior's")
axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
poses, landmarks = reference.posterior.sample(400, seed=1)
plot_posterior_samples(data, poses, landmarks, ax=axes[1], n_paths=40, title="HMC draws, matched model")
axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
plt.tight_layout()
plt.show()

# %% [markdown]
# Against the posterior itself the Laplace approximation is close: its spreads are a little
# narrower than HMC's, with a median ratio near 0.9 for every kind of coordinate. Structured VI,
# the family with the higher ELBO, is several times too narrow on this world (median ratios
# printed above, the smallest about a tenth), and the mean field is narrower still (median
# ratios of 0.1 or less). So on the matched seed world, whose posterior bends around landmarks
# that most steps see one at a time (printed above), the Laplace approximation is nearly
# calibrated (about a tenth too narrow) and structured VI is not.
#
# By the ELBO the verdict is the other way round: the structured fit is higher by 6,315 nats
# (printed above). $\mathrm{KL}(q \,\|\, p)$ weighs the log ratio by $q$: the Laplace Gaussian
# puts mass where the bent posterior has almost none, and pays for it heavily, while the posterior
# mass the narrow fit leaves out costs it next to nothing. A higher ELBO picked the overconfident
# Gaussian. On the small worlds below, where each step sees several landmarks and the posterior is
# nearly Gaussian, structured VI is calibrated too (tests/estimators/sampling/test_sampling.py
# checks one such world against HMC).
#
# ## Calibration over many worlds
#
# One world is one draw. Over many small simulated worlds (12 steps, 5 landmarks, the
# matched model) we count how often the truth falls within one and two reported standard
# deviations of each coordinate (`se.metrics.coverage`): an honest Gaussian covers about 68 % and 95 %.
#
# A study like this is the same function run on many worlds, and `se.experiments.run_worlds` runs
# it: one world after another here, on every core of the machine with `n_jobs=-1`, or on a dask
# cluster with `client=`, with the same numbers in every case (each world runs on one thread, in
# order of its index).

# %%

FAMILIES = ("structured", "mean-field")


def small_world_coverage(s):
    """Each family's coverage at 1 and 2 sd on small world ``s`` (its circuit and its noise drawn with seed s)."""
    small = se.scenarios.circuit(12, 5, seed=s, motion_std=(0.1, 0.1, 0.03), obs_std=(0.2, 0.05), landmarks_in_view=4)
    small_data = se.simulate(small, seed=s)
    fits = {family: se.VariationalSmoother(small.model(), family=family, progress=False, tolerance=1e-6).run(small_data)
            for family in FAMILIES}
    return {family: se.metrics.coverage(est, small_data, widths=(1.0, 2.0)) for family, est in fits.items()}


n_worlds = 100
per_world = se.experiments.run_worlds(small_world_coverage, range(n_worlds), progress=False)
coverage = {family: np.array([world_coverage[family] for world_coverage in per_world]) for family in FAMILIES}
fig, ax = plt.subplots(figsize=(7, 4.5))
for offset, (family, values) in zip((-0.15, 0.15), coverage.items()):
    values = np.asarray(values)
    ax.bar(np.array([0, 1]) + offset, values.mean(0), width=0.3, label=f"{family} VI",
           yerr=values.std(0, ddof=1) / np.sqrt(n_worlds), capsize=4)
    print(f"{family + ' VI':14s}: 1-sigma coverage {values[:, 0].mean():.0%}, 2-sigma {values[:, 1].mean():.0%}")
for x, nominal in ((0, 0.6827), (1, 0.9545)):
    ax.hlines(nominal, x - 0.35, x + 0.35, colors="k", linestyles="--", label="nominal" if x == 0 else None)
ax.set_xticks([0, 1], ["within 1 sd", "within 2 sd"])
ax.set_ylabel(f"fraction of coordinates ({n_worlds} worlds)")
ax.set_title(f"calibration against the truth: {n_worlds} small worlds, matched model")
ax.legend(loc="upper left")
plt.show()

# %% [markdown]
# The structured family covers the truth about as often as it should (near 68 % and 95 %;
# tests/estimators/variational/test_gaussian_vi.py checks it over 100 worlds with binomial tolerances); the mean
# field covers it far less often, because it shrinks every variance.
#
# Those circuits are the regime where each step sees several landmarks. The matched seed world is
# the other one. Simulate it again with other seeds and count the same way, for structured VI and
# the Laplace approximation, now with the 95 % interval (1.96 sd either side):

# %%
n_seed_worlds = 30


def seed_world_coverage(s):
    """Coverage at 1 and 1.96 sd of structured VI and of the Laplace approximation on the seed world's simulation ``s``."""
    seed_data = se.simulate(world, seed=s)
    fits = {"structured VI": se.VariationalSmoother(matched_model, family="structured", progress=False),
            "Gauss-Newton (Laplace)": se.GaussNewtonSmoother(matched_model, progress=False)}
    return {name: se.metrics.coverage(estimator.run(seed_data), seed_data, widths=(1.0, 1.96))
            for name, estimator in fits.items()}


per_seed_world = se.experiments.run_worlds(seed_world_coverage, range(1, n_seed_worlds + 1), progress=False)
seed_coverage = {name: [world_coverage[name] for world_coverage in per_seed_world]
                 for name in ("structured VI", "Gauss-Newton (Laplace)")}
for name, values in seed_coverage.items():
    values = np.asarray(values)
    print(f"seed worlds, {name:22s}: within 1 sd {values[:, 0].mean():.0%}, within 1.96 sd {values[:, 1].mean():.0%} "
          f"({n_seed_worlds} simulations)")

# %% [markdown]
# What HMC showed on one simulation holds over all of them: where the posterior bends, the Laplace
# approximation's intervals cover the truth about as often as they should, and structured VI's
# 95 % intervals less than half the time. Which Gaussian is calibrated depends on the regime.
#
# ## Summary
#
# - The seed's model assumes motion noise ten times smaller than the simulation's; its
#   estimate is worse and about ten times overconfident. Matching the model fixes both.
# - The ELBO is the expected log joint (motion, observations, prior) plus the entropy of $q$;
#   it is a lower bound on the evidence in nats, so fits on the same model can be compared by it,
#   as approximations in $\mathrm{KL}(q \,\|\, p)$: not as error bars.
# - The posterior is badly conditioned along the chain of poses. First-order ADVI crawls: on
#   its own model the seed ended about 270 nats short after 200,000 steps, and Adam from dead
#   reckoning stops hundreds of nats short; from the MAP it reaches the optimum. Second-order
#   updates of the same mean-field family converge in about ten iterations.
# - Angles must be compared modulo $2\pi$: wrap every angle residual.
# - The mean field shrinks the variances (here by about ten times). Exactly sparse Gaussian
#   VI keeps the correlations with the factor graph's sparsity and is the ELBO's best
#   Gaussian, better than Laplace by that criterion and calibrated on small worlds, but
#   narrow on a curved posterior: against HMC's reference posterior on the matched seed world
#   it is several times too narrow although its ELBO is thousands of nats higher, and the Laplace
#   approximation is nearly calibrated there. Which one to trust depends on the regime: structured
#   VI where the posterior is nearly Gaussian (several landmarks per step), Laplace where it bends
#   (one landmark per step, as on the 30 simulations of the seed world); a reference posterior (HMC, which
#   checks its own convergence) tells which.
#   On a wide, non-Gaussian posterior (the matched model) the mean field's centre moves too.
#
# ## Exercises
#
# Each exercise has a checker: run it after writing your function and it tells
# you what is right and what is wrong.
#
# **1. The entropy of a diagonal Gaussian.** Write `diagonal_entropy(log_std)` returning
# $H[q]$ in nats for $q = \prod_i N(\mu_i, \sigma_i^2)$, $\sigma_i = e^{\text{log\_std}_i}$.

# %%
from slamedu.exercises import lesson05


def diagonal_entropy(log_std):
    raise NotImplementedError  # your code here


lesson05.check_diagonal_entropy(diagonal_entropy)

# %% [markdown]
# **2. The reparameterised sample.** Write `reparameterised_sample(mean, log_std, eps)`
# returning $x = \mu + \sigma \odot \varepsilon$ for one $\varepsilon$ (shape $(n,)$) or a batch ($(S, n)$).

# %%
def reparameterised_sample(mean, log_std, eps):
    raise NotImplementedError  # your code here


lesson05.check_reparameterised_sample(reparameterised_sample)

# %% [markdown]
# **3. The mean-field variance.** For a 2-D Gaussian with precision matrix $\Lambda$, write
# `mean_field_variance(precision)` returning the two variances of the mean-field optimum.
# Compare them with the true marginal variances for $\Lambda = \begin{pmatrix} 101 & -99 \\ -99 & 101 \end{pmatrix}$.

# %%
def mean_field_variance(precision):
    raise NotImplementedError  # your code here


lesson05.check_mean_field_variance(mean_field_variance)
