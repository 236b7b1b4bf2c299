"""Stability assertions and pytest fixtures that pin a design in a user's own test suite.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['assertions', 'plugin'],
    submod_attrs={
        'assertions': ['FrozenLoop', 'describe_mode', 'frozen_speed_eigenvalues', 'assert_stable', 'assert_onset_between', 'assert_stable_over_speeds', 'assert_closed_loop_meets'],
        'plugin': ['thesis_params', 'prototype_params', 'lqr_cruise_config'],
    },
)
