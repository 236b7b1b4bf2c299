"""The batch studies' backends: :mod:`spherectl.backends` (moved to the base layer, so that the report runs its
stages on the same pool), under their old import path."""

from ..backends import (BACKENDS, Backend, DaskBackend, InProcessBackend, ProcessPoolBackend,
                        check_scheduler_reachable, default_workers, die_with_parent, make_backend)

__all__ = ["Backend", "InProcessBackend", "ProcessPoolBackend", "DaskBackend", "BACKENDS", "make_backend",
           "default_workers", "die_with_parent", "check_scheduler_reachable"]
