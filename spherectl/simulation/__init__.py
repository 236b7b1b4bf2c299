"""Nonlinear simulation: initial conditions, the controller interface, the simulator with its
events, trajectories, animations, the thesis scenarios and checks (chapter 5).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['animation', 'controller', 'initial', 'outputs', 'replay', 'scenarios', 'scene', 'simulator', 'thesis_checks', 'trajectory'],
    submod_attrs={
        'animation': ['animate', 'ground_grid_points'],
        'controller': ['Controller', 'SpeedHoldPD'],
        'initial': ['InitialCondition', 'MAX_INITIAL_LEAN_DEG', 'INITIAL_LIMITS'],
        'outputs': ['write_result'],
        'replay': ['REPLAY_MIME', 'replay_figure', 'replay_html', 'plotly_js', 'plotly_script', 'write_replay', 'figure_json'],
        'scenarios': ['Scenario', 'FPS_RANGE', 'SCENARIO_LIMITS', 'check_fps', 'ScenarioError', 'ScenarioResult', 'Figure', 'BUILTIN', 'MEASURES', 'SCENARIO_DIR', 'load_scenario', 'run_scenario', 'fixed_pendulum_rocking_frequency', 'fixed_pendulum_damping_ratio'],
        'scene': ['Scene', 'frame_states', 'scene_frames', 'shell_curves'],
        'simulator': ['SimulationOptions', 'Simulator', 'METHODS', 'COMPILE_FLAGS'],
        'thesis_checks': ['CheckResult', 'undamped', 'pendulum_period', 'energy_conservation', 'small_oscillations', 'chart_agreement', 'errata_effects', 'pitch_wobble_frequency', 'rocking_frequency', 'linearise_at_rest', 'run_checks', 'plot_pendulum_period', 'plot_energy'],
        'trajectory': ['Event', 'Trajectory', 'SIGNALS', 'Signals', 'COSTLY_SIGNALS', 'load_trajectory', 'STATUSES'],
    },
)
