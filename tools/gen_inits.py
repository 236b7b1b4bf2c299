"""Regenerate the lazy re-export ``__init__`` of every subpackage from its modules' ``__all__``.

    python tools/gen_inits.py

Run it after adding, renaming or removing a module or a public name; tests/test_architecture.py
checks that every module's ``__all__`` is re-exported by its package. The top-level
``spherectl/__init__.py`` is kept by hand (it maps the historic public names).
"""
import ast
import pathlib

root = pathlib.Path(__file__).resolve().parent.parent / "spherectl"
DOCS = {
 'model': ('The robot and its equations of motion: parameters, kinematics, Kane and Lagrange with the\n'
           'rolling constraint, the three charts, CasADi code generation and integration, the sympy cross-check.'),
 'simulation': ('Nonlinear simulation: initial conditions, the controller interface, the simulator with its\n'
                'events, trajectories, animations, the thesis scenarios and checks (chapter 5).'),
 'stability': ('Steady motions (straight rolling, steady turns), linearisation about them, batched compiled\n'
               'evaluation, eigenvalue sweeps over speed (sweep) and onset maps over parameters (onset_map), with\n'
               'mode tracking and labels (modes) and onset speeds (onset).'),
 'estimation': ('Output feedback: sensor models as CasADi Functions (IMU, encoders, currents) and their noise,\n'
                'observability of the linearised model, the extended and the constant-gain Kalman filter, and the\n'
                'loop plant -> sensors -> estimator -> controller.'),
 'control': ('Controllers for the drive and tilt torques: LQR and its gain schedule over speed, references,\n'
             'closed-loop verification on the nonlinear model, and the MPCs (:mod:`spherectl.control.mpc`).'),
 'control/mpc': ('Model predictive control of drive and tilt, one module per route: the shared receding-horizon\n'
                 'step and the linear MPC (base), its limits, step records and prediction model, the sparse routes\n'
                 '(cvxpy, direct OSQP), the condensed DAQP route, the nonlinear MPC, and the design pipeline that\n'
                 'verifies an MPC beside the LQR.'),
 'interop': ('python-control and CasADi interoperability: the nonlinear model as a python-control system, the\n'
             'gain schedule as python-control\'s gain-scheduled state feedback, the CasADi Functions saved for\n'
             'plain CasADi.'),
 'mobility': ('Beyond flat ground: mobility limits (thesis 2.6), control moment gyroscopes (3.1.4, 3.2) and\n'
              'planar step climbing with and without CMGs.'),
 'studies': ('Batch studies: Monte Carlo and design-space studies of a task over sampled parameters, run on\n'
             'a backend (in-process, process pool, Dask), streamed to disk and resumable.'),
 'export': ('Embedded deployment: a design as a C99 library (the scheduled LQR, the condensed linear MPC) from\n'
            'package templates, its build with the system tools, and the C controller in the loop (ctypes).'),
 'report': ('The main job: every analysis of one robot in stages, cached by a hash of their inputs, written\n'
            'as one self-contained page and a JSON file.'),
 'identification': ('Real robots (issue 15): measured logs read through a TOML column mapping, grey-box identification\n'
                    'of the model parameters and initial states by Gauss-Newton multiple shooting with exact CasADi\n'
                    'Jacobians, and validation of a parameter set on other logs.'),
 'testing': ('Stability assertions and pytest fixtures that pin a design in a user\'s own test suite.'),
 'cli': ('The ``spherectl`` command: one module per subcommand, which parses arguments, calls the library\n'
         'and maps errors to one line and exit status 2. Nothing in the library imports from here.'),
}
def alls(path):
    t = ast.parse(path.read_text())
    for n in t.body:
        if isinstance(n, ast.Assign) and any(getattr(x, 'id', None) == '__all__' for x in n.targets):
            return list(ast.literal_eval(n.value))
    return []
for sub, doc in DOCS.items():
    d = root / sub
    mods = sorted(p.stem for p in d.glob('*.py') if p.name not in ('__init__.py', '__main__.py'))
    pkgs = sorted(p.name for p in d.iterdir() if p.is_dir() and (p / '__init__.py').exists())
    attrs = {m: alls(d / f'{m}.py') for m in mods}
    if sub == 'control':
        # the MPC subpackage's names are the control package's too
        names = sorted({n for q in (d / 'mpc').glob('*.py') if q.name != '__init__.py' for n in alls(q)})
        attrs['mpc'] = names
    if sub == 'cli':
        attrs = {'app': ['main', 'build_parser']}
    lines = [f'"""{doc}\n"""', '', 'import lazy_loader as _lazy', '',
             '__getattr__, __dir__, __all__ = _lazy.attach(', '    __name__,',
             f'    submodules={mods + pkgs!r},', '    submod_attrs={']
    for m, names in attrs.items():
        if names:
            lines.append(f'        {m!r}: {names!r},')
    lines += ['    },', ')', '']
    text = '\n'.join(lines)
    (d / '__init__.py').write_text(text)
print('ok')
