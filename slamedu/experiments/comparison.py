"""Every estimator on the same data: ``compare``, what ``slamedu compare`` and ``make demo`` run.

The estimators come from the registry (:mod:`slamedu.estimators.registry`): ``compare`` runs
whichever are registered, in table order, each built from the same
:class:`~slamedu.estimators.registry.Options`. ``se.estimators.names()`` lists them.
"""
from __future__ import annotations

from dataclasses import replace

from .. import metrics
from ..estimators import base
from ..data import Dataset
from ..estimators import registry
from ..estimators.registry import Options
from .memory import release_free_memory


def start_estimate(data: Dataset, model, options: Options):
    """What the smoothers start from: a filter's estimate of ``data`` (``options.initial`` names it), the
    grown start (``"grown"``, unknown association: :mod:`~slamedu.estimators.smoothers.grown_association`), or
    None for dead reckoning and first sightings."""
    if options.initial == "dead-reckoning":
        return None
    if options.initial == "grown":  # Gauss-Newton's own start, grown and aligned (unknown association)
        from ..estimators.smoothers.grown_association import grown_association
        return grown_association(model, data, strategy=options.association, progress=options.progress)
    spec = registry.get(options.initial)
    if spec.is_smoother:
        raise ValueError(f"initial: {options.initial!r} is a smoother; the smoothers start from a filter's "
                         "estimate or from dead reckoning")
    start_options = replace(options, progress=False)
    if options.association not in spec.associations:
        unknown = [a for a in spec.associations if a != "known"]
        if options.association == "known" or not unknown:
            raise ValueError(f"initial, association: the smoothers' start {options.initial!r} ({spec.label}) takes "
                             f"association in {spec.associations}, not {options.association!r}; give initial='ekf'")
        # FastSLAM has one rule of its own (each particle's maximum-likelihood pairing): the filter runs with
        # it, the smoothers re-associate from its answer with the strategy asked for (JCBB, say)
        start_options = replace(start_options, association=unknown[0])
    return spec.build(model, start_options).run(data)


def compare(data: Dataset, model, methods=None, *, options: Options | None = None, keep_posteriors: bool = True,
            **settings):
    """Run each method on ``data``; returns ``(estimates, rows)``.

    ``estimates`` maps each registry name (e.g. ``ekf``) to its :class:`~slamedu.Estimate`;
    ``rows`` are :func:`slamedu.metrics.summary` dicts (with ``method``, the registry name, and
    ``label``, what the estimate is), starting with dead reckoning, the baseline every method must
    beat, when the data has ground truth.

    ``methods``: a list or a comma-separated string of registry names (default: all).
    ``options`` (or its fields as keywords: ``n_particles``, ``fastslam_version``, ``seed``,
    ``progress``, ``initial``, ``association``): the shared settings. With ``association="nn"`` or
    ``"jcbb"`` (data without identities: ``obs_landmark`` -1) the default methods are those that
    associate on their own (:func:`slamedu.estimators.registry.names_for`), and their rows add the
    association metrics against ``data.true_association`` when it is known. The smoothers start from an EKF-SLAM estimate
    of the same data by default (its run time not counted in theirs), or from dead reckoning and
    first sightings with ``initial="dead-reckoning"``: on long runs with heading noise, a solve
    from dead reckoning can end in a wrong local optimum (lesson 6).

    ``keep_posteriors=False`` drops each estimate's ``posterior`` (the fitted family, the Laplace
    factor, the particle set: what analysis beyond the marginals needs) as soon as its row is made,
    so that only one lives at a time: the table, the figure and ``Estimate.save`` read the
    marginals and ``info`` alone (``slamedu compare`` runs so).
    """
    if options is None:
        options = Options(**settings)
    elif settings:
        options = replace(options, **settings)
    known = options.association == "known"
    base.dataset(data, base.model(model), identities=known, who="compare(association='known')")
    if methods is None and not known:
        methods = registry.names_for(options.association)
    specs = [registry.get(name) for name in registry.parse_methods(methods)]
    for spec in specs:
        registry.check_association(spec, options.association)
    estimates, rows = {}, []
    if data.has_truth:
        rows.append({**metrics.dead_reckoning_summary(data), "label": "dead reckoning", "kind": "-"})
    start = start_estimate(data, model, options) if any(s.is_smoother for s in specs) else None
    for spec in specs:
        if start is not None and spec.name == options.initial:
            estimate = start  # the warm start is this filter's own run: no need to run it twice
        else:
            estimate = spec.build(model, options).run(data, initial=start if spec.is_smoother else None)
        if not keep_posteriors and estimate.posterior is not None:
            estimate = replace(estimate, posterior=None)
        estimates[spec.name] = estimate
        release_free_memory()  # the run's freed temporaries: pages back to the system before the next one
        if data.has_truth:
            rows.append({**metrics.summary(estimate, data), "method": spec.name, "label": estimate.method})
    return estimates, rows
