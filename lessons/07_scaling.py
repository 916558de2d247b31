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
# # Lesson 7 — Scaling
#
# An estimator that is right but too slow is no use on a robot. This lesson
# measures how the cost of each estimator grows with the length of the run
# $T$ and the size of the map $M$, puts the theory beside the measurements,
# and shows where each one breaks.
#
# **What you will learn**
#
# - the cost of each estimator in $T$ and $M$, from the algorithm, and how to measure it
#   (a log-log plot, and the slope of its line);
# - why EKF-SLAM is quadratic in the map, per step, and what that means for memory;
# - what FastSLAM pays per particle and per landmark;
# - why the smoothers are linear in $T$: the sparsity of the information matrix;
# - where each estimator breaks, shown, not only said.

# %%
import os
import tracemalloc

import matplotlib.pyplot as plt
import numpy as np

import slamedu as se
from slamedu.experiments.bench import SweepSizes, ekf_update_entries, ekf_update_time, fit_slope, fit_slopes, sweep
from slamedu.plotting import method_label, plot_scaling


plt.rcParams["figure.dpi"] = 100

# %% [markdown]
# ## The theory
#
# Write $k$ for the number of landmarks seen per step (the sweep below
# prints it for its worlds), $K = kT$ for the number of observations, $N$ for the number
# of particles and $n = 3T + 2M$ for the number of unknowns of a smoother.
#
# | estimator | cost | memory |
# | --- | --- | --- |
# | EKF-SLAM | $O(M)$ to predict, $O(M^2)$ per observation: $O(k M^2)$ per step | $O(M^2)$: the joint covariance |
# | FastSLAM | $O(N k)$ per step for the updates, $O(N M)$ per resampling (copying the maps) | $O(N M)$ |
# | Gauss-Newton | per iteration a sparse factorisation of $J^\top J$: about $O(T + K)$ on a chain with local loops | $O(T + K)$ |
# | variational, mean-field | per iteration $O(S (T + K))$ for $S$ samples of the [ELBO](../docs/glossary.md#elbo) | $O(S\, n)$ |
# | variational, structured | per iteration one sparse factorisation, as Gauss-Newton, plus sampling | $O(T + K)$ |
#
# A cost $c = a\, n^b$ is a straight line of slope $b$ on a log-log plot,
# $\log c = \log a + b \log n$. Fitting that line to measured times gives the
# exponent. Small sizes are dominated by fixed costs (Python overhead per
# step, per call), which flatten the line: the slope approaches the theory
# only as the sizes grow.
#
# ## Measured: every estimator against T and against M
#
# `se.bench.sweep` runs each estimator on circuit worlds of growing length
# (map fixed) and growing map (length fixed), and records run time and peak memory. (`slamedu bench` runs the same
# sweep from the shell and writes a CSV.)

# %%
sizes = SweepSizes(steps=(250, 500, 1000, 2000), landmarks=(50, 100, 200, 400), fixed_steps=200, fixed_landmarks=50)
# the two camps of lesson 6 (lesson 9 measures the estimators between them, against the lag)
METHODS = ["ekf", "fastslam", "vi-mean-field", "vi-structured", "gauss-newton"]
rows = sweep(METHODS, sizes, se.estimators.Options(n_particles=100, progress=False), progress=False)
for row in rows:  # the smoothers' cost per iteration, the quantity the theory table gives
    row["time_per_iteration_s"] = row["time_s"] / row["iterations"] if row["iterations"] else row["time_s"]
slopes = fit_slopes(rows, "time_s")
per_iteration = fit_slopes(rows, "time_per_iteration_s")
print(f"{'method':24s} {'time ~ T^b':>11s} {'time ~ M^b':>11s}   {'per iteration ~ T^b':>20s}  iterations")
for method in dict.fromkeys(r["method"] for r in rows):
    iterations = [r["iterations"] for r in rows if r["method"] == method and r["sweep"] == "T"]
    smoother = method in se.estimators.names("smoother")
    print(f"{method_label(method):24s} {slopes[(method, 'T')]:11.2f} {slopes[(method, 'M')]:11.2f}   "
          f"{per_iteration[(method, 'T')] if smoother else float('nan'):20.2f}  {iterations if smoother else ''}")
