"""spherectl: dynamics, stability analysis and control design of pendulum-driven spherical robots.

The package is layered; each layer imports only from the ones below it (enforced by import-linter,
``tests/test_architecture.py``)::

    cli                     the ``spherectl`` command, one module per subcommand
    report | studies | export   the main job (staged, cached page) | batch studies (Monte Carlo, design
                            space) | a design as a C99 library for the robot's microcontroller
    testing                 pytest assertions and fixtures that pin a design
    control | mobility      LQR, gain schedule, MPC, verification | mobility limits, CMGs, step climbs
    interop                 the model and the gain schedule as python-control systems
    stability               steady motions, linearisation, eigenvalue sweeps
    simulation              simulator, controllers' interface, trajectories, scenarios, thesis checks
    model                   parameters, equations of motion (Kane, Lagrange), charts, code generation
    exceptions, fileio (atomic writes, the JSON conventions), figures, progress, _version

Every public name is re-exported here and imported on first use, so ``import spherectl`` is cheap.
"""

import importlib

import lazy_loader as _lazy

from ._version import __version__  # noqa: F401  (the package face)

_SUBPACKAGES = ["cli", "control", "export", "interop", "mobility", "model", "report", "simulation", "stability",
                "studies", "testing", "exceptions", "fileio", "figures", "progress"]

_EXPORTS = {
    'model.charts': ['CHARTS', 'PhysicalState', 'Variable'],
    'exceptions': ['ModelSpecError', 'ParameterError', 'SimulationError'],
    'model.sphere': ['ERRATA', 'JOINT_MODES', 'ModelSpec', 'SphereModel', 'build_model'],
    'model.params': ['PARAM_NAMES', 'PARAM_UNITS', 'PRESETS', 'RobotParams', 'load_params', 'preset', 'save_params'],
    'interop.nlsys': ['MEASURED_SIGNALS', 'to_nlsys'],
    'interop.statefbk': ['closed_loop', 'schedule_reference', 'schedule_statefbk'],
    'stability.linearisation': ['CYCLIC_STATES', 'LinearModel', 'linearise'],
    'stability.steady': ['TILT_MODES', 'NotAnEquilibriumError', 'OperatingPoint', 'SteadyMotionError', 'max_straight_speed', 'steady_turn', 'straight_rolling'],
    'stability.modes': ['NEUTRAL_TOL'],
    'stability.onset': ['Onset', 'growth_rate'],
    'stability.onset_map': ['ParameterSweep', 'parameter_sweep'],
    'stability.sweep': ['SpeedSweep', 'speed_sweep'],
    'stability.axes': ['PARAMETER_AXES', 'apply_parameter'],
    'simulation.animation': ['animate'],
    'simulation.controller': ['Controller', 'SpeedHoldPD'],
    'simulation.initial': ['InitialCondition'],
    'simulation.scenarios': ['Figure', 'Scenario', 'ScenarioError', 'ScenarioResult', 'load_scenario', 'run_scenario'],
    'simulation.simulator': ['SimulationOptions', 'Simulator'],
    'simulation.trajectory': ['SIGNALS', 'Event', 'Trajectory', 'load_trajectory'],
    'mobility.climbanim': ['animate_climb', 'draw_climb_frame', 'plot_climb_snapshots'],
    'mobility.cmg': ['CMGPair', 'CMGPower', 'THESIS_CMG_FIGURES', 'flywheel_energy', 'flywheel_momentum', 'pair_gimbal_rate_for_torque', 'pair_momentum', 'pair_output_torque', 'pair_power', 'precession_torque', 'prototype_cmg', 'prototype_cmg_figures', 'rpm_to_rad_per_s', 'tilt_rate_for_torque'],
    'mobility.limits': ['MobilityLimits', 'cap_centroid_depth', 'cap_height_for_displacement', 'max_incline', 'max_step_from_rest', 'mobility_limits', 'plot_limit_geometry', 'plot_mobility_limits', 'usable_volume_fraction'],
    'fileio': ['write_json_atomic'],
    'mobility.report': ['THESIS_MOBILITY_FIGURES', 'MobilityReport', 'mobility_report', 'write_mobility_outputs'],
    'mobility.climbmodel': ['StepClimbSetup', 'cmg_climb_setup', 'static_friction_bound'],
    'mobility.stepclimb': ['OUTCOMES', 'StepClimbResult', 'max_climbable_step', 'simulate_step_climb'],
    'studies.backends': ['BACKENDS', 'Backend', 'DaskBackend', 'InProcessBackend', 'ProcessPoolBackend', 'make_backend'],
    'studies.study': ['DISTRIBUTIONS', 'SAMPLING_METHODS', 'Factor', 'Sample', 'Study', 'StudyError', 'axis_value', 'load_study', 'study_from_dict'],
    'studies.results': ['RecordFile', 'read_records', 'summarise'],
    'studies.plots': ['plot_study'],
    'studies.run': ['SampleJob', 'StudyRun', 'evaluate_sample', 'run_study'],
    'studies.taskkind': ['TaskKind'],
    'studies.tasks': ['TASKS', 'register_task'],
    'control.lqr': ['DESIGN_INPUTS', 'DESIGN_STATES', 'AugmentedModel', 'LqrDesign', 'LqrWeights', 'augmented_model', 'continuous_lqr', 'design_lqr', 'discrete_gain', 'discrete_lqr', 'turn_trim_slopes'],
    'control.lqr_config': ['LqrConfig', 'load_lqr_config'],
    'control.schedule': ['FrozenCheck', 'GainSchedule', 'ScheduleTable', 'design_schedule', 'load_schedule'],
    'control.scheduled_lqr': ['Reference', 'ScheduledLqr'],
    'control.verification': ['ScenarioOutcome', 'VerificationReport', 'loop_margins', 'push_state', 'verify'],
    'control.mpc.base': ['MPC_ROUTES', 'QP_SOLVERS', 'LinearMpc'],
    'control.mpc.limits': ['MpcLimits'],
    'control.mpc.prediction': ['ModelTable', 'PreviewReference', 'model_table', 'previewed'],
    'control.mpc.records': ['SolveLog', 'StepRecord'],
    'control.mpc.design': ['LIMIT_SCENARIOS', 'MPC_KINDS', 'MpcConfig', 'compare_on_limits', 'design_mpc', 'limit_violations', 'load_mpc_config'],
    'control.mpc.nonlinear': ['NLP_SOLVERS', 'NonlinearMpc'],
    'report.notebook': ['Replay', 'show', 'show_replay'],
}

# names exported under another name than their module's
_ALIASES = {
    'BUILTIN_SCENARIOS': ('simulation.scenarios', 'BUILTIN'),
    'VERIFICATION_SCENARIOS': ('control.verification', 'SCENARIOS'),
}

_lazy_getattr, _lazy_dir, _names = _lazy.attach(__name__, submodules=_SUBPACKAGES, submod_attrs=_EXPORTS)
__all__ = sorted(set(_names) - set(_SUBPACKAGES) | set(_ALIASES))


def __getattr__(name: str):
    if name in _ALIASES:
        module, attr = _ALIASES[name]
        value = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
        globals()[name] = value
        return value
    return _lazy_getattr(name)


def __dir__():
    return sorted(set(_lazy_dir()) | set(_ALIASES) | {"__version__"})
