"""Steady motions (straight rolling, steady turns), linearisation about them, batched compiled
evaluation, and eigenvalue sweeps over speed and parameters with mode tracking.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['axes', 'batched', 'linearisation', 'steady', 'sweep'],
    submod_attrs={
        'axes': ['SWEEP_TILT_MODES', 'PARAMETER_AXES', 'apply_parameter', 'check_axis_name', 'axis_meaning', 'axis_label'],
        'batched': ['BatchModel', 'batch_model'],
        'linearisation': ['LinearModel', 'linearise', 'CYCLIC_STATES', 'reduced_indices'],
        'steady': ['OperatingPoint', 'SteadyMotionError', 'NotAnEquilibriumError', 'TILT_MODES', 'straight_rolling', 'steady_turn', 'require_axisymmetric', 'max_straight_speed'],
        'sweep': ['Onset', 'SpeedSweep', 'ParameterSweep', 'speed_sweep', 'parameter_sweep', 'growth_rate', 'NEUTRAL_TOL', 'ONSET_XTOL'],
    },
)
