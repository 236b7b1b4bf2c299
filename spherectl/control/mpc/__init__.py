"""Model predictive control of drive and tilt, one module per route: the shared receding-horizon
step and the linear MPC (base), its limits, step records and prediction model, the sparse routes
(cvxpy, direct OSQP), the condensed DAQP route, the nonlinear MPC, and the design pipeline that
verifies an MPC beside the LQR.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['base', 'condensed', 'design', 'ldp_step', 'limits', 'nonlinear', 'plots', 'prediction', 'problem', 'records', 'sparse', 'structured'],
    submod_attrs={
        'base': ['ROUTES', 'SOLVERS', 'ROUTE_SOLVERS', 'check_route_solver', 'MPC_ROUTES', 'QP_SOLVERS', 'LinearMpc'],
        'condensed': ['CONDENSED_SOLVERS', 'PRIMAL_TOL', 'STRUCTURED_FROM', 'CondensedQp'],
        'design': ['MPC_KINDS', 'LIMIT_SCENARIOS', 'MPC_DESIGN_SCHEMA', 'MPC_LIMITS_SCHEMA', 'MPC_VERIFICATION_SCHEMA', 'MpcConfig', 'load_mpc_config', 'design_mpc', 'limit_violations', 'compare_on_limits', 'MpcDesignRun', 'run_mpc_design'],
        'ldp_step': ['DAQP_INFINITY', 'LdpStep', 'StepValues', 'matrix_powers', 'hessian_from_lyapunov'],
        'limits': ['MpcLimits'],
        'nonlinear': ['NLP_SOLVERS', 'NonlinearMpc'],
        'plots': ['plot_limit_comparison', 'plot_solve_times'],
        'prediction': ['PreviewReference', 'previewed', 'ModelTable', 'model_table', 'sqrt_psd'],
        'problem': ['QP_FORMULATION', 'qp_description', 'check_step', 'design_check_steps'],
        'records': ['StepRecord', 'SolveLog'],
        'sparse': ['SparseQp', 'DirectOsqp'],
        'structured': ['condensed_hessian', 'hessian_from_y', 'ldp_rows', 'solve_lower', 'ldp_model', 'ldp_matrix', 'ldp_gradient'],
    },
)