in_view = {axis: [r["n_obs"] / r["n_steps"] for r in rows if r["method"] == "ekf" and r["sweep"] == axis] for axis in "TM"}
print(f"observations per step k: {min(in_view['T']):.1f} to {max(in_view['T']):.1f} in the T sweep, "
      f"{min(in_view['M']):.1f} to {max(in_view['M']):.1f} in the M sweep")

# %%
fig = plot_scaling(rows, memory=False)  # memory: below, where it matters
plt.show()

# %% [markdown]
# Read the slopes against the table. The filters do the same work at each
# step, so the theory makes their time linear in $T$. A smoother's total time
# is its cost per iteration times its number of iterations, and the
# iterations can change from one world to the next (they depend on how far the
# start is from the optimum: the last column), so its total-time slope scatters; its cost
# *per iteration*, the quantity in the table, is the one to compare with
# the theory. Against $M$ the theory makes the EKF the steepest, but the
# table need not show it: at these small sizes fixed costs (Python overhead
# per step and per call) flatten every slope, and
# timings on a shared machine are noisy, so a slope fitted to three or four
# points is good to a few tenths and the order of two close slopes can flip
# from run to run. The EKF's quadratic cost shows once the fixed cost is
# taken out, in the next section.
#
# ### The mean field's slope against its theory
#
# The theory gives the mean field $O(S(T + K))$ per iteration: each of its $S$ samples evaluates
# the $T$ motion factors and the $K$ observation factors. $K$ grows with $T$ (about the same
# number of landmarks in view at every step), so the cost should be linear in $T$, a slope of 1.
# The table's per-iteration slope for mean-field VI is a wall-clock time over short runs, which need not
# show it. Take an iteration apart.
#
# "An iteration" is not one unit of work. The mean field fits in two phases: it first moves the
# mean with the ELBO's quadratic model evaluated *at the mean* (one point, in numpy, Gauss-Newton
# steps), then fits the sampled ELBO with its $S$ samples (torch, with gradients). Every iteration
# evaluates its objective at least twice (at the new precision, then at the trial mean), and more
# when the line search halves the step. Only the sampled evaluations cost $O(S(T + K))$. Count
# them, on circuits of growing length with the map fixed at 50 landmarks (`info["evaluations"]`:
# per phase), and clock each fit by the process's CPU time (one torch and one BLAS thread), so
# that other programs on the machine count less.

# %%
import time

import torch
from threadpoolctl import threadpool_limits

torch.set_num_threads(1)  # one thread, so that CPU time is the work done
lengths = np.array([250, 500, 1000, 2000, 4000])
print(f"{'':14s} {'iterations':>19s} {'evaluations':>19s} {'sampled evaluations':>20s}")
print(f"{'T':>6s} {'T + K':>7s} {'at the mean':>12s} {'sampled':>8s} {'at the mean':>12s} {'sampled':>8s} "
      f"{'per sampled iteration':>22s} {'CPU per iteration [ms]':>23s}")
fits, iteration_cpu, per_sampled_iteration = [], [], []
for n_steps in lengths:
    chain_world = se.scenarios.circuit(int(n_steps), 50, seed=0)
    chain_data = se.simulate(chain_world, seed=0)
    chain_model = chain_world.model()
    ekf_estimate = se.EKFSLAM(chain_model, progress=False).run(chain_data)
    with threadpool_limits(limits=1):
        start = time.process_time()
        fit = se.VariationalSmoother(chain_model, family="mean-field", progress=False).run(chain_data, initial=ekf_estimate)
        cpu = time.process_time() - start
    at_mean = fit.info["sampled_from"] - 1  # the ELBO history's first entries are the phase at the mean
    sampled = fit.info["iterations"] - at_mean
    mean_evaluations, sampled_evaluations = fit.info["evaluations"]
    fits.append((chain_model, chain_data, fit))
    iteration_cpu.append(cpu / fit.info["iterations"])
    per_sampled_iteration.append(sampled_evaluations / sampled)
    print(f"{n_steps:6d} {chain_data.n_steps + chain_data.n_obs:7d} {at_mean:12d} {sampled:8d} {mean_evaluations:12d} "
          f"{sampled_evaluations:8d} {per_sampled_iteration[-1]:22.1f} {1e3 * iteration_cpu[-1]:23.1f}")
