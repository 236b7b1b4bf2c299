"""Beyond flat ground: mobility limits (thesis 2.6), control moment gyroscopes (3.1.4, 3.2) and
planar step climbing with and without CMGs.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['climbanim', 'climbmodel', 'cmg', 'limits', 'report', 'stepclimb'],
    submod_attrs={
        'climbanim': ['draw_climb_frame', 'animate_climb', 'plot_climb_snapshots'],
        'climbmodel': ['StepClimbSetup', 'cmg_climb_setup', 'static_friction_bound', 'PlanarClimbModel'],
        'cmg': ['rpm_to_rad_per_s', 'flywheel_momentum', 'flywheel_energy', 'precession_torque', 'tilt_rate_for_torque', 'pair_momentum', 'pair_output_torque', 'pair_gimbal_rate_for_torque', 'CMGPower', 'pair_power', 'CMGPair', 'prototype_cmg', 'prototype_cmg_figures', 'THESIS_CMG_FIGURES'],
        'limits': ['max_incline', 'max_step_from_rest', 'cap_centroid_depth', 'cap_height_for_displacement', 'usable_volume_fraction', 'MobilityLimits', 'mobility_limits', 'plot_mobility_limits', 'plot_limit_geometry', 'write_json_atomic'],
        'report': ['MobilityReport', 'mobility_report', 'write_mobility_outputs', 'THESIS_MOBILITY_FIGURES'],
        'stepclimb': ['OUTCOMES', 'StepClimbResult', 'simulate_step_climb', 'max_climbable_step'],
    },
)
