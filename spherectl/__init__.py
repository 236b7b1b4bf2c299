"""spherectl: dynamics, stability analysis and control design of pendulum-driven spherical robots."""

from .charts import CHARTS, PhysicalState, Variable
from .exceptions import ModelSpecError, ParameterError, SimulationError
from .model import ERRATA, JOINT_MODES, ModelSpec, SphereModel, build_model
from .params import PARAM_NAMES, PRESETS, RobotParams, load_params, preset, save_params

# steady motions, linearisation and eigenvalue sweeps (issue 4)
from .linearise import CYCLIC_STATES, LinearModel, linearise
from .steady import (
    TILT_MODES,
    NotAnEquilibriumError,
    OperatingPoint,
    SteadyMotionError,
    max_straight_speed,
    steady_turn,
    straight_rolling,
)
from .sweep import (
    NEUTRAL_TOL,
    PARAMETER_AXES,
    Onset,
    ParameterSweep,
    SpeedSweep,
    apply_parameter,
    growth_rate,
    parameter_sweep,
    speed_sweep,
)

# nonlinear simulation, trajectories, animation and the thesis scenarios (issue 3)
from .animation import animate
from .controller import Controller, SpeedHoldPD
from .initial import InitialCondition
from .scenarios import (
    BUILTIN as BUILTIN_SCENARIOS,
    Figure,
    Scenario,
    ScenarioError,
    ScenarioResult,
    load_scenario,
    run_scenario,
)
from .simulate import SimulationOptions, Simulator
from .trajectory import SIGNALS, Event, Trajectory, load_trajectory

# mobility limits, CMG theory and planar step climbing (issue 8, part)
from .climbanim import animate_climb, draw_climb_frame, plot_climb_snapshots
from .cmg import (CMGPair, CMGPower, THESIS_CMG_FIGURES, flywheel_energy, flywheel_momentum, pair_gimbal_rate_for_torque,
                  pair_momentum, pair_output_torque, pair_power, precession_torque, prototype_cmg,
                  prototype_cmg_figures, rpm_to_rad_per_s, tilt_rate_for_torque)
from .mobility import (MobilityLimits, cap_centroid_depth, cap_height_for_displacement, max_incline,
                       max_step_from_rest, mobility_limits, plot_limit_geometry, plot_mobility_limits,
                       usable_volume_fraction, write_json_atomic)
from .mobility_cli import THESIS_MOBILITY_FIGURES, MobilityReport, mobility_report, write_mobility_outputs
from .stepclimb import (OUTCOMES, StepClimbResult, StepClimbSetup, cmg_climb_setup, max_climbable_step,
                        simulate_step_climb, static_friction_bound)

# batch studies: Monte Carlo robustness and design-space studies, resumable (issue 9)
from .backends import BACKENDS, Backend, DaskBackend, InProcessBackend, ProcessPoolBackend, make_backend
from .study import (DISTRIBUTIONS, SAMPLING_METHODS, Factor, Sample, Study, StudyError, axis_value, load_study,
                    study_from_dict)
from .study_results import RecordFile, plot_study, read_records, summarise
from .study_run import SampleJob, StudyRun, evaluate_sample, run_study
from .tasks import TASKS, TaskKind, register_task

# LQR for drive and tilt, gain-scheduled over speed, closed-loop verification (issue 5)
from .lqr import (DESIGN_INPUTS, DESIGN_STATES, AugmentedModel, LqrDesign, LqrWeights, augmented_model,
                  continuous_lqr, design_lqr, discrete_gain, discrete_lqr, turn_trim_slopes)
from .schedule import (FrozenCheck, GainSchedule, LqrConfig, Reference, ScheduledLqr, ScheduleTable,
                       design_schedule, load_lqr_config, load_schedule)
from .verification import SCENARIOS as VERIFICATION_SCENARIOS
from .verification import ScenarioOutcome, VerificationReport, loop_margins, push_state, verify

# constrained linear MPC and nonlinear MPC for drive and tilt (issue 6)
from .mpc import (MPC_ROUTES, QP_SOLVERS, LinearMpc, ModelTable, MpcLimits, PreviewReference, SolveLog, StepRecord,
                  model_table, previewed)
from .mpc_design import LIMIT_SCENARIOS, MPC_KINDS, MpcConfig, compare_on_limits, design_mpc, limit_violations, \
    load_mpc_config
from .nmpc import NLP_SOLVERS, NonlinearMpc

__version__ = "0.1.0"

