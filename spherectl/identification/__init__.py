"""Real robots (issue 15): measured logs read through a TOML column mapping, grey-box identification
of the model parameters and initial states by Gauss-Newton multiple shooting with exact CasADi
Jacobians, and validation of a parameter set on other logs.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['logs', 'output', 'problem', 'sensitivity', 'solve', 'study'],
    submod_attrs={
        'logs': ['SIGNALS', 'TIME_UNITS', 'SignalMap', 'ReleaseDetector', 'LogMapping', 'Log', 'Segment', 'load_log_mapping', 'read_log', 'detect_releases', 'resample'],
        'output': ['write_identification', 'plot_fit', 'validate'],
        'problem': ['SegmentData', 'FreeParameter', 'Problem', 'interval_function'],
        'sensitivity': ['sensitivity_residual', 'supports_sensitivities', 'BoundResidual', 'levenberg_marquardt'],
        'solve': ['Identification', 'identify', 'fit_percent', 'covariance', 'assemble_result', 'residual_function'],
        'study': ['Study', 'load_study', 'build_problem', 'EXPERIMENT_CHARTS', 'model_for'],
    },
)
