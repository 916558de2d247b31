"""The claims lesson 5 ("The seed, reproduced and improved") makes, read from the lesson's own run: the
numbers a student sees (the Adam schedule's own tests are in tests/estimators/variational/test_variational.py,
the coverage's binomial test in tests/estimators/variational/test_gaussian_vi.py, the sampler's in
tests/estimators/sampling/)."""
import re
from pathlib import Path

import pytest

from lesson_runs import errors, executed, number, printed

LESSON = Path(__file__).parents[2] / "lessons" / "05_seed.py"
F = r"(-?[\d.]+)"  # a printed number


@pytest.fixture(scope="module")
def run():
    notebook, _ = executed(LESSON)
    return notebook


def test_the_lesson_runs(run):
    assert not errors(run)


def test_the_seeds_model_is_worse_and_overconfident(run):
    """Motion sd ten times too small; the MAP more than twice as far from the truth; median error 9.5 of its
    own sds ('about ten times overconfident'), matched 'about 0.6'."""
    assert number(run, r"matched model\s+motion sd \[" + F) == pytest.approx(10 * number(run, r"seed's model\s+motion sd \[" + F))
    seed = number(run, r"seed's model\s+MAP path RMSE " + F)
    matched = number(run, r"matched model\s+MAP path RMSE " + F)
    assert seed > 2 * matched
    assert number(run, r"seed's model\s+MAP path RMSE [\d.]+ m, median error / reported std " + F) == 9.5
    assert number(run, r"matched model\s+MAP path RMSE [\d.]+ m, median error / reported std " + F) == 0.6


def test_the_elbo_terms(run):
    """'The motion term is the most negative part'; 'The entropy is negative'."""
    terms = {name: number(run, rf"(?m)^{name}\s+{F} nats") for name in ("motion", "observations", "prior", "entropy")}
    assert min(terms, key=terms.get) == "motion"
    assert terms["entropy"] < 0


def test_the_conditioning(run):
    """'the curvature still has a condition number above 10^4'."""
    assert number(run, r"condition number after scaling each coordinate: ([\d.e+]+)") > 1e4


def test_the_second_order_fit_and_adam(run):
    """Natural: about ten iterations. Adam from the MAP: stopped by its test at the optimum (a small fraction of
    a nat, poses within a few centimetres); from dead reckoning: hundreds of nats below, metres away, below
    PyMC 5's -1,882; the test read below its threshold in the last three windows at 1/64 of the first rate;
    the natural fit from Adam's stop reaches the optimum."""
    assert 5 <= number(run, r"natural \(second-order\): (\d+) iterations") <= 15
    assert number(run, r"fitted in [\d.]+ s, (\d+) iterations") <= 15
    line = r"Adam from the MAP\s*: +\d+ steps \([\d.]+ s\), stopped by its test: (\w+), +" + F + r" nats below the optimum, poses up to " + F
    found = re.search(line, printed(run))
    assert found and found.group(1) == "True"
    assert abs(float(found.group(2))) < 0.5 and float(found.group(3)) < 0.05
    line = line.replace("the MAP", "dead reckoning")
    found = re.search(line, printed(run))
    assert found and found.group(1) == "True"
    assert 100 <= float(found.group(2)) < 1000 and float(found.group(3)) >= 1.0
    assert number(run, r"Adam from dead reckoning ends at ELBO " + F) < -1882
    assert number(run, r"\(" + F + r" times below the first\)") == 64
    chis = re.search(r"gradient test of its last 3 windows: ([\d., ]+), threshold " + F, printed(run))
    assert chis
    threshold = float(chis.group(2))
    assert all(float(c) < threshold for c in chis.group(1).strip(" ,").split(", "))
    assert number(run, r"natural fit started where Adam stopped: \d+ iterations to ELBO " + F) == \
        number(run, r"wrapped residuals, natural from dead reckoning:\s+" + F)
    assert number(run, r"natural fit started where Adam stopped: .*?poses up to " + F) < 0.05


def test_the_unwrapped_numbers(run):
    """Unwrapped: from the MAP the wrapped optimum (about -1,608); from dead reckoning -451,829 (about 450,000
    lower); Adam from dead reckoning lower still; the seed's -1,879 about 270 below the optimum."""
    wrapped = number(run, r"wrapped residuals, natural from dead reckoning:\s+" + F)
    from_map = number(run, r"unwrapped, natural from the MAP:\s+" + F)
    from_dr = number(run, r"unwrapped, natural from dead reckoning:\s+" + F)
    assert wrapped == from_map == -1608
    assert from_dr == -451829
    assert number(run, r"unwrapped, Adam from dead reckoning:\s+" + F) < from_dr
    assert 265 <= number(run, r"-1879 nats, (\d+) below the unwrapped optimum") <= 275


def test_the_structured_and_mean_field_numbers(run):
    """Seed's model: structured / Laplace std median 0.62 ('a little over a third' narrower); its sampled ELBO
    about 2 nats above the Laplace Gaussian's; every mean-field std below Laplace's, median about a tenth; the
    mean-field means within a few centimetres of the MAP."""
    assert number(run, r"structured / Laplace std: between [\d.]+ and [\d.]+, median " + F) == 0.62
    assert number(run, r"structured / Laplace std: between [\d.]+ and " + F) <= 1.0
    assert 1.5 <= number(run, r"Laplace Gaussian's ELBO \(4,096 samples\): [-\d.]+, " + F + " nats lower") <= 2.5
    assert number(run, r"mean-field / Laplace std: median [\d.]+, largest " + F) < 1.0
    assert 0.07 <= number(run, r"mean-field / Laplace std: median " + F) <= 0.14
    assert number(run, r"mean-field means: poses up to " + F) < 0.05


