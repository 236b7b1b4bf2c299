"""Output feedback: sensor models as CasADi Functions (IMU, encoders, currents) and their noise,
observability of the linearised model, the extended and the constant-gain Kalman filter, and the
loop plant -> sensors -> estimator -> controller.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submodules=['config', 'design', 'filters', 'jump', 'loop', 'model', 'noise', 'observability', 'sensors'],
    submod_attrs={
        'config': ['SensorConfig', 'EstimatorConfig', 'SENSOR_SCHEMA', 'ESTIMATOR_SCHEMA', 'ESTIMATOR_KINDS', 'IMU_BODIES', 'TRANSITION_JACOBIAN_KINDS', 'QUANTISATION_MODELS'],
        'design': ['build_filter', 'steady_gain_table', 'output_feedback', 'forward_speed_of', 'impulse_covariance'],
        'filters': ['ekf_functions', 'joseph_covariance', 'ExtendedKalmanFilter', 'SteadyStateFilter', 'kalman_gain', 'compile_filter', 'BufferedEkfStep', 'chi2_quantile'],
        'jump': ['impulse_jump', 'impulse_jacobian', 'IMPULSE_SPEEDS'],
        'loop': ['OutputFeedback', 'EstimationLog', 'wrap_errors', 'HEADING_START_VARIANCE'],
        'model': ['EstimatorModel', 'estimator_model', 'spin_is_cyclic', 'PLANT_STATES', 'ANGLE_STATES', 'RATE_STATES', 'TRANSITION_JACOBIANS', 'QUANTISATION_STATES', 'ENCODER_NOISE_FRACTION'],
        'noise': ['SensorStream', 'ProcessNoise', 'sample_schedule', 'compiled_sensor_function'],
        'observability': ['ObservabilityRow', 'observable_subspace', 'observability', 'observability_table', 'MEANING'],
        'sensors': ['measurement_names', 'sensor_function', 'sensor_jacobian', 'sensor_expressions', 'measurement_vector'],
    },
)