n_samples = fits[0][2].info["n_samples"]
print(f"samples S of a sampled evaluation: {n_samples}")
print(f"slope against T of the CPU per iteration: {fit_slope(lengths, iteration_cpu):.2f}")

# %% [markdown]
# Now the work the theory counts. Time the kernel of a sampled evaluation alone: the log joint of
# $S$ samples around the fitted mean, $S(T + K)$ factor evaluations (`FactorGraph.sampled_elbo`;
# the gradient costs a fixed multiple more), the best of 5 by CPU time. If it is linear, its cost
# per factor evaluation is the same at every $T$.

# %%
rng = np.random.default_rng(0)
evaluations, kernel_s = [], []
for chain_model, chain_data, fit in fits:
    graph = se.FactorGraph(chain_model, chain_data)
    samples = graph.pack(fit.poses, fit.landmarks) + 0.01 * rng.standard_normal((n_samples, graph.n_vars))
    best = np.inf
    for _ in range(5):
        start = time.process_time()
        graph.sampled_elbo([samples], 0.0)
        best = min(best, time.process_time() - start)
    evaluations.append(n_samples * (chain_data.n_steps + chain_data.n_obs))
    kernel_s.append(best)
evaluations, kernel_s = np.array(evaluations), np.array(kernel_s)
print(f"{'T':>6s} {'S(T + K)':>9s} {'kernel CPU [ms]':>16s} {'per factor evaluation [ns]':>27s}")
for n_steps, n_evaluations, measured in zip(lengths, evaluations, kernel_s):
    print(f"{n_steps:6d} {n_evaluations:9d} {1e3 * measured:16.2f} {1e9 * measured / n_evaluations:27.0f}")
print(f"S(T + K) grows like T^{fit_slope(lengths, evaluations):.2f} (counted)")
print(f"slope against T: the kernel {fit_slope(lengths, kernel_s):.2f}, the whole iteration (CPU, above) "
      f"{fit_slope(lengths, iteration_cpu):.2f}, the sweep's per-iteration wall time {per_iteration[('vi-mean-field', 'T')]:.2f}")

# %% [markdown]
# Read them together. The count says what the theory needs: $S(T + K)$ grows like $T$ to the
# power printed, close to 1. The kernel's cost per factor evaluation is the theory's constant:
# where it stays level across the lengths, one sampled evaluation is linear in $T$. And an
# iteration makes about the same number of them at every length: the "per sampled iteration"
# column stays between 2.3 and 2.5 (two an iteration, at the new precision and at the trial mean,
# plus the phase's first). That is the line search's stopping rule at work: it halves a step only
# while the shorter step could still gain what the convergence test counts, so it spends no
# evaluations on steps too small to matter. Time per iteration is then a linear cost times a
# constant count, and its CPU slope printed above comes out near the kernel's, close to 1. So
# the theory's $O(S(T + K))$ per iteration holds once the count of evaluations is fixed; what
# still bends a measured slope is a fixed cost per run, which weighs most at the smallest $T$.
# The sweep's per-iteration slope (the first table) adds that and one more thing, a wall-clock
# time of single runs, which counts whatever else the machine was doing. Timings scatter, so
# the CPU times and slopes move from run to run (the counts do
# not); run the cells again, or `slamedu bench` over longer runs, to see how much.
#
# ## EKF-SLAM is quadratic in the map
#
# Every observation updates the whole joint covariance: the Kalman gain
# $K = P H^\top S^{-1}$ has a row for every state, and
# $P \leftarrow P - K S K^\top$ touches all $(3 + 2M)^2$ entries. That is
# $O(M^2)$ per observation whatever $k$ is. To see the exponent, time the
# update alone: one step's ten re-sightings on a state of $M$ landmarks
# (`ekf_update_time`: no prediction, no loop over steps). Then subtract the
# same update on a tiny map: the fixed cost of ten model evaluations in
# Python, which the algorithm does not need.

