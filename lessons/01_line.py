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
# # Lesson 1 — Filtering and smoothing on a line
#
# Before a car drives among landmarks, a cart rolls along a rail. It is measured now and then
# by a noisy position fix, and for a while not at all. Where was it? Two questions hide in
# that one: where is it *now*, given what we have seen so far (**filtering**), and where was it
# *then*, given everything we saw, before and after (**smoothing**). The rest of the course
# asks both questions of a car and a map, where the maths bends; here everything is linear
# and Gaussian, so both answers are exact, short, and can be checked against each other.
#
# **What you will learn**
#
# - the Bayes filter: predict with the motion model, update with the measurement;
# - why the product of two Gaussians is a Gaussian, and how that gives the Kalman filter;
# - the Rauch-Tung-Striebel (RTS) smoother, and why its uncertainty is never larger than the filter's;
# - the same smoother as *one* least-squares problem over the whole run, its factor graph,
#   and its sparse information matrix;
# - that filterpy, the lesson's few lines and the package's estimators give the same numbers;
# - what an honest uncertainty looks like ([NEES](../docs/glossary.md#nees) inside its band) and what each method costs.

# %%
import inspect
import time

import matplotlib.pyplot as plt
import numpy as np
from filterpy.kalman import KalmanFilter, rts_smoother
from scipy import stats
from threadpoolctl import threadpool_limits

import slamedu as se
from slamedu.plotting import chain_graph, finish_map, plot_factor_graph
from slamedu.textbook import kalman

plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## One step of Bayes' rule, on a grid
#
# Our belief about the cart's position $x$ is a probability density. Two things change it.
#
# **Predict.** The cart moves by $u$, give or take a random slip $w \sim N(0, q)$. The new belief
# is the old one pushed forward and blurred:
# $\;\overline{bel}(x) = \int p(x \mid x', u)\, bel(x')\, dx'$.
#
# **Update.** A measurement $z$ arrives, with noise $v \sim N(0, r)$. Bayes' rule multiplies the
# belief by the likelihood of $z$ and renormalises:
# $\;bel(x) \propto p(z \mid x)\, \overline{bel}(x)$.
#
# That is the whole Bayes filter: predict, update, repeat. On a grid of positions we can do both
# steps by brute force, with no formula at all.

# %%
grid = np.linspace(-6.0, 16.0, 1101)
dx = grid[1] - grid[0]
gauss = lambda x, mean, var: np.exp(-0.5 * (x - mean) ** 2 / var) / np.sqrt(2 * np.pi * var)  # noqa: E731

prior = gauss(grid, 2.0, 1.5**2)            # where we think the cart is
u, q, z, r = 3.0, 1.0, 6.2, 0.8**2          # it moves by u (slip variance q), then a fix z (variance r)
motion = gauss(grid[:, None], grid[None, :] + u, q)   # p(x | x', u): row x, column x'
predicted = motion @ prior * dx                        # the integral over x', as a sum on the grid
likelihood = gauss(z, grid, r)                         # p(z | x) for every x on the grid
posterior = likelihood * predicted
posterior /= posterior.sum() * dx                      # Bayes' rule: multiply, then renormalise


def moments(density):
    """Mean and variance of a density on the grid."""
    mean = np.sum(grid * density) * dx
    return mean, np.sum((grid - mean) ** 2 * density) * dx


m_pred, P_pred = moments(predicted)
m_post, P_post = moments(posterior)
print(f"predicted on the grid: mean {m_pred:.4f}, variance {P_pred:.4f}   (formula: {2.0 + u:.4f}, {1.5**2 + q:.4f})")
print(f"posterior on the grid: mean {m_post:.4f}, variance {P_post:.4f}")

