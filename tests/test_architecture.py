"""The package's architecture, checked mechanically: layers, no circles, module sizes, the public face."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import spherectl

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = Path(spherectl.__file__).resolve().parent

# every name of spherectl.__all__ before the package was split into subpackages (one per role)
PUBLIC_NAMES_BEFORE = """
CHARTS ERRATA JOINT_MODES PARAM_NAMES PRESETS ModelSpec ModelSpecError ParameterError PhysicalState RobotParams
SimulationError SphereModel Variable build_model load_params preset save_params CYCLIC_STATES NEUTRAL_TOL
PARAMETER_AXES TILT_MODES LinearModel NotAnEquilibriumError Onset OperatingPoint ParameterSweep SpeedSweep
SteadyMotionError apply_parameter growth_rate linearise max_straight_speed parameter_sweep speed_sweep steady_turn
straight_rolling BUILTIN_SCENARIOS SIGNALS Controller Event Figure InitialCondition Scenario ScenarioError
ScenarioResult SimulationOptions Simulator SpeedHoldPD Trajectory animate load_scenario load_trajectory run_scenario
CMGPair CMGPower MobilityLimits MobilityReport OUTCOMES StepClimbResult StepClimbSetup THESIS_CMG_FIGURES
THESIS_MOBILITY_FIGURES animate_climb cap_centroid_depth cap_height_for_displacement cmg_climb_setup
draw_climb_frame flywheel_energy flywheel_momentum max_climbable_step max_incline max_step_from_rest
mobility_limits mobility_report pair_gimbal_rate_for_torque pair_momentum pair_output_torque pair_power
plot_climb_snapshots plot_limit_geometry plot_mobility_limits precession_torque prototype_cmg
prototype_cmg_figures rpm_to_rad_per_s simulate_step_climb static_friction_bound tilt_rate_for_torque
usable_volume_fraction write_json_atomic write_mobility_outputs BACKENDS Backend DaskBackend InProcessBackend
ProcessPoolBackend make_backend DISTRIBUTIONS SAMPLING_METHODS Factor Sample Study StudyError axis_value
load_study study_from_dict RecordFile plot_study read_records summarise SampleJob StudyRun evaluate_sample
run_study TASKS TaskKind register_task DESIGN_INPUTS DESIGN_STATES AugmentedModel LqrDesign LqrWeights
augmented_model continuous_lqr design_lqr discrete_gain discrete_lqr turn_trim_slopes FrozenCheck GainSchedule
LqrConfig Reference ScheduledLqr ScheduleTable design_schedule load_lqr_config load_schedule
VERIFICATION_SCENARIOS ScenarioOutcome VerificationReport loop_margins push_state verify MPC_ROUTES QP_SOLVERS
LinearMpc ModelTable MpcLimits PreviewReference SolveLog StepRecord model_table previewed LIMIT_SCENARIOS
MPC_KINDS MpcConfig compare_on_limits design_mpc limit_violations load_mpc_config NLP_SOLVERS NonlinearMpc
""".split()

LAYERS = ("model", "simulation", "stability", "interop", "control", "mobility", "identification", "testing", "report",
          "studies", "export",
          "cli")
MAX_LINES = 600


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def test_import_linter_contracts_hold():
    """The layers, the independence of the analyses, the sympy cross-check's independence and
    "the library never imports the CLI" (contracts in pyproject.toml)."""
    lint = Path(sys.executable).with_name("lint-imports")
    result = subprocess.run([str(lint), str(ROOT / "pyproject.toml"), "--no-cache"],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_no_import_circles_between_modules():
    """No two modules of the package import each other, directly or through others (module level)."""
    import grimp

    graph = grimp.build_graph("spherectl", exclude_type_checking_imports=True)
    cycles = []
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            if imported.startswith(module + ".") or module.startswith(imported + "."):
                continue  # a package and its own modules (lazy __init__ re-exports)
            if graph.chain_exists(importer=imported, imported=module):
                chain = graph.find_shortest_chain(importer=imported, imported=module)
                if not any(a.startswith(b + ".") or b.startswith(a + ".") for a, b in zip(chain, chain[1:])):
                    cycles.append((module, imported, chain))
    assert not cycles, cycles[:5]


def test_no_module_over_the_size_limit():
    long = {str(p.relative_to(PACKAGE)): n for p in _modules() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_function_local_imports_of_the_package():
    """Circles are broken by moving shared names down, never hidden by importing inside a function;
    a function-local import of another library is only for a heavy optional dependency, with its
    reason in a comment on the same line or the line above."""
    hidden, unexplained = [], []
    for path in _modules():
        source = path.read_text()
        lines = source.splitlines()
        for node in ast.walk(ast.parse(source)):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or node.col_offset == 0:
                continue
            if isinstance(node, ast.ImportFrom) and (node.level > 0 or (node.module or "").startswith("spherectl")):
                hidden.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
                continue
            text = lines[node.lineno - 1] + (lines[node.lineno - 2] if node.lineno > 1 else "")
            if "#" not in text and "if TYPE_CHECKING" not in text:
                unexplained.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    assert not hidden, f"function-local imports of spherectl modules: {hidden}"
    assert not unexplained, f"function-local imports without a reason: {unexplained}"


@pytest.mark.parametrize("name", PUBLIC_NAMES_BEFORE)
def test_public_name_still_importable(name):
    assert name in spherectl.__all__
    assert getattr(spherectl, name) is not None


def test_public_names_resolve_to_the_same_objects_as_their_modules():
    assert spherectl.BUILTIN_SCENARIOS is spherectl.simulation.scenarios.BUILTIN
    assert spherectl.VERIFICATION_SCENARIOS is spherectl.control.verification.SCENARIOS
    assert spherectl.LinearMpc is spherectl.control.LinearMpc is spherectl.control.mpc.LinearMpc


@pytest.mark.parametrize("package", [p for p in LAYERS] + ["control.mpc"])
def test_subpackage_exports_every_public_name_of_its_modules(package):
    """Each subpackage's ``__init__`` re-exports its modules' ``__all__`` (do-mpc's habit), lazily."""
    pkg = importlib.import_module(f"spherectl.{package}")
    folder = PACKAGE.joinpath(*package.split("."))
    for path in sorted(folder.glob("*.py")):
        if path.name == "__init__.py" or package == "cli":
            continue
        module = importlib.import_module(f"spherectl.{package}.{path.stem}")
        for name in getattr(module, "__all__", ()):
            assert getattr(pkg, name) is getattr(module, name), f"spherectl.{package}.{name}"


def test_import_spherectl_is_cheap():
    """``import spherectl`` loads no subpackage (python-control, scipy.signal, CasADi stay unloaded)."""
    code = ("import sys, spherectl; heavy = [m for m in ('control', 'scipy.signal', 'casadi', 'cvxpy', "
            "'matplotlib', 'spherectl.model.sphere') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_command_line_help_loads_no_heavy_library():
    code = ("import sys\nfrom spherectl.cli import build_parser\nbuild_parser()\n"
            "print([m for m in ('control', 'scipy.signal', 'cvxpy', 'matplotlib', 'dask') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_python_dash_m_spherectl():
    result = subprocess.run([sys.executable, "-m", "spherectl", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    for command in ("check", "params", "model", "sweep", "simulate", "mobility", "batch", "design", "export", "report"):
        assert command in result.stdout


def test_package_data_is_found_through_importlib_resources():
    from spherectl.data import builtin_names, builtin_path

    assert builtin_names("controllers") == ("lqr_cruise", "lqr_cruise_imu", "mpc_cruise", "mpc_cruise_imu", "nmpc_track")
    assert set(builtin_names("scenarios")) == set(spherectl.BUILTIN_SCENARIOS)
    assert builtin_path("studies", "onset_robustness").is_file()
    # the repository's folders are links to the package data: one copy
    for link, target in (("controllers/lqr_cruise.toml", "controllers/lqr_cruise.toml"),
                         ("analyses/scenarios/nutation.toml", "scenarios/nutation.toml")):
        assert (ROOT / link).resolve() == (PACKAGE / "data" / target).resolve()