# %%
ekf_sizes = np.array([400, 800, 1600])
floor = ekf_update_time(10)  # ten re-sightings on a map of ten: the fixed cost
per_step = np.array([ekf_update_time(m) for m in ekf_sizes])  # best of 5, one BLAS thread
ekf_slope = fit_slope(ekf_sizes, per_step - floor)
for m, t in zip(ekf_sizes, per_step):
    print(f"M = {m:5d}: {1e3 * t:7.3f} ms for ten updates")
print(f"fixed cost of ten updates (M = 10): {1e3 * floor:.3f} ms;  slope of the rest: {ekf_slope:.2f}")

# %% [markdown]
# The clock says the exponent to a few tenths (on a quiet machine the slope
# above comes out near 2; a busy one moves it). The count says it exactly.
# Run one update and count the covariance entries it changes:

# %%
for m in (100, 200, 400, 800):
    changed = ekf_update_entries(m)  # one re-sighting, entries of P that changed
    print(f"M = {m:4d}: one update changes {changed:9,d} entries; (3 + 2M)^2 = {(3 + 2 * m) ** 2:9,d}")

# %% [markdown]
# Every entry changes, so every entry must be computed: double the map,
# four times the work, whatever machine runs it. The memory is the same
# story: the covariance holds $(3 + 2M)^2$ numbers of 8 bytes.

# %%
for m in (100, 1_000, 10_000, 100_000):
    print(f"M = {m:7,d}: the covariance takes {8 * (3 + 2 * m) ** 2 / 2**20:12,.1f} MiB")
world = se.scenarios.circuit(20, 800, seed=1)
data = se.simulate(world, seed=1)
tracemalloc.start()  # counts every numpy buffer allocated while it runs
se.EKFSLAM(world.model(), progress=False).run(data)
peak_mib = tracemalloc.get_traced_memory()[1] / 2**20
tracemalloc.stop()
print(f"measured at M = 800: peak {peak_mib:.1f} MiB allocated, formula {8 * 1603**2 / 2**20:.1f} MiB")

# %% [markdown]
# At ten thousand landmarks the covariance alone is 3 GiB and every update
# touches all of it: this is where EKF-SLAM breaks, and why large maps are
# built by smoothers or by submaps.
#
# ## FastSLAM pays per particle
#
# Each particle carries its own map, $M$ small EKFs, so memory is $O(NM)$,
# and every resampling copies maps. The updates cost $O(k)$ per particle. So
# time grows linearly with the number of particles.

# %%
world = se.scenarios.circuit(100, 100, seed=1)
data = se.simulate(world, seed=1)
particle_counts = np.array([50, 100, 200, 400, 800, 1600])
particle_times = []
for n in particle_counts:
    est = se.FastSLAM(world.model(), n_particles=int(n), seed=0, progress=False).run(data)
    particle_times.append(est.runtime_s)
particle_slope = fit_slope(particle_counts, particle_times)
marginal = np.diff(particle_times) / np.diff(particle_counts)  # seconds per extra particle
print("particles:", particle_counts.tolist())
print("time [s]: ", np.round(particle_times, 3).tolist())
print("cost of one more particle [ms]:", np.round(1e3 * marginal, 3).tolist())
print(f"slope against N: {particle_slope:.2f};  map memory at N = 1000, M = 10,000: "
      f"{1000 * 10_000 * 6 * 8 / 2**30:.1f} GiB")