fig, ax = plt.subplots(figsize=(8, 3.6))
ax.plot(grid, prior, color="0.5", label="belief before: N(2, 1.5²)")
ax.plot(grid, predicted, color="tab:blue", label=f"predicted: moved by u = {u:g}, slip q = {q:g}")
ax.plot(grid, likelihood / (likelihood.sum() * dx), "--", color="tab:red", label=f"likelihood of the fix z = {z:g}")
ax.plot(grid, posterior, color="tab:purple", lw=2, label="updated belief: their product")
ax.set(xlabel="position x [m]", ylabel="density [1/m]", xlim=(-3, 12), title="one predict and one update, on a grid")
ax.legend(loc="upper left", fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# Notice three things. The prediction is wider than the belief it came from: moving without
# looking loses information. The updated belief is narrower than both the prediction and the
# likelihood: two independent pieces of evidence together say more than either. And every curve
# is a bell: nothing we did made a skewed or two-humped density.
#
# ## Gaussian times Gaussian: the Kalman update
#
# That last observation is the whole trick. Take logarithms of the prior $N(x; m, P)$ and the
# likelihood $N(z; x, r)$; both are quadratics in $x$, and so is their sum:
#
# $$
# -2\log\big(\overline{bel}(x)\,p(z\mid x)\big) = \frac{(x-m)^2}{P} + \frac{(z-x)^2}{r} + \text{const}
# = \frac{(x-m')^2}{P'} + \text{const},
# $$
#
# completing the square with
#
# $$
# \frac{1}{P'} = \frac1P + \frac1r, \qquad m' = m + K(z - m), \qquad K = \frac{P}{P + r}, \qquad P' = (1-K)P .
# $$
#
# The precisions (inverse variances) add: that is why the update always sharpens. The new mean
# moves from the prediction towards the measurement by the **Kalman gain** $K$, the prior's share
# of the total variance: a vague prior ($P \gg r$) trusts the measurement, a vague measurement
# ($r \gg P$) changes little. The formula gives exactly what the grid computed:

# %%
K = P_pred / (P_pred + r)
print(f"Kalman update: mean {m_pred + K * (z - m_pred):.4f}, variance {(1 - K) * P_pred:.4f}, gain K = {K:.3f}")
print(f"grid posterior: mean {m_post:.4f}, variance {P_post:.4f}")

# %% [markdown]
# With a state of several numbers $x$, a measurement $z = Hx + v$, $v \sim N(0, R)$, and motion
# $x_t = F x_{t-1} + w_t$, $w_t \sim N(0, Q)$, the same algebra in matrices gives the Kalman
# filter. These are the few lines of `slamedu.textbook.kalman` that the rest of this lesson runs:

# %%
print(inspect.getsource(kalman.predict))
print(inspect.getsource(kalman.update))

# %% [markdown]
# ## A cart on a rail
#
# The cart's state is its position and velocity, $x = (p, \dot p)$. Each second it keeps its
# velocity, give or take a random acceleration of 0.2 m/s² standard deviation, and a position
# fix with 1 m standard deviation arrives every second, except for fifteen seconds in the middle
# when the receiver has no signal (a tunnel). We never measure the velocity.

# %%
F, Q, H, R = kalman.constant_velocity(dt=1.0, acceleration_sd=0.2, position_sd=1.0)
m0, P0 = np.array([0.0, 1.0]), np.diag([1.0, 0.25])   # what we know at the start
T, tunnel = 60, slice(25, 40)


def drive(rng, F, Q, H, R):
    """One run of the cart: ``(true states (T, 2), position fixes (T, 1), NaN in the tunnel)``."""
    x, truth, fixes = m0 + rng.multivariate_normal(np.zeros(2), P0), [], []
    for _ in range(T):
        x = F @ x + rng.multivariate_normal(np.zeros(2), Q)
        truth.append(x)
        fixes.append(H @ x + rng.multivariate_normal(np.zeros(1), R))
    fixes = np.array(fixes)
    fixes[tunnel] = np.nan
    return np.array(truth), fixes


truth, zs = drive(np.random.default_rng(1), F, Q, H, R)
means, covs, m_pred, P_pred = kalman.kalman_filter(zs, F, Q, H, R, m0, P0)
steps = np.arange(1, T + 1)
sd = np.sqrt(covs[:, 0, 0])
measured = ~np.isnan(zs[:, 0])
fix_rmse = np.sqrt(np.mean((zs[measured, 0] - truth[measured, 0]) ** 2))
rms = lambda estimate, where: np.sqrt(np.mean((estimate[where, 0] - truth[where, 0]) ** 2))  # noqa: E731
print(f"position error (RMS) where there are fixes: the fixes alone {fix_rmse:.2f} m, the filter {rms(means, measured):.2f} m")
print(f"position error (RMS) in the tunnel: the filter {rms(means, ~measured):.2f} m")
print(f"filter's position sd: {sd[tunnel.start - 1]:.2f} m entering the tunnel, {sd[tunnel.stop - 1]:.2f} m at its end, "
      f"{sd[-1]:.2f} m at the last step")
print(f"velocity sd: {np.sqrt(P0[1, 1]):.2f} m/s at the start, {np.sqrt(covs[-1, 1, 1]):.2f} m/s at the end, "
      "though the velocity is never measured")

fig, ax = plt.subplots(figsize=(9, 3.8))
ax.axvspan(tunnel.start + 0.5, tunnel.stop + 0.5, color="0.92", label="tunnel: no fixes")
ax.plot(steps, truth[:, 0] - steps, color="0.15", lw=1.5, label="true position")
ax.plot(steps[measured], zs[measured, 0] - steps[measured], "x", color="tab:red", ms=5, label="position fixes")
ax.plot(steps, means[:, 0] - steps, color="tab:blue", label="Kalman filter")
ax.fill_between(steps, means[:, 0] - steps - 2 * sd, means[:, 0] - steps + 2 * sd, color="tab:blue", alpha=0.2,
                label="filter ± 2 sd")
ax.set(xlabel="time step t [s]", ylabel="position − t  [m]",
       title="the filter through a tunnel (position shown relative to 1 m/s)")
ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# In the open the filter is closer to the truth than the fixes it reads: it averages each new
# fix with what the motion model predicted from the old ones. In the tunnel it has only the
# prediction, and its uncertainty band widens step after step; at the first fix after the
# tunnel it snaps back. The velocity, never measured, is estimated anyway: the prediction ties
# position to velocity ($p_t = p_{t-1} + \dot p\, \Delta t$), so the filter's covariance
# *correlates* them, and each position fix corrects the velocity through that correlation. The
# same mechanism, correlation through the motion model, lets EKF-SLAM correct landmarks it
# does not see (lesson 3).
#
# ## Looking back: the RTS smoother
#
# The filter's estimate at step $t$ uses the fixes up to $t$: in the tunnel it knows where the
# cart entered, but not where it came out. A **smoother** answers the other question,
# $p(x_t \mid z_{1:T})$, with every fix. The Rauch-Tung-Striebel smoother runs the filter
# forward, then walks back from the last step, correcting each filtered estimate by what the
# step after it learned:
#
# $$
# G_t = P_t F^\top (P^-_{t+1})^{-1}, \qquad m^s_t = m_t + G_t\,(m^s_{t+1} - m^-_{t+1}), \qquad
# P^s_t = P_t + G_t\,(P^s_{t+1} - P^-_{t+1})\,G_t^\top,
# $$
#
# where $m^-_{t+1}, P^-_{t+1}$ are the filter's prediction for step $t+1$.

# %%
print(inspect.getsource(kalman.rts_smoother))
smoothed, smoothed_covs = kalman.rts_smoother(means, covs, m_pred, P_pred, F)
sd_s = np.sqrt(smoothed_covs[:, 0, 0])
middle = (tunnel.start + tunnel.stop) // 2 - 1
print(f"position error (RMS) in the tunnel: filter {rms(means, ~measured):.2f} m, smoother {rms(smoothed, ~measured):.2f} m")
print(f"position error (RMS) where there are fixes: filter {rms(means, measured):.2f} m, "
      f"smoother {rms(smoothed, measured):.2f} m")
print(f"in the middle of the tunnel (step {middle + 1}): filter sd {sd[middle]:.2f} m, smoother sd {sd_s[middle]:.2f} m")
print(f"smoother sd / filter sd: at most {np.max(sd_s / sd):.4f} over all steps, {sd_s[-1] / sd[-1]:.4f} at the last step")

fig, ax = plt.subplots(figsize=(9, 3.6))
ax.axvspan(tunnel.start + 0.5, tunnel.stop + 0.5, color="0.92", label="tunnel: no fixes")
ax.plot(steps, sd, color="tab:blue", label="filter: uses the fixes up to t")
ax.plot(steps, sd_s, color="tab:green", lw=2, label="smoother: uses every fix")
ax.set(xlabel="time step t [s]", ylabel="position sd [m]", title="how sure each estimate is of the position")
ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# The smoother's band is never wider than the filter's: it conditions on more data, and for
# Gaussians more data never increases the variance. In the tunnel the filter's uncertainty grows
# until the exit; the smoother's bulges in the middle and shrinks at both ends, because the
# fixes before *and* after pin the ends. At the last step the two coincide exactly: there is no
# "after" to learn from. Smoothing wins most where the filter had least to go on.
#
# ## The same smoother as one least-squares problem
#
# There is a second way to get the smoothed answer, and it is the one the rest of the course
# builds on. Write down *every* unknown at once, $x_1, \dots, x_T$, and the negative log of the
# whole posterior. Each factor of the posterior gives one squared term:
#
# $$
# -\log p(x_{1:T} \mid z_{1:T}) = \tfrac12 \lVert x_1 - F m_0 \rVert^2_{F P_0 F^\top + Q}
# + \tfrac12 \sum_{t=2}^{T} \lVert x_t - F x_{t-1} \rVert^2_{Q}
# + \tfrac12 \sum_{t\ \text{measured}} \lVert z_t - H x_t \rVert^2_{R} + \text{const},
# $$
#
# with $\lVert e \rVert^2_\Sigma = e^\top \Sigma^{-1} e$. Scaling each error $e$ by
# $\Sigma^{-1/2}$ gives a **whitened residual**, in units of its own standard deviation; the
# posterior's negative log is then half the sum of squared whitened residuals
# $\tfrac12 \lVert r(x) \rVert^2$, a **least-squares** problem. Here every residual is linear in
# $x$, $r(x) = J x - b$, so the minimum solves the **normal equations**
#
# $$
# \Lambda\, \hat x = J^\top b, \qquad \Lambda = J^\top J ,
# $$
#
# where $J$ is the Jacobian of the whitened residuals and $\Lambda$ the **information matrix** of
# the whole run (the inverse of its covariance). The **[factor graph](../docs/glossary.md#factor-graph)** draws the problem: a circle
# for each unknown, a square for each factor, a line from a factor to each unknown it involves.

# %%
fig, ax = plt.subplots(figsize=(10, 2.2))
plot_factor_graph(*chain_graph(8, measured[:8] | True), ax=ax,
                  title="the first eight steps: a prior, a motion factor between neighbours, a fix on each step")
plt.show()

# %% [markdown]
# A factor touches at most two neighbouring unknowns, so $\Lambda = J^\top J$ has non-zeros only
# in the diagonal blocks and in the blocks next to them: it is **block-tridiagonal**.

# %%
Lam = kalman.information_matrix(zs, F, Q, H, R, P0)
fig, ax = plt.subplots(figsize=(4.2, 4.2))
ax.spy(Lam[:24, :24].toarray(), markersize=4, color="tab:blue")
ax.set(title="Λ = JᵀJ, first twelve steps (2 unknowns each)", xlabel="column (unknown)", ylabel="row (unknown)")
plt.show()
print(f"Λ is {Lam.shape[0]} × {Lam.shape[1]} with {Lam.nnz} non-zeros ({100 * Lam.nnz / Lam.shape[0] ** 2:.1f} %)")

print(inspect.getsource(kalman.least_squares_smoother))
ls_means, ls_covs = kalman.least_squares_smoother(zs, F, Q, H, R, m0, P0)
print(f"least squares vs RTS: largest difference {np.abs(ls_means - smoothed).max():.1e} in the means, "
      f"{np.abs(ls_covs - smoothed_covs).max():.1e} in the covariances")

# %% [markdown]
# One solve over the whole chain gives the RTS answer, to rounding: the smoothed covariances are
# the diagonal blocks of $\Lambda^{-1}$. Because $\Lambda$ is banded, a sparse Cholesky factorises
# it in time proportional to $T$, as the RTS pass runs. When the factors are *not* linear, as
# with a range-bearing sensor, the least-squares problem is solved by repeating this linear solve
# at the current guess: that is Gauss-Newton, derived in lesson 2, and the smoothers of lessons
# 5 to 9 are that idea on a car and its map.
#
# ## filterpy gives the same numbers
#
# [filterpy](https://filterpy.readthedocs.io) is the library of Labbe's *Kalman and Bayesian
# Filters in Python*. Its `KalmanFilter.batch_filter` runs the filter over a list of
# measurements (`None` where there is none) and `rts_smoother` the backward pass:

# %%
kf = KalmanFilter(dim_x=2, dim_z=1)
kf.x, kf.P, kf.F, kf.H, kf.Q, kf.R = m0.copy(), P0.copy(), F, H, Q, R
fp_means, fp_covs, _, _ = kf.batch_filter([None if np.isnan(z).any() else z for z in zs])
fp_smoothed, fp_smoothed_covs, _, _ = rts_smoother(fp_means, fp_covs, [F] * T, [Q] * T)
print(f"filterpy vs the lesson's filter:   largest difference {np.abs(fp_means - means).max():.1e} (means), "
      f"{np.abs(fp_covs - covs).max():.1e} (covariances)")
print(f"filterpy vs the lesson's smoother: largest difference {np.abs(fp_smoothed - smoothed).max():.1e} (means), "
      f"{np.abs(fp_smoothed_covs - smoothed_covs).max():.1e} (covariances)")

# %% [markdown]
# ## Honest uncertainty: the NEES
#
# A filter reports a covariance $P_t$ along with its estimate. Is it honest? If the error
# $e_t = \hat x_t - x_t$ really is $N(0, P_t)$, the **normalised estimation error squared**
# $\epsilon_t = e_t^\top P_t^{-1} e_t$ follows a chi-square distribution with as many degrees
# of freedom as the state has numbers (here 2), whose mean is 2. Averaged over $N$ independent
# runs, $\bar\epsilon_t$ lies, 95 % of the time, in a band around 2 that narrows as $N$ grows.
# We drive the cart 500 times, at the noise levels above and at a hundred times their
# variances, and count the steps at which each method's average is inside the band.

# %%
def nees_study(F, Q, H, R, n_runs=500, seed=11):
    """Average NEES per step of the filter and of the smoother over ``n_runs`` runs of the cart."""
    rng = np.random.default_rng(seed)
    filtered, smoothed_n = np.zeros(T), np.zeros(T)
    for _ in range(n_runs):
        x, z = drive(rng, F, Q, H, R)
        m, P, mp, Pp = kalman.kalman_filter(z, F, Q, H, R, m0, P0)
        ms, Ps = kalman.rts_smoother(m, P, mp, Pp, F)
        nees = lambda est, cov: np.einsum("ti,tij,tj->t", est - x, np.linalg.inv(cov), est - x)  # noqa: E731
        filtered += nees(m, P) / n_runs
        smoothed_n += nees(ms, Ps) / n_runs
    return filtered, smoothed_n


n_runs = 500
band = stats.chi2.ppf([0.025, 0.975], 2 * n_runs) / n_runs
studies = {"noise as above": nees_study(F, Q, H, R, n_runs),
           "every variance × 100": nees_study(*kalman.constant_velocity(1.0, 2.0, 10.0), n_runs)}
print(f"95 % band of the average over {n_runs} runs: [{band[0]:.2f}, {band[1]:.2f}]")
for name, (f_nees, s_nees) in studies.items():
    inside = lambda v: np.mean((v >= band[0]) & (v <= band[1]))  # noqa: E731
    print(f"{name:22s}  filter: {inside(f_nees):.0%} of steps inside, mean {f_nees.mean():.2f}   "
          f"smoother: {inside(s_nees):.0%} inside, mean {s_nees.mean():.2f}")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharey=True)
