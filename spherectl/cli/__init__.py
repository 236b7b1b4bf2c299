"""The ``spherectl`` command: one module per subcommand, which parses arguments, calls the library
and maps errors to one line and exit status 2. Nothing in the library imports from here.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['app', 'batch', 'check', 'common', 'design', 'export', 'identify', 'mobility', 'model', 'params', 'report', 'simulate', 'sweep'],
    submod_attrs={
        'app': ['main', 'build_parser'],
    },
)