# %% [markdown]
# Beyond a fixed cost per step (the Python loop over time, the same for any
# $N$) the algorithm does the same work for each extra particle, so the time
# should be linear in $N$, with that fixed cost flattening the fitted slope
# where it is a large share of a run. The clock's marginal costs above are
# timings of single runs on a shared machine, and they scatter, so count
# instead: the memory the run allocates at its peak, against $N$.

# %%
se.FastSLAM(world.model(), n_particles=50, seed=0, progress=False).run(data)  # first run: warm caches
particle_peaks = []
for n in (100, 400, 1600):
    tracemalloc.start()
    se.FastSLAM(world.model(), n_particles=n, seed=0, progress=False).run(data)
    particle_peaks.append(tracemalloc.get_traced_memory()[1] / 2**20)
    tracemalloc.stop()
maps_mib = 1600 * world.n_landmarks * 6 * 8 / 2**20  # N maps of M means (2) and covariances (4)
print("peak MiB at N = 100, 400, 1600:", np.round(particle_peaks, 2).tolist())
print(f"memory grows like N^{fit_slope([100, 400, 1600], particle_peaks):.2f};  "
      f"the maps of 1600 particles: {maps_mib:.1f} MiB")

# %% [markdown]
# The peak is linear in $N$ and about twice the particles' maps: resampling
# builds the new set of maps beside the old one before it lets the old go.
# FastSLAM does
# not break on cost: it breaks on accuracy. Lesson 4 showed the path
# degeneracy: however many particles, after enough steps they all descend
# from one, and the uncertainty they report collapses. More steps need more
# particles, and the number needed grows with the length of the run.
#
# ## Smoothers are linear in T: sparsity
#
# A smoother works on all $n = 3T + 2M$ unknowns at once, so one might
# fear $O(n^3)$. But the information matrix $\Lambda = J^\top J$ is sparse:
# pose $t$ is linked only to poses $t \pm 1$ (motion factors) and to the
# landmarks it saw (observation factors). Its non-zeros grow like $T + K$.

# %%
small = se.scenarios.circuit(60, 12, seed=1)
small_data = se.simulate(small, seed=1)
graph = se.FactorGraph(small.model(), small_data)
information = graph.information(graph.initial_guess())
fig, ax = plt.subplots(figsize=(5.5, 5.5))
ax.spy(information, markersize=1.5, color="tab:blue")
ax.axhline(3 * small_data.n_steps - 0.5, color="tab:red", lw=0.8)
ax.axvline(3 * small_data.n_steps - 0.5, color="tab:red", lw=0.8, label="poses | landmarks")
ax.set(xlabel="unknown (3 per pose, then 2 per landmark)", ylabel="unknown",
       title=f"Non-zeros of the information matrix (T={small_data.n_steps}, M={small_data.n_landmarks})")
ax.legend(loc="lower left", fontsize="small")
plt.show()

density = []
for n_steps in (250, 500, 1000, 2000):
    big = se.scenarios.circuit(n_steps, 50, seed=1)
    big_data = se.simulate(big, seed=1)
    big_graph = se.FactorGraph(big.model(), big_data)
    nnz = big_graph.information(big_graph.initial_guess()).nnz
    density.append((n_steps, big_graph.n_vars, nnz))
    print(f"T = {n_steps:5d}: n = {big_graph.n_vars:6d} unknowns, {nnz:8,d} non-zeros "
          f"({nnz / big_graph.n_vars**2:.2%} of the dense matrix)")
nnz_slope = fit_slope([d[0] for d in density], [d[2] for d in density])
print(f"non-zeros grow like T^{nnz_slope:.2f}")