for ax, (name, (f_nees, s_nees)) in zip(axes, studies.items()):
    ax.axhspan(*band, color="0.9", label="95 % band")
    ax.plot(steps, f_nees, color="tab:blue", label="filter")
    ax.plot(steps, s_nees, color="tab:green", label="smoother")
    ax.set(xlabel="time step t [s]", title=name)
axes[0].set_ylabel(f"average NEES over {n_runs} runs")
axes[1].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# Both the filter and the smoother sit inside the band at about 95 % of the steps, as a 95 %
# band should, and their average NEES is 2, the number of degrees of freedom, at either noise
# level: with a linear model and the true noise, the Kalman filter's covariance *is* the
# distribution of its error, however large the noise. This is the yardstick for the rest of the
# course. A range-bearing sensor is not linear, and lessons 3 and 6 show EKF-SLAM leaving this band.
#
# ## What each method costs
#
# The filter and the RTS pass do a fixed amount of work per step. The least-squares smoother
# factorises a banded matrix, also in time proportional to $T$. Treating $\Lambda$ as a dense
# matrix would cost $O(T^3)$. We time each on longer and longer runs.

# %%
def best_time(function, repeat=3):
    best = np.inf
    for _ in range(repeat):
        tick = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - tick)
    return best


lengths = {"linear": np.array([1000, 2000, 4000, 8000]), "dense": np.array([250, 500, 1000, 2000])}
rng = np.random.default_rng(5)
timings = {"Kalman filter": [], "RTS smoother": [], "least squares, sparse": [], "least squares, dense": []}
blas_one_thread = threadpool_limits(limits=1)  # the algorithm's cost, not how many cores the BLAS brings in
for n in lengths["linear"]:
    z = rng.normal(size=(n, 1)).cumsum(axis=0)
    run = kalman.kalman_filter(z, F, Q, H, R, m0, P0)
    timings["Kalman filter"].append(best_time(lambda: kalman.kalman_filter(z, F, Q, H, R, m0, P0)))
    timings["RTS smoother"].append(best_time(lambda: kalman.rts_smoother(*run, F)))
    timings["least squares, sparse"].append(
        best_time(lambda: kalman.least_squares_smoother(z, F, Q, H, R, m0, P0, covariances=False)))
