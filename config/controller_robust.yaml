# Controller parameters with locomotion rows from robust CMA-ES studies (sim.robust.optimise_robust:
# mean forward velocity over the nominal model and three perturbed corners, a trial failing if any falls;
# docs/gaits.md). Everything else is config/controller.yaml as published. Rows:
#   M1 robust trial 2 of 10, extensions none, 4 models, mean +0.0416 m/s
#   M2 trial 20 of 52 of a nominal-model CMA-ES (steps +-0.5 rad, theta_hat, eps_tau, velocity limit), eps_tau set back to the published 0.1; the best of 10 robust trials from there (trial 0), 4 models, mean +0.1059 m/s
#   M4 robust trial 19 of 23 from the published row (extensions eps_tau, velocity_limit; 7 models, mean +0.1058 m/s), eps_tau and the velocity limit set back to the published 0 N m and 5 rad/s
#   M3 robust trial 15 of 19 from the optimised row (no extensions; 16 models: the 4 of the trial set and 12 drawn), mean +0.0611 m/s
#   M6 robust trial 22 of 23 from the 7-model robust row (no extensions; 16 models), mean +0.0831 m/s
#   M5 robust trial 9 of 14 from the 4-model robust row (no extensions; 16 models), mean +0.1219 m/s
common: {rate_hz: 1000.0, ramp_time: 4.0, stop_rate: 0.5, input_timeout: 0.02, joy_timeout: 0.5, tau_eq: model, tau_eq_settle: 0.5}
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
        theta_hat: 0.099434
        eps_tau: 0.1
        step:
        - [-0.059406, -0.323026]
        - [-0.059406, -0.323026]
        - [0.071889, 0.429819]
        - [0.071889, 0.429819]
      2:
        velocity_limit: 4.800675
        theta_hat: 0.18048
        eps_tau: 0.1
        step:
        - [0.16714, -0.437619]
        - [0.16714, -0.437619]
        - [-0.219175, -0.385673]
        - [-0.219175, -0.385673]
      3:
        velocity_limit: 5.0
        theta_hat: 0.061751
        eps_tau: 0.1
        step:
        - [-0.053226, -0.57128]
        - [-0.053226, -0.57128]
        - [-0.031016, 0.327534]
        - [-0.031016, 0.327534]
      4:
        velocity_limit: 5.0
        theta_hat: 0.603656
        eps_tau: 0.0
        step:
        - [0.165434, -0.054794]
        - [0.165434, -0.054794]
        - [0.134677, 0.141098]
        - [0.134677, 0.141098]
      5:
        velocity_limit: 5.0
        theta_hat: 0.394155
        eps_tau: 0.1
        step:
        - [-0.03393, -0.523671]
        - [-0.03393, -0.523671]
        - [-0.246831, 0.414755]
        - [-0.246831, 0.414755]
      6:
        velocity_limit: 5.0
        theta_hat: 0.529778
        eps_tau: 0.1
        step:
        - [0.155745, -0.420014]
        - [0.155745, -0.420014]
        - [-0.043262, 0.666187]
        - [-0.043262, 0.666187]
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
