"""The main job: every analysis of one robot in stages, cached by a hash of their inputs, written
as one self-contained page and a JSON file.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['estimation', 'html', 'records', 'runner', 'settings', 'stages'],
    submod_attrs={
        'estimation': ['DEFAULT_IMU_DESIGN', 'estimation_stage', 'plot_estimation_error'],
        'html': ['render_html', 'format_value'],
        'records': ['Image', 'StageOutput', 'Stage', 'StageRecord'],
        'runner': ['DEFAULT_LQR_DESIGN', 'DEFAULT_MPC_DESIGN', 'STAGES', 'Image', 'StageOutput', 'Stage', 'StageRecord', 'ReportSettings', 'Report', 'stage_key', 'source_fingerprint', 'run_report', 'summarise'],
        'settings': ['DEFAULT_LQR_DESIGN', 'DEFAULT_MPC_DESIGN', 'ReportSettings'],
        'stages': ['PARAM_UNITS', 'model_stage', 'mobility_stage', 'checks_stage', 'scenarios_stage', 'sweep_stage', 'lqr_stage', 'mpc_stage', 'controller_figures', 'stable_intervals'],
    },
)
