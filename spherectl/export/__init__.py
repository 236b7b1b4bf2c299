"""Embedded deployment: a design as a C99 library (the scheduled LQR, the condensed linear MPC) from
package templates, its build with the system tools, and the C controller in the loop (ctypes).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['build', 'ccode', 'ekf_c', 'exporter', 'lqr_c', 'mpc_c', 'sil'],
    submod_attrs={
        'build': ['PRECISIONS', 'CORTEX_M4F_FLAGS', 'find_tool', 'build_library', 'ObjectSize', 'object_sizes'],
        'ccode': ['CModule', 'c_identifier', 'c_number', 'c_array', 'render_template', 'template_text', 'casadi_module'],
        'ekf_c': ['estimator_modules', 'ExportedEkf', 'ExportedOutputFeedback', 'EKF_FUNCTIONS'],
        'exporter': ['EXPORT_KINDS', 'ExportResult', 'design_kind', 'export_c', 'write_library'],
        'lqr_c': ['schedule_values', 'schedule_data', 'lqr_module'],
        'mpc_c': ['QP_TOLERANCES', 'mpc_values', 'mpc_module'],
        'sil': ['ExportedController', 'ExportedLqr', 'ExportedMpc', 'ShadowedController', 'StepInput', 'RecordingController', 'replay', 'vectors_header', 'load_exported'],
    },
)