# %% [markdown]
# The band along the diagonal is the pose chain; the vertical and horizontal
# stripes at the right and bottom are the pose-landmark links; the landmark
# block at the bottom right is diagonal, because landmarks are linked only
# through poses. The non-zeros grow linearly in $T$ while the dense matrix
# grows quadratically, and a fill-reducing ordering keeps the factorisation
# close to linear as well. That is why a batch smoother over thousands of
# steps takes seconds, and why graph SLAM replaced EKF-SLAM for large maps.
#
# The smoothers break elsewhere. Gauss-Newton needs a good starting point
# (lesson 6: from dead reckoning it can settle in a wrong optimum). And a
# smoother's cost is its cost per iteration *times its number of
# iterations*, which depends on the *conditioning* of the posterior. A chain
# of poses is badly conditioned, and more so the longer it is: the
# posterior's curvature, even after scaling each coordinate to unit
# variance, differs by orders of magnitude between its stiff and its soft
# directions.

# %%
condition = []
for n_steps in (50, 100, 200, 400):
    chain_world = se.scenarios.circuit(n_steps, 20, seed=1)
    chain_data = se.simulate(chain_world, seed=1)
    chain_model = chain_world.model()
    start = se.EKFSLAM(chain_model, progress=False).run(chain_data)
    best = se.GaussNewtonSmoother(chain_model, progress=False).run(chain_data, initial=start)
    curvature = se.FactorGraph(chain_model, chain_data).information(best.info["x"]).toarray()
    scale = 1 / np.sqrt(np.diag(curvature))
    eigenvalues = np.linalg.eigvalsh(curvature * scale[:, None] * scale[None])
    condition.append(eigenvalues.max() / eigenvalues.min())
    print(f"T = {n_steps:4d}: condition number of the scaled curvature {condition[-1]:.2g}")
print(f"it grows like T^{fit_slope([50, 100, 200, 400], condition):.2f}")
natural_iterations = [r["iterations"] for r in rows if r["method"] == "vi-mean-field" and r["sweep"] == "T"]
print(f"iterations of the second-order mean-field fit in the sweep above: {natural_iterations}")

# %% [markdown]
# A first-order method such as the seed's ADVI takes steps limited by the
# stiffest direction, so the number of steps it needs grows with the
# condition number: hundreds of thousands on the seed world (lesson 5), more
# on longer runs. The second-order updates of the variational smoother and
# Gauss-Newton's steps use the curvature itself, and their iteration counts
# stay at about ten however long the run. That is what makes smoothing
# thousands of steps a matter of seconds.

# %% [markdown]
# ## One Gauss-Newton step, three ways to trust it
#
# "About ten iterations" hides a choice. Near the current guess $x$, Gauss-Newton replaces the
# objective by its quadratic model
#
# $$ m(p) = f(x) + g^\top p + \tfrac12\, p^\top H p, \qquad g = J^\top r, \quad H = J^\top J, $$
#
# and its step $p_{GN} = -H^{-1} g$ is the model's minimum. Far from the optimum the model is
# wrong, and the full step can *raise* the objective. How far to trust the model is judged by the
# gain ratio $\rho = \dfrac{f(x) - f(x + p)}{m(0) - m(p)}$, the actual decrease over the predicted
# one. `GaussNewtonSmoother(strategy=...)` offers three answers:
#
# - `"none"`: plain Gauss-Newton. Every step is taken.
# - `"levenberg-marquardt"`: solve $(H + \lambda D)\,p = -g$ with $D = \operatorname{diag}(H)$.
#   A large $\lambda$ gives a short step along the scaled gradient, a small one the Gauss-Newton
#   step. $\lambda$ falls after a good step and grows after a rejected one; each new $\lambda$ is
#   a new factorisation.
# - `"dogleg"` (the default, as in GTSAM and Ceres): a trust region
#   $\lVert D^{1/2} p\rVert \le \Delta$. The step is $p_{GN}$ if it fits; otherwise it is where
#   the path from the steepest-descent minimiser to $p_{GN}$ leaves the region. One factorisation
#   per iteration: a rejected step only shrinks $\Delta$.
#
# The seed world with the matched model, started from dead reckoning, shows the difference.

# %%
seed_world = se.scenarios.seed()
seed_data = se.simulate(seed_world, seed=0)
matched = seed_world.model(matched=True)
strategies = {}
for strategy in ("none", "levenberg-marquardt", "dogleg"):
    strategies[strategy] = se.GaussNewtonSmoother(matched, strategy=strategy, progress=False).run(seed_data)
