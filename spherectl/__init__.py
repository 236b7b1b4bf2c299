"""spherectl: dynamics, stability analysis and control design of pendulum-driven spherical robots."""

from .charts import CHARTS, PhysicalState, Variable
from .exceptions import ModelSpecError, ParameterError, SimulationError
from .model import ERRATA, JOINT_MODES, ModelSpec, SphereModel, build_model
from .params import PARAM_NAMES, PRESETS, RobotParams, load_params, preset, save_params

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
]
