# Gait map (ebert-sim gaitmap): per mode, theta_hat x [0.75, 1.0, 1.25] and steps x [0.5, 0.75, 1.0, 1.25] of the locomotion rows of
# config/controller_robust.yaml, free feet on flat ground, 3 s excitation + 17 s stepping per point,
# speeds over its last 10 s.
# Generated 2026-12-20T16:24:17Z at git 9a7647c; model hash 263dd53362a8d8d0. Simulation only: not measured on the robot.
source:
  generated_utc: '2026-12-20T16:24:17Z'
  code_version: git 9a7647c
  model_hash: 263dd53362a8d8d0
  controller_config: config/controller_robust.yaml
  profile: sim
  excite_seconds: 3.0
  step_seconds: 17.0
  window_seconds: 10.0
  theta_hat_factors: [0.75, 1.0, 1.25]
  step_scales: [0.5, 0.75, 1.0, 1.25]
  feet: free
  ground: flat plane, friction 1 (the simulation's)
  study: ebert_gaitmap_sim_6b7fc1093d
  cost_of_transport: measured
modes:
  1:
    base:
      theta_hat: 0.099434
      eps_tau: 0.1
      velocity_limit: 3.0
      step:
      - [-0.059406, -0.323026]
      - [-0.059406, -0.323026]
      - [0.071889, 0.429819]
      - [0.071889, 0.429819]
    points:
    - {theta_hat: 0.074575, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.008982, velocity_min_mps: 0.00876, lateral_mps: -0.002196,
      yaw_rate_rps: 0.001551, stride_hz: 1.564945, stride_m: 0.00639, upright: true, cost_of_transport: 4.915073}
    - {theta_hat: 0.074575, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.027191, velocity_min_mps: 0.027152,
      lateral_mps: 0.000544, yaw_rate_rps: -0.000536, stride_hz: 1.510574, stride_m: 0.018709, upright: true, cost_of_transport: 2.472463}
    - {theta_hat: 0.074575, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.042858, velocity_min_mps: 0.041334, lateral_mps: 0.00685,
      yaw_rate_rps: 0.005575, stride_hz: 1.454545, stride_m: 0.030134, upright: true, cost_of_transport: 2.085428}
    - {theta_hat: 0.074575, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.00187, velocity_min_mps: -0.000354,
      lateral_mps: 0.002572, yaw_rate_rps: -0.001209, stride_hz: 1.716738, stride_m: 0.0033, upright: true, cost_of_transport: 4.713785}
    - {theta_hat: 0.099434, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.010755, velocity_min_mps: 0.010753, lateral_mps: 0.000166,
      yaw_rate_rps: -4.2e-05, stride_hz: 4.343105, stride_m: 0.002694, upright: true, cost_of_transport: 4.819239}
    - {theta_hat: 0.099434, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.029985, velocity_min_mps: 0.026513, lateral_mps: -0.000601,
      yaw_rate_rps: 0.001416, stride_hz: 1.38217, stride_m: 0.022054, upright: true, cost_of_transport: 2.39476}
    - {theta_hat: 0.099434, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.043956, velocity_min_mps: 0.038041, lateral_mps: 0.007941,
      yaw_rate_rps: 0.013388, stride_hz: 1.357773, stride_m: 0.032896, upright: true, cost_of_transport: 2.10504}
    - {theta_hat: 0.099434, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.052636, velocity_min_mps: 0.051801, lateral_mps: 0.005068,
      yaw_rate_rps: 0.002023, stride_hz: 1.466276, stride_m: 0.037368, upright: true, cost_of_transport: 2.174076}
    - {theta_hat: 0.124293, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: 0.011917, velocity_min_mps: 0.010143, lateral_mps: -0.000518,
      yaw_rate_rps: 0.000466, stride_hz: 1.392758, stride_m: 0.009075, upright: true, cost_of_transport: 4.937844}
    - {theta_hat: 0.124293, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.030886, velocity_min_mps: 0.028839,
      lateral_mps: 0.00196, yaw_rate_rps: -0.000109, stride_hz: 1.292825, stride_m: 0.02472, upright: true, cost_of_transport: 2.421012}
    - {theta_hat: 0.124293, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.043917, velocity_min_mps: 0.035564, lateral_mps: -0.011583,
      yaw_rate_rps: -0.022629, stride_hz: 1.269841, stride_m: 0.034967, upright: true, cost_of_transport: 2.17776}
    - {theta_hat: 0.124293, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.049589, velocity_min_mps: 0.042479,
      lateral_mps: -0.013803, yaw_rate_rps: -0.022162, stride_hz: 1.274697, stride_m: 0.039057, upright: true, cost_of_transport: 2.307947}
  2:
    base:
      theta_hat: 0.18048
      eps_tau: 0.1
      velocity_limit: 4.800675
      step:
      - [0.16714, -0.437619]
      - [0.16714, -0.437619]
      - [-0.219175, -0.385673]
      - [-0.219175, -0.385673]
    points:
    - {theta_hat: 0.13536, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: -0.010523, velocity_min_mps: -0.032797,
      lateral_mps: -0.0, yaw_rate_rps: 0.0, upright: true}
    - {theta_hat: 0.13536, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.014734, velocity_min_mps: -0.010013,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 1.618123, stride_m: 0.010481, upright: true, cost_of_transport: 9.182105}
    - {theta_hat: 0.13536, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.112219, velocity_min_mps: 0.110601, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.972387, stride_m: 0.056245, upright: true, cost_of_transport: 2.386096}
    - {theta_hat: 0.13536, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.067826, velocity_min_mps: 0.007524, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.66113, stride_m: 0.036387, upright: false, cost_of_transport: 3.598062}
    - {theta_hat: 0.18048, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: -0.007931, velocity_min_mps: -0.014569, lateral_mps: -0.0,
      yaw_rate_rps: 0.0, upright: true}
    - {theta_hat: 0.18048, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.026069, velocity_min_mps: 0.007609, lateral_mps: -0.0,
      yaw_rate_rps: -0.0, stride_hz: 1.564945, stride_m: 0.014004, upright: true, cost_of_transport: 7.518994}
    - {theta_hat: 0.18048, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.149125, velocity_min_mps: 0.147595, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.980198, stride_m: 0.073612, upright: true, cost_of_transport: 1.964222}
    - {theta_hat: 0.18048, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: -1.0e-06, velocity_min_mps: -3.0e-06, lateral_mps: -0.0,
      yaw_rate_rps: -0.0, stride_hz: 1.090513, stride_m: -0.011293, upright: false}
    - {theta_hat: 0.2256, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -0.000679, velocity_min_mps: -0.004674, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.472754, stride_m: -0.004449, upright: true}
    - {theta_hat: 0.2256, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.023175, velocity_min_mps: 0.02006, lateral_mps: -0.0,
      yaw_rate_rps: -0.0, stride_hz: 1.52207, stride_m: 0.013825, upright: true, cost_of_transport: 8.35329}
    - {theta_hat: 0.2256, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.157869, velocity_min_mps: 0.147918, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.92123, stride_m: 0.076887, upright: true, cost_of_transport: 1.967764}
    - {theta_hat: 0.2256, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.088141, velocity_min_mps: -0.060926, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.870907, stride_m: 0.049869, upright: false, cost_of_transport: 2.930184}
  3:
    base:
      theta_hat: 0.061751
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [-0.053226, -0.57128]
      - [-0.053226, -0.57128]
      - [-0.031016, 0.327534]
      - [-0.031016, 0.327534]
    points:
    - {theta_hat: 0.046313, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: -9.8e-05, velocity_min_mps: -0.000102,
      lateral_mps: 3.9e-05, yaw_rate_rps: 0.001304, upright: true, cost_of_transport: 113.364369}
    - {theta_hat: 0.046313, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.012761, velocity_min_mps: 0.011956,
      lateral_mps: 0.006142, yaw_rate_rps: -0.005316, stride_hz: 1.757469, stride_m: 0.00799, upright: true, cost_of_transport: 8.366177}
    - {theta_hat: 0.046313, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.066483, velocity_min_mps: 0.065587, lateral_mps: 0.006406,
      yaw_rate_rps: -0.007285, stride_hz: 1.749781, stride_m: 0.038286, upright: true, cost_of_transport: 2.447905}
    - {theta_hat: 0.046313, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.0, velocity_min_mps: -0.0, lateral_mps: 0.0,
      yaw_rate_rps: -0.0, stride_hz: 3.149606, stride_m: 0.001374, upright: false, cost_of_transport: 5.884716}
    - {theta_hat: 0.061751, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: -8.0e-05, velocity_min_mps: -9.2e-05, lateral_mps: -0.000392,
      yaw_rate_rps: -0.000994, upright: true, cost_of_transport: 99.005807}
    - {theta_hat: 0.061751, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.012141, velocity_min_mps: 0.011958, lateral_mps: -0.00123,
      yaw_rate_rps: -0.00183, stride_hz: 1.792115, stride_m: 0.007467, upright: true, cost_of_transport: 8.970154}
    - {theta_hat: 0.061751, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.064593, velocity_min_mps: 0.064367, lateral_mps: 0.002529,
      yaw_rate_rps: -0.00216, stride_hz: 1.785714, stride_m: 0.036168, upright: true, cost_of_transport: 2.621607}
    - {theta_hat: 0.061751, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.0, velocity_min_mps: -0.0, lateral_mps: 0.0,
      yaw_rate_rps: -0.0, stride_hz: 2.541296, stride_m: 0.001219, upright: false, cost_of_transport: 9.226817}
    - {theta_hat: 0.077189, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -3.0e-05, velocity_min_mps: -6.1e-05, lateral_mps: 5.1e-05,
      yaw_rate_rps: -2.1e-05, upright: true, cost_of_transport: 99.422917}
    - {theta_hat: 0.077189, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.013158, velocity_min_mps: 0.01287, lateral_mps: -0.003812,
      yaw_rate_rps: 0.002969, stride_hz: 1.855288, stride_m: 0.007747, upright: true, cost_of_transport: 8.544089}
    - {theta_hat: 0.077189, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.061664, velocity_min_mps: 0.059929, lateral_mps: 0.003494,
      yaw_rate_rps: -0.005341, stride_hz: 1.823985, stride_m: 0.034626, upright: true, cost_of_transport: 2.72701}
    - {theta_hat: 0.077189, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: -0.003329, velocity_min_mps: -0.076827,
      lateral_mps: -0.08908, yaw_rate_rps: -0.151861, stride_hz: 1.603206, stride_m: 0.019131, upright: true, cost_of_transport: 6.397719}
  4:
    base:
      theta_hat: 0.603656
      eps_tau: 0.0
      velocity_limit: 5.0
      step:
      - [0.165434, -0.054794]
      - [0.165434, -0.054794]
      - [0.134677, 0.141098]
      - [0.134677, 0.141098]
    points:
    - {theta_hat: 0.452742, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.003087, velocity_min_mps: -0.032829,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 0.608643, stride_m: 0.000212, upright: false, cost_of_transport: 331.68856}
    - {theta_hat: 0.452742, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.003484, velocity_min_mps: -0.029122,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 0.61237, stride_m: 8.8e-05, upright: false, cost_of_transport: 832.614762}
    - {theta_hat: 0.452742, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.005543, velocity_min_mps: -0.030608,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 0.597015, stride_m: 0.004873, upright: false, cost_of_transport: 9.54855}
    - {theta_hat: 0.452742, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.005577, velocity_min_mps: -0.030672,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 0.597015, stride_m: 0.004911, upright: false, cost_of_transport: 9.490765}
    - {theta_hat: 0.603656, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.060773, velocity_min_mps: 0.059462, lateral_mps: -0.000209,
      yaw_rate_rps: -0.000278, stride_hz: 2.157497, stride_m: 0.031452, upright: true, cost_of_transport: 5.746172}
    - {theta_hat: 0.603656, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.137475, velocity_min_mps: 0.087289, lateral_mps: 0.034641,
      yaw_rate_rps: 0.076606, stride_hz: 1.907487, stride_m: 0.073689, upright: true, cost_of_transport: 2.851178}
    - {theta_hat: 0.603656, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.063221, velocity_min_mps: -0.15001, lateral_mps: -0.060885,
      yaw_rate_rps: -0.274895, stride_hz: 1.980198, stride_m: 0.059574, upright: true, cost_of_transport: 3.622005}
    - {theta_hat: 0.603656, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.204452, velocity_min_mps: 0.11386, lateral_mps: -0.073651,
      yaw_rate_rps: -0.087767, stride_hz: 2.074689, stride_m: 0.10365, upright: true, cost_of_transport: 2.071842}
    - {theta_hat: 0.75457, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: 0.009399, velocity_min_mps: -0.126541, lateral_mps: 0.045333,
      yaw_rate_rps: 0.113096, stride_hz: 1.904762, stride_m: 0.031111, upright: false, cost_of_transport: 5.836354}
    - {theta_hat: 0.75457, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.027166, velocity_min_mps: -0.116833,
      lateral_mps: 0.000496, yaw_rate_rps: -0.520175, stride_hz: 1.98906, stride_m: 0.039178, upright: true, cost_of_transport: 6.38889}
    - {theta_hat: 0.75457, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: -0.006983, velocity_min_mps: -0.13694, lateral_mps: 0.006729,
      yaw_rate_rps: -0.524154, stride_hz: 2.076843, stride_m: 0.033116, upright: true, cost_of_transport: 7.378835}
    - {theta_hat: 0.75457, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.069308, velocity_min_mps: -0.097759,
      lateral_mps: -0.139725, yaw_rate_rps: -0.180539, stride_hz: 2.04918, stride_m: 0.061935, upright: true, cost_of_transport: 4.094373}
  5:
    base:
      theta_hat: 0.394155
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [-0.03393, -0.523671]
      - [-0.03393, -0.523671]
      - [-0.246831, 0.414755]
      - [-0.246831, 0.414755]
    points:
    - {theta_hat: 0.295616, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.008839, velocity_min_mps: 0.008229, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 3.816794, stride_m: 0.002689, upright: true, cost_of_transport: 26.732226}
    - {theta_hat: 0.295616, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.1203, velocity_min_mps: 0.117748, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 2.638522, stride_m: 0.044983, upright: true, cost_of_transport: 3.534702}
    - {theta_hat: 0.295616, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.029126, velocity_min_mps: 0.028249, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 1.48368, stride_m: 0.021541, upright: true, cost_of_transport: 10.499851}
    - {theta_hat: 0.295616, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.005157, velocity_min_mps: 0.002203,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 0.959693, stride_m: 0.0134, upright: true, cost_of_transport: 29.319044}
    - {theta_hat: 0.394155, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: -0.02707, velocity_min_mps: -0.028258, lateral_mps: 0.0,
      yaw_rate_rps: -0.0, stride_hz: 4.672897, stride_m: -0.005582, upright: true}
    - {theta_hat: 0.394155, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.150381, velocity_min_mps: 0.147865, lateral_mps: 0.0,
      yaw_rate_rps: 0.0, stride_hz: 2.649007, stride_m: 0.054942, upright: true, cost_of_transport: 2.969741}
    - {theta_hat: 0.394155, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.139843, velocity_min_mps: 0.133597, lateral_mps: -0.0,
      yaw_rate_rps: 0.0, stride_hz: 2.609263, stride_m: 0.053504, upright: true, cost_of_transport: 3.466683}
    - {theta_hat: 0.394155, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.04386, velocity_min_mps: 0.034768, lateral_mps: -0.0,
      yaw_rate_rps: 0.0, stride_hz: 0.650195, stride_m: 0.077165, upright: true, cost_of_transport: 7.245223}
    - {theta_hat: 0.492694, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -0.063819, velocity_min_mps: -0.064631,
      lateral_mps: 0.0, yaw_rate_rps: -0.0, stride_hz: 4.56621, stride_m: -0.013743, upright: true}
    - {theta_hat: 0.492694, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: -0.02234, velocity_min_mps: -0.024169,
      lateral_mps: -0.0, yaw_rate_rps: -0.0, stride_hz: 4.149378, stride_m: -0.004776, upright: true}
    - {theta_hat: 0.492694, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.137339, velocity_min_mps: 0.133584, lateral_mps: -0.0,
      yaw_rate_rps: 0.0, stride_hz: 2.840909, stride_m: 0.04632, upright: true, cost_of_transport: 3.513835}
    - {theta_hat: 0.492694, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: 0.165994, velocity_min_mps: 0.161504,
      lateral_mps: -0.0, yaw_rate_rps: 0.0, stride_hz: 2.580645, stride_m: 0.059694, upright: true, cost_of_transport: 3.365714}
  6:
    base:
      theta_hat: 0.529778
      eps_tau: 0.1
      velocity_limit: 5.0
      step:
      - [0.155745, -0.420014]
      - [0.155745, -0.420014]
      - [-0.043262, 0.666187]
      - [-0.043262, 0.666187]
    points:
    - {theta_hat: 0.397334, theta_hat_factor: 0.75, step_scale: 0.5, velocity_mps: 0.013518, velocity_min_mps: 0.013503, lateral_mps: -0.000145,
      yaw_rate_rps: 0.001076, stride_hz: 5.524862, stride_m: 0.002585, upright: true, cost_of_transport: 50.344362}
    - {theta_hat: 0.397334, theta_hat_factor: 0.75, step_scale: 0.75, velocity_mps: 0.050477, velocity_min_mps: 0.050464,
      lateral_mps: 0.001856, yaw_rate_rps: -0.000493, stride_hz: 5.263158, stride_m: 0.009653, upright: true, cost_of_transport: 15.135123}
    - {theta_hat: 0.397334, theta_hat_factor: 0.75, step_scale: 1.0, velocity_mps: 0.057491, velocity_min_mps: 0.056434, lateral_mps: 0.01024,
      yaw_rate_rps: 0.017518, stride_hz: 5.420054, stride_m: 0.010987, upright: true, cost_of_transport: 14.642289}
    - {theta_hat: 0.397334, theta_hat_factor: 0.75, step_scale: 1.25, velocity_mps: 0.070967, velocity_min_mps: 0.068938,
      lateral_mps: 0.008528, yaw_rate_rps: 0.008626, stride_hz: 5.319149, stride_m: 0.013518, upright: true, cost_of_transport: 12.352704}
    - {theta_hat: 0.529778, theta_hat_factor: 1.0, step_scale: 0.5, velocity_mps: 0.001508, velocity_min_mps: 0.001469, lateral_mps: 0.000198,
      yaw_rate_rps: -0.001336, stride_hz: 4.504505, stride_m: 0.000536, upright: true, cost_of_transport: 312.290045}
    - {theta_hat: 0.529778, theta_hat_factor: 1.0, step_scale: 0.75, velocity_mps: 0.033921, velocity_min_mps: 0.033873, lateral_mps: 0.00041,
      yaw_rate_rps: 4.5e-05, stride_hz: 4.237288, stride_m: 0.00816, upright: true, cost_of_transport: 22.644672}
    - {theta_hat: 0.529778, theta_hat_factor: 1.0, step_scale: 1.0, velocity_mps: 0.082693, velocity_min_mps: 0.08187, lateral_mps: 0.002857,
      yaw_rate_rps: 0.001289, stride_hz: 3.937008, stride_m: 0.021071, upright: true, cost_of_transport: 9.847944}
    - {theta_hat: 0.529778, theta_hat_factor: 1.0, step_scale: 1.25, velocity_mps: 0.096986, velocity_min_mps: 0.09569, lateral_mps: -0.002024,
      yaw_rate_rps: -0.008892, stride_hz: 4.301075, stride_m: 0.022682, upright: true, cost_of_transport: 9.829011}
    - {theta_hat: 0.662222, theta_hat_factor: 1.25, step_scale: 0.5, velocity_mps: -0.023085, velocity_min_mps: -0.023372,
      lateral_mps: -0.000551, yaw_rate_rps: -0.000339, stride_hz: 3.816794, stride_m: -0.005688, upright: true}
    - {theta_hat: 0.662222, theta_hat_factor: 1.25, step_scale: 0.75, velocity_mps: 0.022645, velocity_min_mps: 0.021811,
      lateral_mps: -0.000969, yaw_rate_rps: 0.001598, stride_hz: 3.649635, stride_m: 0.006534, upright: true, cost_of_transport: 34.408705}
    - {theta_hat: 0.662222, theta_hat_factor: 1.25, step_scale: 1.0, velocity_mps: 0.067478, velocity_min_mps: 0.066826, lateral_mps: 0.00231,
      yaw_rate_rps: 0.002341, stride_hz: 1.724138, stride_m: 0.039331, upright: true, cost_of_transport: 12.401293}
    - {theta_hat: 0.662222, theta_hat_factor: 1.25, step_scale: 1.25, velocity_mps: -9.7e-05, velocity_min_mps: -0.000111,
      lateral_mps: -3.5e-05, yaw_rate_rps: -2.4e-05, stride_hz: 2.277904, stride_m: 0.002832, upright: false, cost_of_transport: 97.180757}
