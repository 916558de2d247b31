"""Build slamedu/datasets/mrclam6.npz, the bundled form of MR.CLAM dataset 6, robots 2 and 3.

    .venv/bin/python tools/bundle_mrclam.py [/work/shared/data/mrclam6]

The published files are read with :func:`slamedu.datasets.mrclam.read_raw` and stored quantised
to the resolution they are published with (times, speeds, turn rates, ranges and bearings to
1e-3, Vicon headings to 1e-4), the Vicon positions to 1e-5 m (10 micrometres; published with
8 decimals), as delta-encoded integers in a compressed ``.npz``: every binned step and
measurement is the one the raw files give (tests/test_datasets.py checks this when the raw files
are at hand). Source: Leung, Halpern, Barfoot and Liu, IJRR 30(8), 2011.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from slamedu.datasets import bundle  # noqa: E402
from slamedu.datasets.mrclam import read_raw  # noqa: E402

ROBOTS = (2, 3)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else ROOT.parent / "shared" / "data" / "mrclam6"
    if not folder.is_dir():
        folder = Path("/work/shared/data/mrclam6")
    arrays = {}
    for robot in ROBOTS:
        arrays.update(bundle.encode(read_raw(folder, robot), prefix=f"robot{robot}_"))
    out = ROOT / "slamedu" / "datasets" / "mrclam6.npz"
    np.savez_compressed(out, robots=np.array(ROBOTS), **arrays)
    print(f"wrote {out.relative_to(ROOT)}: {out.stat().st_size / 1e6:.2f} MB")
    for robot in ROBOTS:
        raw, back = read_raw(folder, robot), bundle.decode(np.load(out), prefix=f"robot{robot}_")
        for key in raw:
            print(f"  robot {robot} {key:13s} rows {len(raw[key]):6d}  largest change {np.abs(raw[key] - back[key]).max():.2e}")


if __name__ == "__main__":
    main()
