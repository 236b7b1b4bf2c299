"""``python -m spherectl.cli``: the ``spherectl`` command (as ``python -m spherectl``)."""

import sys

from .app import main

__all__: list[str] = []

sys.exit(main())
