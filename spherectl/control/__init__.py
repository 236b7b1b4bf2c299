"""Controllers for the drive and tilt torques: LQR and its gain schedule over speed, references,
closed-loop verification on the nonlinear model, and the MPCs (:mod:`spherectl.control.mpc`).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['lqr', 'lqr_config', 'lqr_design', 'lqr_step', 'margins', 'output_feedback', 'schedule', 'scheduled_lqr', 'verification', 'mpc'],
    submod_attrs={
        'lqr': ['STATE_INDEX', 'BRYSON_SPAN', 'bryson_value', 'N_STATES', 'N_INPUTS', 'DESIGN_STATES', 'DESIGN_INPUTS', 'STATE_DEFINITIONS', 'INPUT_DEFINITIONS', 'LqrWeights', 'AugmentedModel', 'LqrDesign', 'augmented_model', 'zoh', 'continuous_lqr', 'discrete_lqr', 'design_lqr', 'discrete_gain', 'turn_trim_slopes'],
        'lqr_config': ['ANTI_WINDUP_MODES', 'LQR_DESIGN_SCHEMA', 'LqrConfig', 'load_lqr_config'],
        'lqr_design': ['LqrDesignRun', 'run_lqr_design', 'plot_eigenvalues'],
        'lqr_step': ['CompiledLqrLaw'],
        'margins': ['MARGIN_ROUTES', 'loop_margins', 'resolvent_response', 'frd_margins', 'siso_disk_margins'],
        'output_feedback': ['OutputFeedbackReport', 'verify_output_feedback', 'consistency', 'monte_carlo_consistency', 'consistency_run', 'monte_carlo_summary', 'latency_sweep'],
        'schedule': ['ScheduleTable', 'FrozenCheck', 'GainSchedule', 'design_schedule', 'load_schedule'],
        'scheduled_lqr': ['Reference', 'ScheduledLqr', 'measure', 'state_indices', 'measure_state', 'wrap_angle'],
        'verification': ['plot_outcome', 'SCENARIOS', 'ScenarioOutcome', 'VerificationReport', 'verify', 'run_scenario_named', 'push_state', 'mismatch_corners', 'loop_margins', 'settling_time', 'step_metrics'],
        'mpc': ['CONDENSED_SOLVERS', 'CondensedQp', 'DAQP_INFINITY', 'DirectOsqp', 'LIMIT_SCENARIOS', 'LdpStep', 'LinearMpc', 'MPC_DESIGN_SCHEMA', 'MPC_KINDS', 'MPC_LIMITS_SCHEMA', 'MPC_ROUTES', 'MPC_VERIFICATION_SCHEMA', 'ModelTable', 'MpcConfig', 'MpcDesignRun', 'MpcLimits', 'NLP_SOLVERS', 'NonlinearMpc', 'PRIMAL_TOL', 'PreviewReference', 'QP_FORMULATION', 'QP_SOLVERS', 'ROUTES', 'ROUTE_SOLVERS', 'SOLVERS', 'STRUCTURED_FROM', 'SolveLog', 'SparseQp', 'StepRecord', 'StepValues', 'check_route_solver', 'check_step', 'compare_on_limits', 'condensed_hessian', 'design_check_steps', 'design_mpc', 'hessian_from_lyapunov', 'hessian_from_y', 'ldp_gradient', 'ldp_matrix', 'ldp_model', 'ldp_rows', 'limit_violations', 'load_mpc_config', 'matrix_powers', 'model_table', 'plot_limit_comparison', 'plot_solve_times', 'previewed', 'qp_description', 'run_mpc_design', 'solve_lower', 'sqrt_psd'],
    },
)