for n in lengths["dense"]:
    z = rng.normal(size=(n, 1)).cumsum(axis=0)
    dense = kalman.information_matrix(z, F, Q, H, R, P0).toarray()   # the same Λ, every zero stored
    rhs = rng.normal(size=len(dense))
    timings["least squares, dense"].append(best_time(lambda: np.linalg.solve(dense, rhs)))
blas_one_thread.restore_original_limits()
slopes = {}
for name, times in timings.items():
    T_values = lengths["dense" if "dense" in name else "linear"]
    slopes[name] = np.polyfit(np.log(T_values), np.log(times), 1)[0]
    print(f"{name:22s} T = {T_values.tolist()}: " + "  ".join(f"{t:.4f} s" for t in times)
          + f"   time ~ T^{slopes[name]:.2f}")
# a million steps, scaled from the longest run by the theory's exponent (1 for the chain, 3 dense)
million = {name: times[-1] * (1e6 / lengths["dense" if "dense" in name else "linear"][-1])
           ** (3 if "dense" in name else 1) for name, times in timings.items()}
print("at a million steps: " + ",  ".join(f"{name} about {t / 86400:.3g} days" if t > 86400 else
                                          f"{name} about {t:.0f} s" for name, t in million.items()))

# %% [markdown]
# Read the exponents the cell printed (timings vary from machine to machine; the exponents much
# less, and the cell keeps the linear algebra on one thread so that a machine's cores do not hide
# the dense solve's growth). The filter, the RTS pass and the sparse least-squares solve grow about linearly in $T$,
# exponents near 1; the dense solve's exponent is near 3: twice the steps, eight times the time.
# Scaled to a million steps, the last line printed, the dense solve would take years where
# the others take about a minute or less. A smoother is not necessarily slow: the structure of $\Lambda$, one factor tying two neighbours,
# is what makes it fast, and lesson 7 measures the same on SLAM.
#
# ## From the rail to the plane: the package on a linear world
#
# `se.scenarios.linear()` is the same idea in two dimensions, with landmarks: a car translates
# by its controls, $s_t = s_{t-1} + (u_x, u_y, 0) + w_t$, and measures each landmark's *offset*
# $z = m - (x, y) + v$ while it is a few metres ahead. Every factor is linear, the posterior is
# exactly Gaussian, and the package's estimators are the algorithms above: EKF-SLAM is the
# Kalman filter on the stacked state (pose and landmarks), and one step of the Gauss-Newton
# smoother solves the least-squares problem exactly. (`tests/textbook/test_textbook_kalman.py` checks
# both against filterpy on the same world, to 1e-6 and 1e-8.)

