"""The ``slamedu`` command: ``simulate``, ``compare``, ``study``, ``bench`` and ``lessons``.

``slamedu simulate`` writes a world to .npz (and a figure); ``slamedu compare`` runs every
registered estimator on one world (simulated, a saved ``.npz`` or a recorded run) and prints
the table (``make demo``); ``slamedu study`` runs them over many simulated worlds, on every core
(``--jobs``) or on a dask cluster (``--scheduler``); ``slamedu bench`` measures how their cost
scales; ``slamedu lessons DIR`` copies the lessons and their worked solutions into a folder of the
student's. Every error is one line on stderr and exit status 2, before any long computation starts.
"""
from .options import CliError
from .parser import build_parser, main

__all__ = ["CliError", "build_parser", "main"]
