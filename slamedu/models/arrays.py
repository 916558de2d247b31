"""numpy or torch: the models' formulas are written once and evaluated by both libraries.

:func:`prepare` converts a call's arguments into one namespace (numpy, or torch when any
argument is a tensor); :func:`stack_matrix` builds a batch of small matrices (Jacobians) from
their entries.
"""
from __future__ import annotations

import numpy as np

from ..geometry import array_namespace


def prepare(*arrays):
    """``(xp, arrays)``: the namespace, and every argument converted into it.

    numpy arguments next to a tensor become tensors of that tensor's dtype and
    device, so a torch caller may pass constant numpy controls.
    """
    xp = array_namespace(*arrays)
    if xp is np:
        return np, [np.asarray(a, dtype=float) for a in arrays]
    like = next(a for a in arrays if type(a).__module__.startswith("torch"))
    return xp, [xp.as_tensor(a, dtype=like.dtype, device=like.device) for a in arrays]


def stack_matrix(rows, xp):
    """Stack a nested list of arrays into ``(..., n_rows, n_cols)``, broadcasting entries."""
    if xp is np:  # one allocation, filled in place: the filters call this once per measurement
        entries = [entry if type(entry) is np.ndarray else np.asarray(entry) for row in rows for entry in row]
        shapes, dtypes = {e.shape for e in entries}, {e.dtype for e in entries}
        shape = shapes.pop() if len(shapes) == 1 else np.broadcast_shapes(*(e.shape for e in entries))
        dtype = dtypes.pop() if len(dtypes) == 1 else np.result_type(*entries)
        out = np.empty(shape + (len(rows), len(rows[0])), dtype=dtype)
        for i, row in enumerate(rows):
            for j, entry in enumerate(row):
                out[..., i, j] = entry
        return out
    flat = [entry for row in rows for entry in row]
    flat = list(np.broadcast_arrays(*flat)) if xp is np else list(xp.broadcast_tensors(*flat))
    n_cols = len(rows[0])
    stacked = [xp.stack(flat[i : i + n_cols], -1) for i in range(0, len(flat), n_cols)]
    return xp.stack(stacked, -2)