# %%
world = se.scenarios.linear()
data = se.simulate(world, seed=0)
model = world.model()
ekf = se.EKFSLAM(model, progress=False).run(data)
smoother = se.GaussNewtonSmoother(model, strategy="none", progress=False).run(data)
print(data)
for est in (ekf, smoother):
    summary = se.metrics.summary(est, data)
    print(f"{est.method:24s} ({est.kind}): pose RMSE {summary['pose_rmse']:.3f} m, map RMSE {summary['landmark_rmse']:.3f} m")
print(f"Gauss-Newton: {smoother.info['iterations']} iteration, converged: {smoother.info['converged']}")
ratio = np.sqrt(smoother.pose_covs[:, 0, 0] / ekf.pose_covs[:, 0, 0])
print(f"smoother sd / filter sd of x: at most {ratio.max():.4f} over the {data.n_steps} steps, "
      f"{ratio[-1]:.4f} at the last")

fig, ax = plt.subplots(figsize=(10, 3.4))
ax.plot(*np.vstack([data.start_pose, data.true_poses])[:, :2].T, color="0.15", lw=1.5, label="true path")
ax.plot(*ekf.poses[:, :2].T, color=se.plotting.method_color("ekf"), label=f"{ekf.method} (filter)")
ax.plot(*smoother.poses[:, :2].T, color=se.plotting.method_color("gauss-newton"), lw=2,
        label=f"{smoother.method} (smoother)")
