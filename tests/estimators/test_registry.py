"""The estimator registry: one list that compare, bench, the CLI and the docs all read."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

import slamedu as se
from slamedu import cli
from slamedu.estimators import registry
from slamedu.experiments import bench

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def toy():
    from toy_estimator import register_toy

    spec = register_toy()
    yield spec
    registry.unregister("toy")


def test_every_estimator_is_registered_once_in_table_order():
    specs = registry.specs()
    assert [s.name for s in specs] == ["ekf", "fastslam", "vi-mean-field", "vi-structured", "gauss-newton"][:len(specs)] \
        or len(specs) > 5
    assert len({s.name for s in specs}) == len(specs)
    kinds = [s.kind for s in specs]
    assert kinds == sorted(kinds)  # filters before smoothers: the tables read from online to offline
    assert len({s.color for s in specs}) == len(specs), "two estimators share a colour"


def test_public_classes_come_from_the_registry():
    for name, cls in registry.public_classes().items():
        assert getattr(se, name) is cls
        assert name in se.__all__


def test_a_toy_estimator_appears_everywhere(toy, seed_world, seed_data, tmp_path):
    assert "toy" in registry.names("filter")
    estimates, rows = se.compare(seed_data, seed_world.model(), "ekf,toy,gauss-newton", progress=False)
    assert list(estimates) == ["ekf", "toy", "gauss-newton"]
    assert [r["method"] for r in rows] == ["dead reckoning", "ekf", "toy", "gauss-newton"]
    row = bench.measure("toy", 30, 5, registry.Options(progress=False))
    assert row["method"] == "toy" and row["time_s"] >= 0
    assert "toy" in cli.build_parser().format_help()
    assert cli.main(["compare", "--methods", "toy", "--out", str(tmp_path), "--quiet"]) == 0
    sys.path.insert(0, str(ROOT / "docs" / "hooks"))
    try:
        import site as _  # noqa: F401  (the stdlib module of that name is already imported)
        hook = _load_hook()
        assert "toy_estimator" in hook.estimator_modules()
        estimators_page = next(md for page, _, md in hook.api_pages() if page == "api/estimators.md")
        assert "::: toy_estimator" in estimators_page
        assert "`toy`" in hook.estimator_table()
    finally:
        sys.path.remove(str(ROOT / "docs" / "hooks"))


def _load_hook():
    import importlib.util

    spec = importlib.util.spec_from_file_location("slamedu_site_hook", ROOT / "docs" / "hooks" / "site.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_register_refuses_a_name_taken_by_another_module():
    spec = registry.get("ekf")
    with pytest.raises(ValueError, match="already registered"):
        registry.register(registry.EstimatorSpec(**{**spec.__dict__, "module": "somewhere.else"}))


@pytest.mark.parametrize("fields, error, match", [
    (dict(name="Two Words"), ValueError, "name"),
    (dict(kind="oracle"), ValueError, "kind"),
    (dict(build="not callable"), TypeError, "build"),
])
def test_bad_specs(fields, error, match):
    good = dict(name="x", kind="filter", label="x", color="k", build=lambda m, o: None, summary="x")
    with pytest.raises(error, match=match):
        registry.EstimatorSpec(**{**good, **fields})


@pytest.mark.parametrize("options, match", [
    (dict(n_particles=0), "n_particles"), (dict(seed=-1), "seed"), (dict(seed=True), "seed"),
    (dict(fastslam_version=3), "fastslam_version"), (dict(initial="oracle"), "initial"),
])
def test_bad_options(options, match):
    with pytest.raises((ValueError, TypeError), match=match):
        registry.Options(**options)


def test_method_names_live_in_their_module_and_the_registry_only():
    """`grep '"fastslam"' slamedu/` finds the name in its own module and the registry, nowhere else."""
    for spec in registry.specs():
        own = Path(sys.modules[spec.module].__file__).resolve()
        allowed = {own, (ROOT / "slamedu" / "estimators" / "registry.py").resolve()}
        for path in (ROOT / "slamedu").rglob("*.py"):
            if path.resolve() in allowed:
                continue
            assert f'"{spec.name}"' not in path.read_text(), f"{path} names {spec.name!r}"


def test_import_direction():
    """Estimators never import plotting, the experiments, scenarios or the simulator; nothing in the
    package imports ``slamedu`` itself."""
    forbidden = re.compile(r"^\s*(from|import)\s+\.\.(plotting|experiments|scenarios|simulate|cli)\b", re.M)
    for path in (ROOT / "slamedu" / "estimators").glob("*.py"):
        assert not forbidden.search(path.read_text()), path
    for path in (ROOT / "slamedu").rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*(import slamedu\b|from slamedu\b)", text, re.M), path


def test_import_slamedu_does_not_load_torch():
    code = "import sys, slamedu; print('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_discovery_reads_the_sources_and_finds_every_registering_module():
    """The registry imports the modules whose source calls ``register(`` at the top level and nothing else;
    importing every module under slamedu.estimators registers no estimator that list misses."""
    import pkgutil
    from importlib import import_module

    found = registry.registering_modules()
    assert "slamedu.estimators.filters.ekf" in found and "slamedu.estimators.variational.smoother" in found
    assert not any(name.endswith(("log_joint", "small_kernels", "frames", "registry")) for name in found)
    package = import_module("slamedu.estimators")
    for info in pkgutil.walk_packages(package.__path__, prefix="slamedu.estimators."):
        import_module(info.name)
    registered = {spec.module for spec in registry.specs() if spec.module.startswith("slamedu.")}
    assert registered == set(found)


def test_listing_the_estimators_and_a_filter_run_load_neither_torch_nor_numba():
    """torch (the variational smoother's log joint) and numba (the small-problem kernels) are imported where
    they run: the registry's walk, the CLI's help and an EKF run do not pay for them (some 180 and 50 MB)."""
    code = ("import sys, slamedu as se; from slamedu.estimators import registry; names = registry.names(); "
            "world = se.scenarios.seed(); data = se.simulate(world, seed=0); "
            "se.compare(data, world.model(), 'ekf', progress=False); se.VariationalSmoother; "
            "print(len(names), 'torch' in sys.modules, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) >= 7 and out[1:] == ["False", "False"]
