"""The one list of estimators: each estimator module registers itself here.

An estimator module ends with a call such as::

    register(EstimatorSpec(
        name="ekf", kind="filter", label="EKF-SLAM", color="tab:blue", order=10,
        summary="the joint Gaussian filter",
        build=lambda model, options: EKFSLAM(model, progress=options.progress),
    ))

and everything that lists estimators iterates over :func:`specs`: ``se.compare``,
``se.bench``, the command line's choices and help, the package's public names, the
docs' API pages and the home page's table. Adding an estimator is one module (plus its
theory page and its test file); nothing else names it.

Modules are found by reading the sources of the :mod:`slamedu.estimators` package and its rooms
(``filters/``, ``smoothers/``, ``variational/``): the first call of :func:`specs` imports every module
that calls ``register(`` at its top level, and nothing else (:func:`registering_modules`). An estimator
module imports what it needs to *run* (torch, numba) where it runs, so that listing the estimators, or
a ``compare`` of the filters only, does not load them.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Callable

from ..association import STRATEGIES
from ..validation import choice, positive_int

KINDS = ("filter", "smoother")
INITIALS = ("ekf", "fastslam", "dead-reckoning", "grown")
FASTSLAM_VERSIONS = (1, 2)


@dataclass(frozen=True)
class Options:
    """The settings shared by every estimator that ``compare`` and ``bench`` build.

    n_particles : FastSLAM's number of particles.
    fastslam_version : 1 (proposal from the motion model) or 2 (the proposal that uses the
        step's measurements; the default). Over 20 worlds of each regime the lessons use
        (``benchmarks/fastslam_versions.py``, lesson 4), 2.0's median pose error is well below
        1.0's where 1.0's ESS collapses (the seed world, with its own model or the matched one;
        a sensor much more precise than the motion; lesson 6's circuit; the default circuit) and
        the two tie on lesson 4's circuit, where 1.0 keeps tens of particles alive; on MR.CLAM 6,
        robot 2, 2.0 is ahead too. Nowhere is 2.0 clearly behind, so it is the default.
    seed : the seed of every random choice.
    progress : tqdm progress bars.
    initial : where the smoothers start: ``"ekf"`` (an EKF-SLAM estimate of the same data, its
        time not counted), ``"fastslam"`` (FastSLAM's, with these options) or ``"dead-reckoning"``.
        With unknown association the smoothers re-associate (by the strategy asked for) from that
        filter's associations and map; FastSLAM, which has no JCBB, then runs its own per-particle
        rule. On MR.CLAM 6 without barcodes, re-associating by JCBB from FastSLAM's answer gives
        Gauss-Newton an ATE 1.6x its known-association run's on robot 2, against 4.7x from
        EKF-SLAM's (robot 3: 5.4x against 8.4x; ``slamedu compare --dataset mrclam6:2 --association
        jcbb --initial fastslam --methods gauss-newton --particles 100``). ``"grown"`` (unknown association
        only): no filter's commitments; Gauss-Newton grows its own start stretch by stretch and aligns each
        re-acquisition after a gap to the map before associating it
        (:mod:`~slamedu.estimators.smoothers.grown_association`): on MR.CLAM 6 without barcodes Gauss-Newton's
        ATE 1.21x its known-association run's on robot 2 and 1.06x on robot 3 (settings chosen on these two
        runs), in 3-5 minutes (``--initial grown``); between gaps it tracks less well than a filter (one of
        four simulated 1000-step circuits lost at a loop closure), so it is not the default.
    association : ``"known"`` (the dataset's ``obs_landmark``), ``"nn"`` or ``"jcbb"`` (the estimator
        decides who is who: only the estimators whose spec lists it in ``associations``).
    incremental : started from dead reckoning, the smoothers build their start stretch by stretch, this
        many steps at a time (their ``incremental``; None: raw dead reckoning). On a circuit of M = 1000
        (a lap of some 390 steps) 400 leaves Gauss-Newton unconverged after 100 iterations at T = 1000;
        100 converges in 6 there but takes 63 at T = 10,000, 50 converged in 10 (``benchmarks/bench_linear_t.py
        --full`` uses 50); on Gauss-Newton's long-run path (its ``long_run``: the gauge step and the first
        1600 steps solved whole) 3 at T = 10,000 and at 10^5.
    """

    n_particles: int = 200
    fastslam_version: int = 2
    seed: int = 0
    progress: bool = True
    initial: str = "ekf"
    association: str = "known"
    incremental: int | None = 400

    def __post_init__(self):
        positive_int("n_particles", self.n_particles)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed!r}")
        choice("fastslam_version", self.fastslam_version, FASTSLAM_VERSIONS)
        if self.incremental is not None:
            positive_int("incremental", self.incremental)
        choice("initial", self.initial, INITIALS)
        choice("association", self.association, STRATEGIES)
        if self.initial == "grown" and self.association == "known":
            raise ValueError("initial: 'grown' is a start for unknown association (it associates the returns itself); "
                             "give association='nn' or 'jcbb', or initial='ekf'")


@dataclass(frozen=True)
class EstimatorSpec:
    """What ``compare``, ``bench``, the CLI and the docs need to know about one estimator.

    name : the key on the command line and in tables (``"ekf"``); lower case, no spaces.
    kind : ``"filter"`` (``poses[t]`` uses the data up to t) or ``"smoother"`` (all of it).
    label : what the result is called in tables and figures (``"EKF-SLAM"``).
    color : its matplotlib colour in every figure.
    build : ``build(model, options) -> estimator``; the estimator has ``run(data, initial=None)``.
    summary : one line for the CLI's help and the home page's table.
    order : where it stands in tables (filters first, the reference smoother last).
    associations : the ``Options.association`` strategies it takes (``("known",)``: it needs the
        dataset's identities).
    public_name : the class exported as ``se.<public_name>`` (None: not exported, e.g. a
        second configuration of a class already exported).
    theory : its page on the site, relative to ``docs/`` (``"theory/ekf.md"``), listed under Theory.
    module : the module that registered it (filled in by :func:`register`).
    """

    name: str
    kind: str
    label: str
    color: str
    build: Callable
    summary: str
    order: int = 100
    public_name: str | None = None
    theory: str | None = None
    module: str = ""
    associations: tuple = ("known",)

    def __post_init__(self):
        if not self.name or self.name != self.name.strip().lower() or " " in self.name or "," in self.name:
            raise ValueError(f"name: expected a lower-case key without spaces or commas, got {self.name!r}")
        choice("kind", self.kind, KINDS)
        for strategy in self.associations:
            choice("associations", strategy, STRATEGIES)
        if not callable(self.build):
            raise TypeError(f"build: expected a callable build(model, options), got {type(self.build).__name__}")

    @property
    def is_smoother(self) -> bool:
        return self.kind == "smoother"


_SPECS: dict[str, EstimatorSpec] = {}
_DISCOVERED = False


def register(spec: EstimatorSpec, module: str | None = None) -> EstimatorSpec:
    """Add ``spec`` to the registry (an estimator module calls this at import); returns it.

    Registering the same name again from the same module replaces it (a module reloaded);
    from another module it is an error.
    """
    if not isinstance(spec, EstimatorSpec):
        raise TypeError(f"spec: expected an EstimatorSpec, got {type(spec).__name__}")
    module = module or spec.module or _caller_module()
    old = _SPECS.get(spec.name)
    if old is not None and old.module != module:
        raise ValueError(f"name: {spec.name!r} is already registered by {old.module}")
    spec = EstimatorSpec(**{**spec.__dict__, "module": module})
    _SPECS[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove ``name`` (for tests that register a toy estimator)."""
    _SPECS.pop(name, None)


def _caller_module() -> str:
    import inspect

    frame = inspect.currentframe().f_back.f_back
    return frame.f_globals.get("__name__", "")


#: A module registers an estimator by a call of :func:`register` at its top level, at the start of a line.
_REGISTERS = re.compile(r"^register\(", re.MULTILINE)


def registering_modules() -> list[str]:
    """The modules under :mod:`slamedu.estimators` that call :func:`register` at their top level, found by
    reading their source, not by importing them: the walk imports no package or helper module, so that
    the registry lists every estimator without loading torch (for the variational smoother's log joint)
    or numba (for the small-problem kernels), which only the estimators that use them import, when run."""
    root = Path(__file__).resolve().parent
    found = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if any(part.startswith("_") for part in parts) or "__pycache__" in path.parts:
            continue
        if _REGISTERS.search(path.read_text(encoding="utf-8")):
            found.append(".".join(("slamedu", "estimators") + parts))
    return found


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    for name in registering_modules():
        import_module(name)


def specs(kind: str | None = None) -> list[EstimatorSpec]:
    """Every registered estimator (of ``kind``, if given), in table order."""
    _discover()
    chosen = [s for s in _SPECS.values() if kind is None or s.kind == choice("kind", kind, KINDS)]
    return sorted(chosen, key=lambda s: (s.order, s.name))


def names(kind: str | None = None) -> list[str]:
    """The registered names, in table order."""
    return [s.name for s in specs(kind)]


def get(name: str) -> EstimatorSpec:
    """The spec registered as ``name``; a clear error naming the choices otherwise."""
    _discover()
    if name not in _SPECS:
        raise ValueError(f"methods: unknown method {name!r}, expected one of {', '.join(names())}")
    return _SPECS[name]


def parse_methods(methods) -> list[str]:
    """``"ekf,fastslam"`` or a list, checked against the registry; ``"all"`` or None for every one."""
    if methods is None or methods == "all":
        return names()
    if isinstance(methods, str):
        chosen = [m.strip() for m in methods.split(",")]
    else:
        try:
            chosen = list(methods)
        except TypeError:
            raise TypeError(f"methods: expected a comma-separated string or a list of names, got {methods!r}") from None
    unknown = [m for m in chosen if not isinstance(m, str) or m not in names()]
    if unknown or not chosen or "" in chosen:
        raise ValueError(f"methods: unknown method(s) {unknown or chosen}, expected a comma-separated "
                         f"subset of {', '.join(names())}")
    return list(dict.fromkeys(chosen))


def public_classes() -> dict[str, type]:
    """``{public_name: class}`` of every estimator exported as ``se.<name>``."""
    classes = {}
    for spec in specs():
        if spec.public_name:
            classes[spec.public_name] = getattr(import_module(spec.module), spec.public_name)
    return classes


def build(name: str, model, options: Options = Options()):
    """The estimator registered as ``name``, configured from ``options``."""
    if not isinstance(options, Options):
        raise TypeError(f"options: expected registry.Options, got {type(options).__name__}")
    spec = get(name)
    check_association(spec, options.association)
    return spec.build(model, options)


def names_for(association: str) -> list[str]:
    """The registered names (table order) of the estimators that take ``association``."""
    choice("association", association, STRATEGIES)
    return [s.name for s in specs() if association in s.associations]


def check_association(spec: EstimatorSpec, association: str) -> None:
    """Raise, naming the option and the estimators that take it, if ``spec`` does not take ``association``."""
    if association not in spec.associations:
        takes = ("needs known association" if spec.associations == ("known",)
                 else f"takes association in {spec.associations}")
        raise ValueError(f"association: {spec.name} ({spec.label}) {takes}, not {association!r}; "
                         f"with association={association!r} use {', '.join(names_for(association))}")
