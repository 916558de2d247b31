"""The mean field's sampled phase: the jump along a linearly converging mode (natural.extrapolation) and the
line search that gives up on negligible steps. The seed world's matched model is the small world whose plain
iteration converges slowly (consecutive steps in a ratio of about 0.98)."""
import numpy as np
import pytest

import slamedu as se
from slamedu.estimators.variational import natural
from slamedu.estimators.variational.families import MeanField


def _family(n=6):
    family = MeanField(1, (n - 3) // 2)
    family.mean, family.precision = np.arange(1.0, n + 1), np.full(n, 4.0)
    return family


def test_extrapolation_jumps_to_the_geometric_limit_and_twice_as_far():
    family = _family()
    step = (np.linspace(-1, 1, 6), np.full(6, 0.01))
    jumps = natural.extrapolation(family, [step, (0.8 * step[0], 0.8 * step[1])])
    remainder = 0.8 / 0.2  # the geometric series' rest, in last steps
    assert [factor for factor in natural.EXTRAPOLATION_FACTORS] == [2.0, 1.0]
    for (mean, precision), factor in zip(jumps, natural.EXTRAPOLATION_FACTORS):
        np.testing.assert_allclose(mean, family.mean + factor * remainder * 0.8 * step[0])
        np.testing.assert_allclose(precision, family.precision * np.exp(factor * remainder * 0.8 * step[1]))


@pytest.mark.parametrize("second", [
    "one step only", "turned", "fast (ratio 0.3)", "not shrinking (ratio 1.2)"])
def test_extrapolation_needs_two_aligned_steps_shrinking_slowly(second):
    family = _family()
    first = (np.linspace(-1, 1, 6), np.full(6, 0.01))
    seconds = {"turned": (np.linspace(1, -1, 6) + 0.5, np.full(6, 0.01)),
               "fast (ratio 0.3)": (0.3 * first[0], 0.3 * first[1]),
               "not shrinking (ratio 1.2)": (1.2 * first[0], 1.2 * first[1])}
    steps = [first] if second == "one step only" else [first, seconds[second]]
    assert natural.extrapolation(family, steps) == []


@pytest.fixture(scope="module")
def matched_fits():
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    model = world.model(matched=True)
    fits = {extrapolate: se.VariationalSmoother(model, family="mean-field", progress=False, seed=0,
                                                extrapolate=extrapolate).run(data)
            for extrapolate in (True, False)}
    long = se.VariationalSmoother(model, family="mean-field", progress=False, seed=0, tolerance=1e-10,
                                  max_iterations=120).run(data)  # past the stopping test: the optimum itself
    return fits, long


def test_the_jump_reaches_the_optimum_in_fewer_iterations(matched_fits):
    """Kept jumps; under 70 sampled iterations (the plain iteration takes over 100); the ELBO not below the plain
    fit's, and means and standard deviations those of the long run (within 0.1 of q's standard deviation)."""
    fits, long = matched_fits
    jumped, plain = fits[True], fits[False]
    sampled = lambda est: est.info.iterations - est.info.sampled_from + 1  # noqa: E731
    assert jumped.info.converged and jumped.info.extrapolated and not plain.info.extrapolated
    assert sampled(jumped) < 70 < 100 < sampled(plain)
    assert jumped.info.elbo >= plain.info.elbo - 1e-6
    assert jumped.info.elbo == pytest.approx(long.info.elbo, abs=1e-3)
    sd = np.sqrt(np.diagonal(long.pose_covs, axis1=1, axis2=2))
    assert np.max(np.abs(jumped.poses - long.poses) / sd) < 0.1
    np.testing.assert_allclose(np.sqrt(np.diagonal(jumped.pose_covs, axis1=1, axis2=2)), sd, rtol=1e-3)
    # the plain iteration's stopping test passes far from it: why the jump is there
    assert np.max(np.abs(plain.poses - long.poses) / sd) > 10


def test_the_line_search_gives_up_on_negligible_steps(small_circuit):
    """Each phase spends at most three evaluations more than its iterations' two (before, phase 1 halved its
    last steps again and again for nothing: 40 evaluations for 10 iterations on this circuit)."""
    world, data = small_circuit
    est = se.VariationalSmoother(world.model(), family="mean-field", progress=False, seed=0).run(data)
    at_mean = est.info.sampled_from - 1
    assert est.info.converged
    for evaluations, iterations in zip(est.info.evaluations, (at_mean, est.info.iterations - at_mean)):
        assert evaluations <= 1 + 2 * iterations + 3