def test_the_matched_numbers(run):
    """'the path error drops by more than half (structured VI, from 2.29 m to 0.89 m)'; Laplace's median error
    about 0.6 of its sd; structured VI's ellipses about five times narrower, its median error about 2.4 sds;
    the matched mean field metres away from the structured VI path."""
    seed = number(run, r"seed's model\s+structured VI\s*: path RMSE " + F)
    matched = number(run, r"matched model\s+structured VI\s*: path RMSE " + F)
    assert (seed, matched) == (2.29, 0.89) and matched < seed / 2
    assert number(run, r"matched model\s+Gauss-Newton \(Laplace\)\s*: path RMSE [\d.]+ m, median error / std " + F) == 0.6
    assert number(run, r"matched model\s+structured VI\s*: path RMSE [\d.]+ m, median error / std " + F) == 2.4
    assert 0.17 <= number(run, r"structured VI / Laplace position spread, median " + F) <= 0.25
    assert number(run, r"its path lies up to " + F + " m from the structured VI one") >= 1.0


def ratios(run, name):
    """``{group: (median, min, max)}`` of the printed table of sd ratios to HMC."""
    line = re.search(r"^" + re.escape(name) + r" +(\d.*)$", printed(run), re.M)
    assert line, name
    cells = re.findall(r"([\d.]+) \[([\d.]+), ([\d.]+)\]", line.group(1))
    assert len(cells) == 3, line.group(0)
    return dict(zip(("pose xy", "heading", "landmarks"), [tuple(map(float, c)) for c in cells]))


def test_the_reference_posterior(run):
    """HMC: its own strict verdict is 'converged' (split R-hat at most 1.01, ESS at least 400, no divergent
    trajectory, no warning; thousands of effective draws), the sds known to about 1 %; the arcs bend by 'many range sds'. Laplace close
    (median near 0.9 in every group, 'a little narrower'); structured VI several times too narrow (medians at
    most a third, the smallest about a tenth); the mean field narrower still (medians 0.1 or less)."""
    assert number(run, r"its tests: split R-hat at most " + F) == 1.01
    assert number(run, r"ESS at least (\d+), no trajectory with an energy error above") == 400
    assert number(run, r"energy error above (\d+) nats") == 1000
    assert number(run, r"split R-hat at most " + F + ";") <= 1.01
    assert number(run, r"ESS at least (\d+) \(bulk\)") >= 1000 and number(run, r"(\d+) \(tail\)") >= 1000  # thousands
    assert number(run, r"(\d+) divergent trajectories of") == 0
    assert re.search(r"HMC's verdict: converged", printed(run)) and "HMC warns" not in printed(run)
    assert number(run, r"known to about " + F + " %") <= 1.5
    assert number(run, r"bends by [\d.]+ to " + F + " range sds") >= 10
    laplace, structured, mean_field = (ratios(run, n) for n in ("Gauss-Newton (Laplace)", "structured VI",
                                                                "mean-field VI"))
    for group in laplace:
        assert 0.85 <= laplace[group][0] < 1.0, group
        assert structured[group][0] <= 1 / 3, group
        assert mean_field[group][0] <= 0.1 and mean_field[group][0] < structured[group][0], group
    assert 0.05 <= min(s[1] for s in structured.values()) <= 0.15
    # 'each spread is known to about a per cent ..., far closer than the gaps between the methods'
    assert all(laplace[g][0] - structured[g][0] > 0.3 for g in laplace)
    # 'Structured VI, the family with the higher ELBO', 'higher by 6,315 nats'; 'most steps see one at a time'
    assert number(run, r"structured VI higher by ([\d,]+) nats") == 6315
    steps = number(run, r"two or more: \d+ \(of (\d+)\)")
    assert number(run, r"steps that see no landmark: \d+, one: (\d+)") > steps / 2
    assert number(run, r"matched model, ELBO \(4,096 samples\): structured VI " + F) > \
        number(run, r"matched model, ELBO .*?Gauss-Newton \(Laplace\) " + F)


def test_the_coverage(run):
    """Structured VI near 68 % / 95 % over the small worlds; the mean field far less often."""
    st1 = number(run, r"structured VI\s*: 1-sigma coverage (\d+)%")
    st2 = number(run, r"structured VI\s*: 1-sigma coverage \d+%, 2-sigma (\d+)%")
    mf1 = number(run, r"mean-field VI\s*: 1-sigma coverage (\d+)%")
    mf2 = number(run, r"mean-field VI\s*: 1-sigma coverage \d+%, 2-sigma (\d+)%")
    assert abs(st1 - 68) <= 5 and abs(st2 - 95) <= 3
    assert mf1 < st1 - 15 and mf2 < st2 - 15


def test_the_seed_world_coverage(run):
    """Over 30 simulations of the matched seed world: Laplace 'about as often as they should' (1 sd within
    10 points of 68 %, 1.96 sd within 10 of 95 %), structured VI's 95 % intervals 'less than half the time'."""
    laplace = [number(run, r"seed worlds, Gauss-Newton \(Laplace\)\s*: within 1 sd (\d+)%"),
               number(run, r"seed worlds, Gauss-Newton \(Laplace\)\s*: within 1 sd \d+%, within 1.96 sd (\d+)%")]
    structured = number(run, r"seed worlds, structured VI\s*: within 1 sd \d+%, within 1.96 sd (\d+)%")
    assert abs(laplace[0] - 68) <= 10 and abs(laplace[1] - 95) <= 10
    assert structured < 50
    assert number(run, r"within 1.96 sd \d+% \((\d+) simulations\)") == 30
