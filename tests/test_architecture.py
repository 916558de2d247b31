"""The layout as a newcomer reads it: imports go one way, rooms keep to themselves.

Every ``import`` of every module in the package (lazy ones inside functions included) is read
with :mod:`ast`, resolved to the package's own modules, and checked: no module imports itself
through others (no circle), the lower rooms never import the higher ones, and no module takes
another module's private (underscored) names.
"""
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "slamedu"
sys.path.insert(0, str(PACKAGE.parent / "tools"))
import layout  # noqa: E402  (tools/layout.py: the import graph the site's picture draws)

MODULES = layout.modules()
GRAPH = layout.module_graph()


def imports(name: str):
    return layout.imports(name, MODULES)


def reaches(start: str, goal: str) -> list:
    """A path of imports from ``start`` to ``goal`` (empty if none)."""
    stack, seen = [(start, [start])], set()
    while stack:
        node, path = stack.pop()
        for nxt in GRAPH[node]:
            if nxt == goal:
                return path + [nxt]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, path + [nxt]))
    return []


def test_no_module_imports_itself_through_others():
    """No import circle: a package's face (``__init__``) may import its rooms, so faces are left out as
    starting points, but no room reaches back to itself."""
    circles = [reaches(name, name) for name in MODULES if not MODULES[name].name == "__init__.py"]
    circles = [c for c in circles if c and not any(MODULES[m].name == "__init__.py" for m in c[1:-1])]
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


# (room, rooms it must never import)
NEVER = [
    ("slamedu.geometry", ["slamedu.models", "slamedu.data", "slamedu.estimators", "slamedu.linalg"]),
    ("slamedu.validation", ["slamedu.models", "slamedu.data", "slamedu.estimators", "slamedu.linalg"]),
    ("slamedu.models", ["slamedu.data", "slamedu.estimators", "slamedu.simulate", "slamedu.scenarios"]),
    ("slamedu.linalg", ["slamedu.estimators", "slamedu.models", "slamedu.data", "slamedu.factors"]),
    ("slamedu.estimators", ["slamedu.plotting", "slamedu.experiments", "slamedu.cli", "slamedu.exercises",
                            "slamedu.interactive"]),
    ("slamedu.estimators.filters", ["slamedu.estimators.smoothers", "slamedu.estimators.variational",
                                    "slamedu.estimators.sampling"]),
    ("slamedu.estimators.smoothers", ["slamedu.estimators.filters", "slamedu.estimators.variational",
                                      "slamedu.estimators.sampling"]),
    ("slamedu.estimators.variational", ["slamedu.estimators.filters", "slamedu.estimators.smoothers.gauss_newton",
                                        "slamedu.estimators.smoothers.fixed_lag", "slamedu.estimators.sampling"]),
    ("slamedu.estimators.sampling", ["slamedu.estimators.filters", "slamedu.estimators.variational",
                                     "slamedu.estimators.smoothers.fixed_lag"]),
    ("slamedu.estimators.base", ["slamedu.estimators.filters", "slamedu.estimators.smoothers",
                                 "slamedu.estimators.variational"]),
    ("slamedu.estimators.results", ["slamedu.estimators.filters", "slamedu.estimators.smoothers",
                                    "slamedu.estimators.variational"]),
    ("slamedu.estimators.posteriors", ["slamedu.estimators.filters", "slamedu.estimators.smoothers",
                                       "slamedu.estimators.variational"]),
    ("slamedu.simulate", ["slamedu.estimators"]),
    ("slamedu.association", ["slamedu.estimators", "slamedu.data", "slamedu.simulate", "slamedu.scenarios",
                             "slamedu.metrics", "slamedu.experiments", "slamedu.plotting", "slamedu.cli"]),
]


def inside(module: str, room: str) -> bool:
    return module == room or module.startswith(room + ".")


@pytest.mark.parametrize("room, forbidden", NEVER, ids=[room for room, _ in NEVER])
def test_lower_rooms_never_import_higher_ones(room, forbidden):
    broken = [(m, t) for m in MODULES if inside(m, room) for t in GRAPH[m] if any(inside(t, f) for f in forbidden)]
    assert not broken, "\n".join(f"{m} imports {t}" for m, t in broken)


def test_no_module_takes_another_modules_private_names():
    taken = [(name, target, n) for name in MODULES for target, names in imports(name) if target != name
             for n in names if n.startswith("_") and n != "__version__"]
    assert not taken, "\n".join(f"{m} imports {n} from {t}" for m, t, n in taken)


def test_each_room_is_a_folder_of_its_own():
    """The estimators' folder holds its shared pieces and one folder per family; the solver core is its own."""
    estimators = PACKAGE / "estimators"
    loose = sorted(p.name for p in estimators.glob("*.py"))
    assert loose == ["__init__.py", "base.py", "posteriors.py", "registry.py", "results.py"]
    assert {p.name for p in estimators.iterdir() if p.is_dir() and not p.name.startswith("__")} == \
        {"filters", "smoothers", "variational", "sampling"}
    assert (PACKAGE / "linalg" / "structure.py").exists()


def test_the_layout_page_describes_exactly_the_rooms_of_the_tree():
    """docs/layout.md has one paragraph per room the picture draws (tools/layout.py), and no other;
    the rooms' floors exist (no circle between rooms)."""
    import re

    rooms = layout.rooms()
    layout.floors(rooms)  # raises on a circle
    page = (PACKAGE.parent / "docs" / "layout.md").read_text()
    described = {name.rstrip("/").removesuffix(".py") for name in re.findall(r"^\*\*`([^`]+)`\*\*", page, re.M)}
    assert described == set(rooms), (f"rooms without a paragraph: {sorted(set(rooms) - described)}; "
                                     f"paragraphs without a room: {sorted(described - set(rooms))}")


def test_every_test_file_has_a_name_of_its_own():
    """The test tree mirrors the package, but pytest imports test files by their base name (the
    tests are not a package): two ``test_ekf.py`` in two folders stop the collection of the second."""
    names = {}
    for path in sorted((PACKAGE.parent / "tests").rglob("test_*.py")):
        names.setdefault(path.name, []).append(str(path.relative_to(PACKAGE.parent)))
    assert {name: paths for name, paths in names.items() if len(paths) > 1} == {}
