"""python-control and CasADi interoperability: the nonlinear model as a python-control system, the
gain schedule as python-control's gain-scheduled state feedback, the CasADi Functions saved for
plain CasADi.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['casadi_files', 'nlsys', 'statefbk'],
    submod_attrs={
        'casadi_files': ['CASADI_FUNCTIONS', 'save_casadi'],
        'nlsys': ['SIGNALS', 'MEASURED_SIGNALS', 'to_nlsys', 'signal_function'],
        'statefbk': ['HOLD_DISTANCE', 'FEEDBACK_STATES', 'REFERENCE_INPUTS', 'schedule_gains', 'schedule_statefbk', 'schedule_reference', 'closed_loop'],
    },
)
