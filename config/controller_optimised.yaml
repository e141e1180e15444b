# Controller parameters with the sim locomotion rows of M1, M3, M4, M5, M6 from 150-trial CMA-ES
# studies (ebert-sim optimise --trials 150 --workers 2, see README); M2 gained nothing and keeps
# its published row. Everything else is config/controller.yaml as published.
common: {rate_hz: 1000.0, ramp_time: 4.0, stop_rate: 0.5, input_timeout: 0.02, joy_timeout: 0.5, tau_eq: model,
  tau_eq_settle: 0.5}
profiles:
  sim:
    deadman_required: false
    excitation:
      1: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      2: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      3: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      4: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
      5: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
      6: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
    locomotion:
      1:
        velocity_limit: 3.0
        theta_hat: 0.071268
        eps_tau: 0.1
        step:
        - [-0.033906, -0.210033]
        - [-0.033906, -0.210033]
        - [0.044093, 0.399577]
        - [0.044093, 0.399577]
      2:
        velocity_limit: 2.0
        theta_hat: 0.2
        eps_tau: 0.1
        step:
        - [-0.25, -0.25]
        - [-0.15, -0.15]
        - [-0.25, -0.25]
        - [-0.15, -0.15]
      3:
        velocity_limit: 5.0
        theta_hat: 0.090611
        eps_tau: 0.1
        step:
        - [0.041991, -0.647886]
        - [0.041991, -0.647886]
        - [-0.035308, 0.380014]
        - [-0.035308, 0.380014]
      4:
        velocity_limit: 5.0
        theta_hat: 0.857837
        eps_tau: 0.0
        step:
        - [-0.201437, -0.133211]
        - [-0.201437, -0.133211]
        - [-0.140851, 0.085067]
        - [-0.140851, 0.085067]
      5:
        velocity_limit: 5.0
        theta_hat: 0.338263
        eps_tau: 0.1
        step:
        - [-0.071415, -0.456541]
        - [-0.071415, -0.456541]
        - [-0.206814, 0.343233]
        - [-0.206814, 0.343233]
      6:
        velocity_limit: 5.0
        theta_hat: 0.280889
        eps_tau: 0.1
        step:
        - [0.158801, -0.373474]
        - [0.158801, -0.373474]
        - [-0.09832, 0.468355]
        - [-0.09832, 0.468355]
  hardware:
    deadman_required: true
    excitation:
      1: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      2: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      3: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      4: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.0}
      5: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.0}
      6: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.0}
    locomotion:
      1:
        velocity_limit: 3.0
        theta_hat: 0.03
        eps_tau: 0.1
        step:
        - [-0.07, -0.07]
        - [-0.15, -0.15]
        - [-0.07, -0.07]
        - [-0.25, -0.25]
      3:
        velocity_limit: 5.0
        theta_hat: 0.1
        eps_tau: 0.1
        step:
        - [0.0, 0.0]
        - [-0.25, -0.25]
        - [0.0, 0.0]
        - [-0.25, -0.25]
      4:
        velocity_limit: 3.5
        theta_hat: 0.4
        eps_tau: 0.1
        step:
        - [0.0, 0.0]
        - [0.0, 0.0]
        - [0.0, 0.0]
        - [0.0, 0.0]
      6:
        velocity_limit: 5.0
        theta_hat: 0.1
        eps_tau: 0.1
        step:
        - [0.0, 0.0]
        - [-0.3, -0.3]
        - [0.0, 0.0]
        - [-0.3, -0.3]