ax.plot(*data.true_landmarks.T, "*", color="0.15", ms=12, label="true landmarks")
ax.plot(*ekf.landmarks.T, "D", color=se.plotting.method_color("ekf"), ms=5, label="EKF-SLAM's map")
ax.plot(*smoother.landmarks.T, "D", color=se.plotting.method_color("gauss-newton"), ms=5, mfc="none",
        label="Gauss-Newton's map")
finish_map(ax, "the linear world: a straight road, landmarks beside it", legend=False)
ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small", frameon=False)
plt.show()

# %% [markdown]
# One iteration, and the optimality test passed: on a linear problem the first Gauss-Newton step
# lands on the minimum. As on the rail, the smoother's uncertainty is never larger than the
# filter's, and at the last step the two agree to the fourth digit (not exactly: EKF-SLAM places
# each landmark from its first sighting alone, where the smoother also counts the landmark prior,
# 100 m sd; the difference is of order (measurement sd / 100 m)², a ten-thousandth). From lesson 2 on, the sensor measures range and bearing,
# the factors bend, and each of these exact statements becomes a question the course answers
# with numbers.
#
# ## Summary
#
# - The Bayes filter alternates a prediction (the belief moves and widens) and an update (it is
#   multiplied by the likelihood and sharpens).
# - For linear models and Gaussian noise the belief stays Gaussian; the update is the product of
#   two Gaussians, whose precisions add: that is the Kalman filter.
# - The RTS smoother walks back through the filter's estimates; its variance is never above the
#   filter's, and equal at the last step. It wins most where the filter saw least (the tunnel).
# - The same smoother is one least-squares solve over the whole run: half the sum of squared
#   whitened residuals, its factor graph a chain, its information matrix $J^\top J$
#   block-tridiagonal, so it costs $O(T)$, like the filter.
# - filterpy, these few lines and the package's estimators on a linear world give one answer;
#   and on a linear model with the true noise, the NEES sits in its band at any noise level.
#
# ## Exercises
#
# Each exercise has a checker: run the cell below your function and it says what is right and
# what is wrong. `se.exercises.solution(1, "update_1d")` (and the other names) shows
# a worked solution when you are stuck.
#
# **1. The Kalman update in one dimension.** Write `update_1d(m, P, z, r)` returning the new
# `(mean, variance)` of the prior $N(m, P)$ after a measurement $z$ with variance $r$.

