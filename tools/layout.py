"""The package's layout as rooms and arrows, read from the code's own imports.

A *room* is a sub-package folder (``slamedu/linalg``, ``slamedu/estimators/filters``, ...) or a
top-level module (``slamedu/models.py``); the estimators' shared files (``base``, ``registry``,
``results``, ``posteriors``) are one room, ``estimators``. An arrow A -> B says some module of A
imports some module of B (lazy imports inside functions included); the picture leaves out the arrows
that a longer way implies (A -> C when A -> B -> C), which keeps it readable. The site's page "The house"
(``docs/layout.md``) draws this picture on every build, and ``tests/test_architecture.py`` checks
that the page describes exactly these rooms and that the arrows go one way.

    .venv/bin/python tools/layout.py /tmp/layout.png      # draw it
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "slamedu"
#: Sub-packages drawn as one room each (the rest of a package's files are the package's own room).
ROOM_FOLDERS = ("estimators/filters", "estimators/smoothers", "estimators/variational", "estimators/sampling")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str, known: dict[str, Path]) -> list[tuple[str, list[str]]]:
    """``[(imported module, [names taken from it])]``: every import statement of module ``name``."""
    path = known[name]
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(alias.name, []) for alias in node.names if alias.name.startswith("slamedu")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("slamedu"):
                continue
            names = [alias.name for alias in node.names]
            found += [(f"{target}.{n}", []) for n in names if f"{target}.{n}" in known]
            found.append((target, [n for n in names if f"{target}.{n}" not in known]))
    return found


def module_graph() -> dict[str, list[str]]:
    """``{module: [the package's modules it imports]}``."""
    known = modules()
    return {name: sorted({t for t, _ in imports(name, known) if t in known and t != name}) for name in known}


def room_of(module: str) -> str:
    """The room a module stands in: ``"linalg"``, ``"estimators/filters"``, ``"models"``, ..."""
    parts = module.split(".")[1:]
    if not parts:
        return "__init__"
    path = "/".join(parts)
    for folder in ROOM_FOLDERS:
        if path == folder or path.startswith(folder + "/"):
            return folder
    return parts[0]


def rooms() -> dict[str, set[str]]:
    """``{room: {rooms it imports}}``, the package's face (``slamedu/__init__.py``) left out."""
    graph = module_graph()
    out = {room_of(m): set() for m in graph if room_of(m) != "__init__"}
    for module, targets in graph.items():
        room = room_of(module)
        if room == "__init__":
            continue
        out[room] |= {room_of(t) for t in targets if room_of(t) not in (room, "__init__")}
    return out


def floors(graph: dict[str, set[str]]) -> dict[str, int]:
    """Each room's floor: 0 for a room that imports no other, else one above the highest it imports."""
    floor: dict[str, int] = {}

    def height(room, path=()):
        if room in path:
            raise ValueError("rooms import each other in a circle: " + " -> ".join(path + (room,)))
        if room not in floor:
            floor[room] = 1 + max((height(t, path + (room,)) for t in graph[room]), default=-1)
        return floor[room]

    for room in graph:
        height(room)
    return floor


def reduced(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The arrows no longer way implies (the transitive reduction): A -> C is left out when A -> B -> ... -> C."""
    def below(room, seen=None):
        seen = set() if seen is None else seen
        for t in graph[room]:
            if t not in seen:
                seen.add(t)
                below(t, seen)
        return seen

    return {room: {t for t in targets if not any(t in below(u) for u in targets if u != t)}
            for room, targets in graph.items()}


def draw(path=None):
    """The rooms on their floors with their arrows; saved to ``path`` (PNG) if given; returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    graph = rooms()
    floor = floors(graph)
    levels: dict[int, list[str]] = {}
    for room in sorted(graph, key=lambda r: (floor[r], r)):
        levels.setdefault(floor[room], []).append(room)
    width = max(len(v) for v in levels.values())
    fig = Figure(figsize=(11, 0.75 * (max(levels) + 1) + 0.6), layout="constrained")
    ax = fig.add_subplot()
    place = {}
    for level, names in levels.items():
        for i, room in enumerate(names):
            place[room] = ((i + 0.5) * width / len(names), level)
    family = {"estimators": "#c6dbef", "estimators/filters": "#9ecae1", "estimators/smoothers": "#a1d99b",
              "estimators/variational": "#fdae6b", "estimators/sampling": "#fdd0a2", "linalg": "#dadaeb"}
    for source, targets in reduced(graph).items():
        for target in targets:
            (x0, y0), (x1, y1) = place[source], place[target]
            ax.add_patch(FancyArrowPatch((x0, y0 - 0.2), (x1, y1 + 0.2), arrowstyle="-|>", mutation_scale=9,
                                         color="0.55", lw=0.6, alpha=0.7, shrinkA=2, shrinkB=2))
    for room, (x, y) in place.items():
        label = room + ("/" if (PACKAGE / room).is_dir() else ".py")
        ax.add_patch(FancyBboxPatch((x - 0.46, y - 0.2), 0.92, 0.4, boxstyle="round,pad=0.02",
                                    facecolor=family.get(room, "#f0f0f0"), edgecolor="0.3", lw=0.8, zorder=3))
        ax.text(x, y, label, ha="center", va="center", fontsize=7.5, zorder=4)
    ax.set_xlim(-0.1, width + 0.1)
    ax.set_ylim(-0.5, max(levels) + 0.5)
    ax.set_yticks(range(max(levels) + 1), [f"floor {k}" for k in range(max(levels) + 1)], fontsize=8)
    ax.set_xticks([])
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    ax.set_title("slamedu's rooms: an arrow is an import, always down (those a longer way implies are not drawn)",
                 fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=130)
    return fig


if __name__ == "__main__":
    draw(sys.argv[1] if len(sys.argv) > 1 else "layout.png")
    print("\n".join(f"{room}: {', '.join(sorted(t)) or '-'}" for room, t in sorted(rooms().items())))
