"""Batch studies: Monte Carlo and design-space studies of a task over sampled parameters, run on
a backend (in-process, process pool, Dask), streamed to disk and resumable.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['backends', 'controller_tasks', 'plots', 'results', 'robot_tasks', 'run', 'study', 'taskkind', 'tasks'],
    submod_attrs={
        'backends': ['Backend', 'InProcessBackend', 'ProcessPoolBackend', 'DaskBackend', 'BACKENDS', 'make_backend', 'default_workers', 'die_with_parent', 'check_scheduler_reachable'],
        'controller_tasks': ['lqr_design_task', 'lqr_verification_task', 'mpc_verification_task', 'LQR_DESIGN_TASK', 'LQR_VERIFICATION_TASK', 'MPC_VERIFICATION_TASK'],
        'plots': ['plot_study_histograms', 'plot_study_scatter', 'plot_failure_region', 'study_specs', 'write_study_page', 'plot_study'],
        'results': ['RecordFile', 'RECORD_STATUSES', 'summarise', 'write_summary', 'read_records', 'records_csv'],
        'robot_tasks': ['onset_speed_task', 'scenario_task', 'speed_hold_task', 'ONSET_SPEED_TASK', 'SCENARIO_TASK', 'SPEED_HOLD_TASK'],
        'run': ['SampleJob', 'StudyRun', 'evaluate_sample', 'run_study', 'jobs_for', 'check_criterion'],
        'study': ['StudyError', 'Factor', 'Sample', 'Study', 'SAMPLING_METHODS', 'DISTRIBUTIONS', 'load_study', 'study_from_dict', 'axis_value', 'sample_params'],
        'taskkind': ['REQUIRED', 'TaskKind'],
        'tasks': ['TASKS', 'ALLOWED_PLUGINS', 'ENTRY_POINT_GROUP', 'register_task', 'task_kind', 'allow_plugin'],
    },
)