# %%
def update_1d(m, P, z, r):
    raise NotImplementedError


from slamedu.exercises import lesson01  # noqa: E402

lesson01.check_update_1d(update_1d)

# %% [markdown]
# **2. The prediction.** Write `predict(m, P, F, Q)` for the cart: the mean and covariance after
# one step of $x_t = F x_{t-1} + w_t$.

# %%
def predict(m, P, F, Q):
    raise NotImplementedError


lesson01.check_predict(predict)

# %% [markdown]
# **3. The whole filter.** Write `kalman_filter(zs, F, Q, H, R, m0, P0)` returning the filtered
# means `(T, 2)` and covariances `(T, 2, 2)`; a row of `zs` that is NaN has no measurement. The
# checker runs it through a gap and names the first step that differs.

# %%
def kalman_filter(zs, F, Q, H, R, m0, P0):
    raise NotImplementedError


lesson01.check_kalman_filter(kalman_filter)

# %% [markdown]
# **4. The RTS smoother.** Write `rts_smoother(means, covs, m_pred, P_pred, F)` returning the
# smoothed means and covariances, given the filter's estimates and its predictions.

# %%
def rts_smoother(means, covs, m_pred, P_pred, F):
    raise NotImplementedError


lesson01.check_rts_smoother(rts_smoother)
