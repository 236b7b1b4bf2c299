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
]
