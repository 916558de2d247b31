"""The site's figures, drawn from the package at build time (never hand-made images).

The docs hook (docs/hooks/site.py) calls :func:`figures` on every build, so the
home page always shows what the current code does. Run it by hand to look at them:

    .venv/bin/python docs/make_figures.py /tmp/figures
"""
from __future__ import annotations

import io
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

import slamedu as se  # noqa: E402
from slamedu import plotting  # noqa: E402


def hero() -> Figure:
    """The home page's figure: a generated circuit, the truth, the drift of dead reckoning, the rays."""
    world = se.scenarios.circuit(160, 40, seed=3, motion_std=(0.15, 0.15, 0.02))
    data = se.simulate(world, seed=3)
    fig = Figure(figsize=(10, 5.6), dpi=110, layout="constrained")
    ax = fig.add_subplot()
    plotting.plot_world(data, ax=ax, max_rays=600, legend=False,
                        title=f"{data.n_steps} steps, {data.n_landmarks} landmarks, "
                              f"{data.n_obs} range-bearing measurements")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return fig


def figures() -> dict[str, bytes]:
    """``{site path: PNG bytes}`` for every generated figure."""
    out = {}
    for name, make in (("assets/figures/hero.png", hero),):
        buffer = io.BytesIO()
        make().savefig(buffer, format="png")
        out[name] = buffer.getvalue()
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "figures")
    for name, png in figures().items():
        path = target / Path(name).name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
        print(path)