optimum = min(est.info["objective"] for est in strategies.values())
print(f"{'strategy':20s} {'iterations':>10s} {'rejected':>9s} {'factorisations':>15s} {'objective':>10s}   objective rose at")
for strategy, est in strategies.items():
    history = est.info["objective_history"]
    rises = [int(i) for i in np.flatnonzero(np.diff(history) > 0) + 1]
    print(f"{strategy:20s} {est.info['iterations']:10d} {est.info['n_rejected']:9d} "
          f"{est.info['n_factorisations']:15d} {est.info['objective']:10.4f}   {rises if rises else 'never'}")

fig, ax = plt.subplots(figsize=(7, 4))
for (strategy, est), style in zip(strategies.items(), ("o-", "s-", "^-")):
    gap = est.info["objective_history"] - optimum
    label = f"{strategy} ({est.info['iterations']} iterations, {est.info['n_rejected']} rejected)"
    ax.semilogy(np.arange(len(gap)), np.maximum(gap, 1e-9), style, ms=4, label=label)
ax.set(xlabel="iteration", ylabel="objective above the optimum (nats, floored at 1e-9)",
       title="Seed world, matched model, from dead reckoning")
ax.legend()
plt.show()

# %% [markdown]
# What to notice:
#
# - **Plain Gauss-Newton goes up.** Its objective rises at the iterations the table lists: a full
#   step overshot, and the next steps have to undo it.
# - **Levenberg-Marquardt and dogleg never go up.** A step that would raise the objective is
#   refused: Levenberg-Marquardt raises $\lambda$ and refactorises, dogleg shrinks $\Delta$ and
#   tries again on the same factorisation.
# - **Safety has a price.** After its rejected step, dogleg's trust region is smaller than the
#   steps it could take, and it creeps for a few iterations until the region has grown again.
# - **The answer is the same.** All three end at one objective: the strategy changes the path,
#   not the optimum. Near the optimum each curve falls by a roughly constant factor per
#   iteration. Gauss-Newton leaves out the curvature of the residuals themselves, so it converges
#   linearly there, not quadratically; the stopping rule (the docs' *When is it converged?*)
#   decides when the curve is low enough.
#
# ## What an iteration costs
#
# On a long run one factorisation of $H$ dominates an iteration. Eliminating the poses leaves the
# landmark Schur complement, a dense $2M \times 2M$ matrix that costs $O(TM^2)$ to form. Near the
# optimum $H$ changes little from one iteration to the next, so the smoother reuses the last
# factorisation $\tilde H$ as a *preconditioner*. It finds the step by conjugate gradients (CG)
# on $H p = -g$; each CG iteration is one product $J^\top (J v)$ and one solve with $\tilde H$,
# $O(T + K)$. When $\tilde H^{-1} H \approx I$, a few CG iterations give the exact step; when they
# do not, $H$ is factorised afresh. The point where it stops is always factorised anew, to confirm
# convergence and for the Laplace covariances.
#
# Here are the strategies on a longer circuit, each started from EKF-SLAM's estimate.

# %%
circuit_steps, circuit_landmarks = (2000, 100)
circuit = se.scenarios.circuit(circuit_steps, circuit_landmarks, seed=0)
circuit_data = se.simulate(circuit, seed=0)
circuit_model = circuit.model()
ekf_start = se.EKFSLAM(circuit_model, progress=False).run(circuit_data)
variants = {
    "dogleg": dict(),
    "dogleg, refactorised every step": dict(reuse_factorisation=False),
    "levenberg-marquardt": dict(strategy="levenberg-marquardt"),
    "none": dict(strategy="none"),
}
print(f"T = {circuit_steps}, M = {circuit_landmarks}, from EKF-SLAM's estimate")
print(f"{'strategy':32s} {'iterations':>10s} {'factorisations':>15s} {'CG steps':>9s} {'CG iterations':>14s} "
      f"{'seconds':>8s} {'objective':>12s}")
