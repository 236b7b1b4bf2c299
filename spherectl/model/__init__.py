"""The robot and its equations of motion: parameters, kinematics, Kane and Lagrange with the
rolling constraint, the three charts, CasADi code generation and integration, the sympy cross-check.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['chart_maps', 'charts', 'closed_forms', 'codegen', 'crosscheck', 'flywheels', 'incline', 'integrator', 'mechanics', 'params', 'physics', 'rotations', 'sphere', 'urdf'],
    submod_attrs={
        'chart_maps': ['SimulationToAnalysis', 'AnalysisToSimulation', 'SIMULATION_STATES', 'ANALYSIS_STATES'],
        'charts': ['Variable', 'PhysicalState', 'ChartSymbols', 'CHARTS', 'QUATERNION_NORM_GAIN'],
        'closed_forms': ['check_axial_shell_com', 'stand_drive_inertia', 'stand_drive_frequency', 'stand_tilt_frequency', 'pitch_wobble_frequencies', 'pitch_wobble_frequency', 'rocking_frequency', 'fixed_pendulum_frequency', 'fixed_pendulum_inertia', 'gravity_moment'],
        'codegen': ['CompilerNotFoundError', 'CompiledFunctions', 'compile_functions', 'compile_model', 'Evaluator', 'DEFAULT_FLAGS'],
        'crosscheck': ['SympyRoute', 'build_sympy_route', 'STATE_NAMES', 'N_STATE', 'N_PARAMS', 'route_state_from_analysis', 'route_reduced_jacobian', 'ROUTE_REDUCED_NAMES'],
        'flywheels': ['RotorPair', 'rotor_pair'],
        'incline': ['InclineHold', 'limit_incline', 'hold_on_incline'],
        'integrator': ['Solution', 'integrate'],
        'mechanics': ['Body', 'kane_equations', 'lagrange_equations', 'ldl_solve'],
        'params': ['RobotParams', 'PRESETS', 'PARAM_NAMES', 'PARAM_UNITS', 'EXTENSION_DEFAULTS', 'preset', 'load_params', 'save_params', 'parse_assignment', 'apply_assignments', 'robot_from_sources'],
        'physics': ['joint_friction', 'tilt_stop_penetrations', 'SymbolicParams', 'Kinematics', 'derive_kinematics', 'gravity_vector', 'time_derivative', 'E_Z'],
        'rotations': ['rot_x', 'rot_y', 'rot_z', 'skew', 'vee', 'quat_to_matrix', 'quat_multiply', 'np_rot_x', 'np_rot_y', 'np_rot_z', 'np_quat_to_matrix', 'np_matrix_to_quat', 'np_euler_zyx', 'np_euler_zxy'],
        'sphere': ['ModelSpec', 'SphereModel', 'PhysicalReader', 'build_model', 'simulation_model', 'JOINT_MODES', 'ERRATA'],
        'urdf': ['DEFAULT_MAPPING', 'UrdfImport', 'import_urdf', 'parse_mapping', 'to_urdf'],
    },
)
