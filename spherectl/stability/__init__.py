"""Steady motions (straight rolling, steady turns), linearisation about them, batched compiled
evaluation, eigenvalue sweeps over speed (sweep) and onset maps over parameters (onset_map), with
mode tracking and labels (modes) and onset speeds (onset).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['axes', 'batched', 'linearisation', 'modes', 'onset', 'onset_map', 'rolling_batch', 'steady', 'sweep'],
    submod_attrs={
        'axes': ['SWEEP_TILT_MODES', 'PARAMETER_AXES', 'apply_parameter', 'check_axis_name', 'axis_meaning', 'axis_label'],
        'batched': ['BatchModel', 'batch_model'],
        'linearisation': ['LinearModel', 'linearise', 'CYCLIC_STATES', 'reduced_indices'],
        'modes': ['NEUTRAL_TOL', 'non_neutral_real', 'largest_growth', 'track_modes', 'label_modes', 'conjugate_tracks', 'eigenvector_shape'],
        'onset': ['ONSET_XTOL', 'Onset', 'growth_rate', 'check_sweep_mode', 'check_speeds', 'onset_roots', 'crossing_labels'],
        'onset_map': ['ParameterSweep', 'parameter_sweep'],
        'rolling_batch': ['straight_rolling_batch', 'reduced_jacobians', 'reduced_state_names', 'growth_at'],
        'steady': ['OperatingPoint', 'SteadyMotionError', 'NotAnEquilibriumError', 'TILT_MODES', 'straight_rolling', 'steady_turn', 'require_axisymmetric', 'max_straight_speed'],
        'sweep': ['SpeedSweep', 'speed_sweep'],
    },
)