at_scale = {}
for label, options in variants.items():
    est = se.GaussNewtonSmoother(circuit_model, progress=False, **options).run(circuit_data, initial=ekf_start)
    at_scale[label] = est
    print(f"{label:32s} {est.info['iterations']:10d} {est.info['n_factorisations']:15d} {est.info['n_cg_steps']:9d} "
          f"{est.info['cg_iterations']:14d} {est.info['optimise_s']:8.3f} {est.info['objective']:12.4f}")

# %% [markdown]
# Read the table:
#
# - All four reach the same objective.
# - From a filter's estimate every full step is accepted, so dogleg and plain Gauss-Newton take
#   the same steps. Dogleg's trust region costs nothing when it is not needed, and it saves the
#   run when it is (the seed world above).
# - Reusing the factorisation replaces factorisations by CG steps: dogleg factorises 4 times and
#   takes 3 CG steps, where refactorising every step takes 7 factorisations. The seconds column is
#   a noisy measurement on a shared machine, and with this map a factorisation is still cheap.
#   The Schur complement grows like $M^2$: on the longest circuit of
#   `benchmarks/bench_smoothers.py` it is most of an iteration's cost, and the benchmark measures
#   what reusing it saves.

# %% [markdown]
# ## Summary
#
# - Measure cost on a log-log plot: the slope is the exponent. Fixed costs
#   flatten it at small sizes.
# - EKF-SLAM: $O(M^2)$ per observation and $O(M^2)$ memory; it breaks on large maps.
# - FastSLAM: linear in the number of particles and $O(NM)$ memory; it breaks
#   on long runs, through path degeneracy, before it breaks on cost.
# - The smoothers: linear in $T$ thanks to the sparsity of $J^\top J$; they
#   break on bad starting points, and a first-order fit breaks on the
#   conditioning of long chains, which second-order updates sidestep.
# - A Gauss-Newton step needs a rule for when to trust it: dogleg and Levenberg-Marquardt never let
#   the objective rise, plain Gauss-Newton can. On long runs the factorisation is the cost of an
#   iteration, and reusing it as a preconditioner saves some of them.
#
# ## Exercises
#
# **1. Fit an exponent.** Write `loglog_slope(sizes, times)` returning $b$ in $t \approx a\, n^b$.

# %%
from slamedu.exercises import lesson07


def loglog_slope(sizes, times):
    raise NotImplementedError  # your code here


lesson07.check_loglog_slope(loglog_slope)

# %% [markdown]
# **2. The sparsity pattern.** Write `information_pattern(n_steps, n_landmarks, obs_step, obs_landmark)`
# returning the $(3T + 2M) \times (3T + 2M)$ boolean matrix of the blocks of $J^\top J$ that can be
# non-zero: a 3×3 block for each pose and each pair of consecutive poses, a 2×2 block for each
# landmark, and a 3×2 block (and its transpose) for each observation.

# %%
def information_pattern(n_steps, n_landmarks, obs_step, obs_landmark):
    raise NotImplementedError  # your code here


lesson07.check_information_sparsity(information_pattern)

# %% [markdown]
# **3. EKF memory.** Write `ekf_memory(n_landmarks)` returning the bytes of EKF-SLAM's dense
# float64 covariance over the pose and the map.

# %%
def ekf_memory(n_landmarks):
    raise NotImplementedError  # your code here


lesson07.check_ekf_memory(ekf_memory)

# %% [markdown]
# **4. What a fixed cost does to a slope.** An iteration costs $t(T) = a + bT$: a fixed part $a$
# and a part that grows linearly. Write `apparent_slope(a, b, sizes)` returning the log-log slope
# that a fit to these times at `sizes` gives (the number the sweep's table would print).

# %%
def apparent_slope(a, b, sizes):
    raise NotImplementedError  # your code here


lesson07.check_apparent_slope(apparent_slope)
