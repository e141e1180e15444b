# Gait map (ebert-sim gaitmap): per mode, theta_hat x [0.75, 1.0, 1.25] and steps x [0.5, 0.75, 1.0, 1.25] of the locomotion rows of
# config/controller_optimised.yaml, free feet on flat ground, 3 s excitation + 8 s stepping per point.
# Generated 2026-12-20T14:16:28Z at git a3a895c; model hash 71e18e5592a23639. Simulation only: not measured on the robot.
source:
  generated_utc: '2026-12-20T14:16:28Z'
  code_version: git a3a895c
  model_hash: 71e18e5592a23639
  controller_config: config/controller_optimised.yaml
  profile: sim
  excite_seconds: 3.0
  step_seconds: 8.0
  theta_hat_factors: [0.75, 1.0, 1.25]
  step_scales: [0.5, 0.75, 1.0, 1.25]
  feet: free
  ground: flat plane, friction 1 (the simulation's)
  study: ebert_gaitmap_sim_a2566a6c0c
  cost_of_transport: measured
modes:
  1:
    base:
      theta_hat: 0.071268
      eps_tau: 0.1
      velocity_limit: 3.0
      step:
      - [-0.033906, -0.210033]
      - [-0.033906, -0.210033]
      - [0.044093, 0.399577]
      - [0.044093, 0.399577]
    points:
    - {theta_hat: 0.053451, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.006043, lateral_mps: -0.001443, yaw_rate_rps: -0.001123,
      upright: true, cost_of_transport: 6.562186}
    - {theta_hat: 0.053451, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.023572, lateral_mps: 0.003567, yaw_rate_rps: -0.002071,
      stride_hz: 1.582278, stride_m: 0.014898, upright: true, cost_of_transport: 2.410511}
    - {theta_hat: 0.053451, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.038666, lateral_mps: 0.00404, yaw_rate_rps: 0.002683,
      stride_hz: 1.456134, stride_m: 0.026554, upright: true, cost_of_transport: 1.877613}
    - {theta_hat: 0.053451, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.048856, lateral_mps: 0.001925, yaw_rate_rps: 0.015881,
      stride_hz: 1.403509, stride_m: 0.03481, upright: true, cost_of_transport: 1.860717}
    - {theta_hat: 0.071268, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.008532, lateral_mps: 0.003075, yaw_rate_rps: -0.001241,
      stride_hz: 1.610306, stride_m: 0.005298, upright: true, cost_of_transport: 5.175711}
    - {theta_hat: 0.071268, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.024678, lateral_mps: -0.001076, yaw_rate_rps: -0.002274,
      stride_hz: 1.494768, stride_m: 0.01651, upright: true, cost_of_transport: 2.422993}
    - {theta_hat: 0.071268, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.039618, lateral_mps: -0.001477, yaw_rate_rps: 0.007402,
      stride_hz: 1.386001, stride_m: 0.028585, upright: true, cost_of_transport: 1.898899}
    - {theta_hat: 0.071268, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.04936, lateral_mps: 0.007907, yaw_rate_rps: 0.020318,
      stride_hz: 1.345895, stride_m: 0.036674, upright: true, cost_of_transport: 1.886221}
    - {theta_hat: 0.089085, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: 0.009225, lateral_mps: 0.001492, yaw_rate_rps: 0.000687,
      stride_hz: 4.576659, stride_m: 0.002016, upright: true, cost_of_transport: 5.354604}
    - {theta_hat: 0.089085, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.025647, lateral_mps: -0.002339, yaw_rate_rps: 0.004288,
      stride_hz: 1.403509, stride_m: 0.018273, upright: true, cost_of_transport: 2.458005}
    - {theta_hat: 0.089085, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.039681, lateral_mps: 0.00548, yaw_rate_rps: 0.013625,
      stride_hz: 1.329787, stride_m: 0.02984, upright: true, cost_of_transport: 1.977392}
    - {theta_hat: 0.089085, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.048356, lateral_mps: 0.004099, yaw_rate_rps: 0.031228,
      stride_hz: 1.295337, stride_m: 0.037331, upright: true, cost_of_transport: 1.975184}
  2:
    base:
      theta_hat: 0.2
      eps_tau: 0.1
      velocity_limit: 2.0
      step:
      - [-0.25, -0.25]
      - [-0.15, -0.15]
      - [-0.25, -0.25]
      - [-0.15, -0.15]
    points:
    - {theta_hat: 0.15, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: -0.00684, lateral_mps: -0.000423, yaw_rate_rps: -0.002046,
      upright: true}
    - {theta_hat: 0.15, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: -0.002045, lateral_mps: -0.000147, yaw_rate_rps: -0.002813,
      upright: true}
    - {theta_hat: 0.15, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: -0.006016, lateral_mps: -0.001809, yaw_rate_rps: -0.003112,
      upright: true}
    - {theta_hat: 0.15, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: -0.012378, lateral_mps: -0.0016, yaw_rate_rps: -0.000235,
      upright: true}
    - {theta_hat: 0.2, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: -0.010191, lateral_mps: 3.9e-05, yaw_rate_rps: 1.5e-05,
      upright: true}
    - {theta_hat: 0.2, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: -0.00597, lateral_mps: -0.001104, yaw_rate_rps: 0.000607,
      upright: true}
    - {theta_hat: 0.2, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: -0.015414, lateral_mps: -0.002363, yaw_rate_rps: 0.002945,
      upright: true}
    - {theta_hat: 0.2, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: -0.01785, lateral_mps: -0.001511, yaw_rate_rps: 0.005277,
      upright: true}
    - {theta_hat: 0.25, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -0.005677, lateral_mps: -0.000771, yaw_rate_rps: 0.00349,
      upright: true}
    - {theta_hat: 0.25, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: -0.016897, lateral_mps: -0.002754, yaw_rate_rps: 0.006296,
      upright: true}
    - {theta_hat: 0.25, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: -0.018982, lateral_mps: -0.002865, yaw_rate_rps: 0.00691,
      stride_hz: 1.201923, stride_m: -0.015793, upright: true}
    - {theta_hat: 0.25, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: -0.009175, lateral_mps: -0.002535, yaw_rate_rps: -0.007985,
      stride_hz: 1.17096, stride_m: -0.007835, upright: true}
  3:
    base:
      theta_hat: 0.090611
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [0.041991, -0.647886]
      - [0.041991, -0.647886]
      - [-0.035308, 0.380014]
      - [-0.035308, 0.380014]
    points:
    - {theta_hat: 0.067958, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.005037, lateral_mps: -0.000351, yaw_rate_rps: 0.001873,
      upright: true, cost_of_transport: 32.308545}
    - {theta_hat: 0.067958, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.029031, lateral_mps: -0.003063, yaw_rate_rps: 0.01138,
      stride_hz: 1.937984, stride_m: 0.01498, upright: true, cost_of_transport: 5.531408}
    - {theta_hat: 0.067958, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.102401, lateral_mps: 0.009716, yaw_rate_rps: 0.002116,
      stride_hz: 1.79051, stride_m: 0.057191, upright: true, cost_of_transport: 1.9844}
    - {theta_hat: 0.067958, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.038814, lateral_mps: -0.043047, yaw_rate_rps: 0.039159,
      stride_hz: 1.795332, stride_m: 0.021619, upright: false, cost_of_transport: 2.583345}
    - {theta_hat: 0.090611, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.004605, lateral_mps: -0.000977, yaw_rate_rps: 0.001627,
      upright: true, cost_of_transport: 36.298101}
    - {theta_hat: 0.090611, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.027462, lateral_mps: -0.000109, yaw_rate_rps: 0.013645,
      stride_hz: 2.04499, stride_m: 0.013429, upright: true, cost_of_transport: 6.119881}
    - {theta_hat: 0.090611, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.103433, lateral_mps: -0.011583, yaw_rate_rps: 0.003374,
      stride_hz: 1.819836, stride_m: 0.056836, upright: true, cost_of_transport: 2.05461}
    - {theta_hat: 0.090611, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.082626, lateral_mps: -0.045391, yaw_rate_rps: -0.00774,
      stride_hz: 1.742919, stride_m: 0.047407, upright: false, cost_of_transport: 2.638598}
    - {theta_hat: 0.113264, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: 0.00476, lateral_mps: -0.000412, yaw_rate_rps: -0.006751,
      upright: true, cost_of_transport: 36.819133}
    - {theta_hat: 0.113264, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.022861, lateral_mps: 0.000992, yaw_rate_rps: -0.004122,
      stride_hz: 2.024291, stride_m: 0.011293, upright: true, cost_of_transport: 11.41124}
    - {theta_hat: 0.113264, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.104068, lateral_mps: 0.004898, yaw_rate_rps: -0.004991,
      stride_hz: 1.851852, stride_m: 0.056197, upright: true, cost_of_transport: 2.092986}
    - {theta_hat: 0.113264, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.111004, lateral_mps: 0.030187, yaw_rate_rps: 0.01564,
      stride_hz: 1.718951, stride_m: 0.064576, upright: true, cost_of_transport: 2.381682}
  4:
    base:
      theta_hat: 0.857837
      eps_tau: 0.0
      velocity_limit: 5.0
      step:
      - [-0.201437, -0.133211]
      - [-0.201437, -0.133211]
      - [-0.140851, 0.085067]
      - [-0.140851, 0.085067]
    points:
    - {theta_hat: 0.643378, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.070557, lateral_mps: 0.000665, yaw_rate_rps: 0.000201,
      stride_hz: 2.012072, stride_m: 0.035067, upright: true, cost_of_transport: 4.824297}
    - {theta_hat: 0.643378, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.009917, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 1.993024, stride_m: 0.004976, upright: false, cost_of_transport: 18.996491}
    - {theta_hat: 0.643378, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.001838, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 1.850139, stride_m: 0.000993, upright: false, cost_of_transport: 103.145241}
    - {theta_hat: 0.643378, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.058255, lateral_mps: -0.0, yaw_rate_rps: -0.0,
      stride_hz: 1.635323, stride_m: 0.035623, upright: false, cost_of_transport: 4.830817}
    - {theta_hat: 0.857837, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.060387, lateral_mps: 0.0, yaw_rate_rps: 0.0,
      stride_hz: 1.547988, stride_m: 0.03901, upright: true, cost_of_transport: 7.395945}
    - {theta_hat: 0.857837, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.053705, lateral_mps: 0.0, yaw_rate_rps: 1.0e-06,
      stride_hz: 1.594896, stride_m: 0.033673, upright: false, cost_of_transport: 8.557495}
    - {theta_hat: 0.857837, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.087019, lateral_mps: -0.0, yaw_rate_rps: -0.0,
      stride_hz: 1.335113, stride_m: 0.065177, upright: false, cost_of_transport: 5.044688}
    - {theta_hat: 0.857837, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.067887, lateral_mps: -0.0, yaw_rate_rps: -0.0,
      stride_hz: 1.485332, stride_m: 0.045705, upright: false, cost_of_transport: 5.476881}
  5:
    base:
      theta_hat: 0.338263
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [-0.071415, -0.456541]
      - [-0.071415, -0.456541]
      - [-0.206814, 0.343233]
      - [-0.206814, 0.343233]
    points:
    - {theta_hat: 0.253697, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.002005, lateral_mps: -0.0, yaw_rate_rps: -0.0,
      upright: true, cost_of_transport: 125.072729}
    - {theta_hat: 0.253697, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.101391, lateral_mps: 0.0, yaw_rate_rps: 0.0,
      stride_hz: 2.762431, stride_m: 0.036704, upright: true, cost_of_transport: 3.480709}
    - {theta_hat: 0.253697, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.022878, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 1.523229, stride_m: 0.015019, upright: true, cost_of_transport: 14.669728}
    - {theta_hat: 0.253697, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.011315, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      upright: true, cost_of_transport: 35.396149}
    - {theta_hat: 0.338263, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: -0.012124, lateral_mps: 0.0, yaw_rate_rps: -0.0,
      stride_hz: 4.672897, stride_m: -0.002595, upright: true}
    - {theta_hat: 0.338263, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.127199, lateral_mps: 0.0, yaw_rate_rps: 0.0,
      stride_hz: 2.785515, stride_m: 0.045664, upright: true, cost_of_transport: 2.912346}
    - {theta_hat: 0.338263, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.158497, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 2.597403, stride_m: 0.061022, upright: true, cost_of_transport: 2.894946}
    - {theta_hat: 0.338263, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.051745, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 1.971414, stride_m: 0.026248, upright: true, cost_of_transport: 7.651887}
    - {theta_hat: 0.422829, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -0.05393, lateral_mps: 0.0, yaw_rate_rps: -0.0,
      stride_hz: 4.807692, stride_m: -0.011217, upright: true}
    - {theta_hat: 0.422829, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: -0.011725, lateral_mps: 0.0, yaw_rate_rps: -0.0,
      stride_hz: 3.081664, stride_m: -0.003805, upright: true}
    - {theta_hat: 0.422829, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.146952, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 2.635046, stride_m: 0.055768, upright: true, cost_of_transport: 2.969226}
    - {theta_hat: 0.422829, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.170596, lateral_mps: -0.0, yaw_rate_rps: 0.0,
      stride_hz: 2.638522, stride_m: 0.064656, upright: true, cost_of_transport: 2.837316}
  6:
    base:
      theta_hat: 0.280889
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [0.158801, -0.373474]
      - [0.158801, -0.373474]
      - [-0.09832, 0.468355]
      - [-0.09832, 0.468355]
    points:
    - {theta_hat: 0.210667, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.01584, lateral_mps: 2.1e-05, yaw_rate_rps: -0.000228,
      stride_hz: 7.246377, stride_m: 0.002186, upright: true, cost_of_transport: 31.038141}
    - {theta_hat: 0.210667, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.038168, lateral_mps: -0.000804, yaw_rate_rps: 0.001923,
      stride_hz: 6.849315, stride_m: 0.005573, upright: true, cost_of_transport: 14.404029}
    - {theta_hat: 0.210667, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.052572, lateral_mps: 0.004564, yaw_rate_rps: 0.000157,
      stride_hz: 7.142857, stride_m: 0.00736, upright: true, cost_of_transport: 11.94841}
    - {theta_hat: 0.210667, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.029667, lateral_mps: -0.00994, yaw_rate_rps: 0.109137,
      stride_hz: 4.250797, stride_m: 0.006979, upright: false, cost_of_transport: 15.68491}
    - {theta_hat: 0.280889, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.014548, lateral_mps: 3.1e-05, yaw_rate_rps: 0.001978,
      stride_hz: 6.578947, stride_m: 0.002211, upright: true, cost_of_transport: 40.606793}
    - {theta_hat: 0.280889, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.036052, lateral_mps: 0.000947, yaw_rate_rps: 3.2e-05,
      stride_hz: 6.097561, stride_m: 0.005913, upright: true, cost_of_transport: 17.165027}
    - {theta_hat: 0.280889, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.055187, lateral_mps: 0.000303, yaw_rate_rps: -0.001155,
      stride_hz: 6.369427, stride_m: 0.008664, upright: true, cost_of_transport: 13.102089}
    - {theta_hat: 0.280889, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.060672, lateral_mps: -0.013852, yaw_rate_rps: -0.003622,
      stride_hz: 6.153846, stride_m: 0.009859, upright: true, cost_of_transport: 12.400699}
    - {theta_hat: 0.351111, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: 0.009053, lateral_mps: 0.00017, yaw_rate_rps: 0.000285,
      stride_hz: 5.952381, stride_m: 0.001521, upright: true, cost_of_transport: 73.306044}
    - {theta_hat: 0.351111, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.031314, lateral_mps: -9.4e-05, yaw_rate_rps: -0.002308,
      stride_hz: 5.555556, stride_m: 0.005637, upright: true, cost_of_transport: 21.82253}
    - {theta_hat: 0.351111, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.046336, lateral_mps: 0.004331, yaw_rate_rps: 0.012764,
      stride_hz: 5.347594, stride_m: 0.008665, upright: true, cost_of_transport: 15.75691}
    - {theta_hat: 0.351111, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.064323, lateral_mps: -0.001623, yaw_rate_rps: -0.010844,
      stride_hz: 5.633803, stride_m: 0.011417, upright: true, cost_of_transport: 13.045222}
