"""The main job: every analysis of one robot in stages, cached by a hash of their inputs, written
as one self-contained page and a JSON file.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['compare', 'estimation', 'html', 'jobs', 'nmpc', 'notebook', 'plots', 'records', 'runner', 'settings', 'stages'],
    submod_attrs={
        'compare': ['compare_reports', 'render_comparison', 'write_comparison'],
        'estimation': ['DEFAULT_IMU_DESIGN', 'estimation_stage', 'plot_estimation_error', 'error_record', 'push_consistency', 'PUSH_MONTE_CARLO'],
        'html': ['render_html', 'format_value'],
        'jobs': ['run_jobs', 'run_scenarios', 'scenario_key', 'SharedMemo'],
        'nmpc': ['nonlinear_mpc_run', 'same_schedule'],
        'notebook': ['show', 'show_replay', 'Replay'],
        'plots': ['PANEL_OF_SIGNAL', 'sweep_spec', 'run_series', 'verification_spec', 'solve_time_histogram', 'solve_time_spec', 'mpc_solve_time_spec', 'plot_stability_scan', 'plot_mode_shape'],
        'records': ['Image', 'StageOutput', 'Stage', 'StageRecord', 'ReportDisplay'],
        'runner': ['DEFAULT_LQR_DESIGN', 'DEFAULT_MPC_DESIGN', 'STAGES', 'Image', 'StageOutput', 'Stage', 'StageRecord', 'ReportSettings', 'Report', 'stage_key', 'source_fingerprint', 'run_report', 'check_same_robot', 'summarise', 'auto_workers', 'idle_cores'],
        'settings': ['DEFAULT_LQR_DESIGN', 'DEFAULT_MPC_DESIGN', 'DEFAULT_NMPC_DESIGN', 'ReportSettings'],
        'stages': ['PARAM_UNITS', 'THESIS_QUOTED', 'NOT_APPLICABLE', 'is_thesis_robot', 'model_stage', 'mobility_stage', 'checks_stage', 'scenarios_stage', 'sweep_stage', 'lqr_stage', 'mpc_stage', 'controller_figures', 'stable_intervals', 'run_scenarios'],
    },
)