__all__ = [
    "CHARTS",
    "ERRATA",
    "JOINT_MODES",
    "PARAM_NAMES",
    "PRESETS",
    "ModelSpec",
    "ModelSpecError",
    "ParameterError",
    "PhysicalState",
    "RobotParams",
    "SimulationError",
    "SphereModel",
    "Variable",
    "build_model",
    "load_params",
    "preset",
    "save_params",
    # steady motions, linearisation and eigenvalue sweeps (issue 4)
    "CYCLIC_STATES",
    "NEUTRAL_TOL",
    "PARAMETER_AXES",
    "TILT_MODES",
    "LinearModel",
    "NotAnEquilibriumError",
    "Onset",
    "OperatingPoint",
    "ParameterSweep",
    "SpeedSweep",
    "SteadyMotionError",
    "apply_parameter",
    "growth_rate",
    "linearise",
    "max_straight_speed",
    "parameter_sweep",
    "speed_sweep",
    "steady_turn",
    "straight_rolling",
    # nonlinear simulation, trajectories, animation and the thesis scenarios (issue 3)
    "BUILTIN_SCENARIOS",
    "SIGNALS",
    "Controller",
    "Event",
    "Figure",
    "InitialCondition",
    "Scenario",
    "ScenarioError",
    "ScenarioResult",
    "SimulationOptions",
    "Simulator",
    "SpeedHoldPD",
    "Trajectory",
    "animate",
    "load_scenario",
    "load_trajectory",
    "run_scenario",
    # mobility limits, CMG theory and planar step climbing (issue 8, part)
    "CMGPair",
    "CMGPower",
    "MobilityLimits",
    "MobilityReport",
    "OUTCOMES",
    "StepClimbResult",
    "StepClimbSetup",
    "THESIS_CMG_FIGURES",
    "THESIS_MOBILITY_FIGURES",
    "animate_climb",
    "cap_centroid_depth",
    "cap_height_for_displacement",
    "cmg_climb_setup",
    "draw_climb_frame",
    "flywheel_energy",
    "flywheel_momentum",
    "max_climbable_step",
    "max_incline",
    "max_step_from_rest",
    "mobility_limits",
    "mobility_report",
    "pair_gimbal_rate_for_torque",
    "pair_momentum",
    "pair_output_torque",
    "pair_power",
    "plot_climb_snapshots",
    "plot_limit_geometry",
    "plot_mobility_limits",
    "precession_torque",
    "prototype_cmg",
    "prototype_cmg_figures",
    "rpm_to_rad_per_s",
    "simulate_step_climb",
    "static_friction_bound",
    "tilt_rate_for_torque",
    "usable_volume_fraction",
    "write_json_atomic",
    "write_mobility_outputs",
    # batch studies (issue 9)
    "BACKENDS",
    "Backend",
    "DaskBackend",
    "InProcessBackend",
    "ProcessPoolBackend",
    "make_backend",
    "DISTRIBUTIONS",
    "SAMPLING_METHODS",
    "Factor",
    "Sample",
    "Study",
    "StudyError",
    "axis_value",
    "load_study",
    "study_from_dict",
    "RecordFile",
    "plot_study",
    "read_records",
    "summarise",
    "SampleJob",
    "StudyRun",
    "evaluate_sample",
    "run_study",
    "TASKS",
    "TaskKind",
    "register_task",
    # LQR, gain scheduling and closed-loop verification (issue 5)
    "DESIGN_INPUTS",
    "DESIGN_STATES",
    "AugmentedModel",
    "LqrDesign",
    "LqrWeights",
    "augmented_model",
    "continuous_lqr",
    "design_lqr",
    "discrete_gain",
    "discrete_lqr",
    "turn_trim_slopes",
    "FrozenCheck",
    "GainSchedule",
    "LqrConfig",
    "Reference",
    "ScheduledLqr",
    "ScheduleTable",
    "design_schedule",
    "load_lqr_config",
    "load_schedule",
    "VERIFICATION_SCENARIOS",
    "ScenarioOutcome",
    "VerificationReport",
    "loop_margins",
    "push_state",
    "verify",
    # constrained linear MPC and nonlinear MPC (issue 6)
    "MPC_ROUTES",
    "QP_SOLVERS",
    "LinearMpc",
    "ModelTable",
    "MpcLimits",
    "PreviewReference",
    "SolveLog",
    "StepRecord",
    "model_table",
    "previewed",
    "LIMIT_SCENARIOS",
    "MPC_KINDS",
    "MpcConfig",
    "compare_on_limits",
    "design_mpc",
    "limit_violations",
    "load_mpc_config",
    "NLP_SOLVERS",
    "NonlinearMpc",
]
