"""``python -m slamedu.cli``: the same as the ``slamedu`` command."""
import sys

from .parser import main

sys.exit(main())
