# Controller parameters (published, docs/method.md section 5), per profile. Excitation rows are the
# standing-pose mode comparison; locomotion rows are the stepping-pose gaits.
# Units: velocity_limit rad/s (<= 5, the hardware maximum), theta_hat rad, eps_tau N m,
# step [FR, FL, HR, HL] x [hip, knee] rad (shoulders take no step).
common:
  rate_hz: 1000
  ramp_time: 4.0            # s, theta_hat raised from 0 to its target in RAMP
  stop_rate: 0.5            # rad/s, return to theta0 in STOP
  input_timeout: 0.02       # s, older control-signal input -> hold
  joy_timeout: 0.5          # s without a pressed deadman (teleop's deadman topic) while required -> STOP, HOLD
  # tau_z's equilibrium offset: model (the modes file's tau_eq, massless legs) or measured
  # (tau_z averaged for tau_eq_settle s standing at theta0 before each kick from rest)
  tau_eq: model
  tau_eq_settle: 0.5        # s

profiles:
  sim:
    deadman_required: false   # scripted runs and the simulation move without a gamepad
    excitation:
      1: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      2: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      3: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      4: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
      5: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
      6: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.05}
    locomotion:
      1: {velocity_limit: 3.0, theta_hat: 0.05, eps_tau: 0.1, step: [[-0.25, -0.25], [-0.30, -0.30], [-0.07, -0.07], [-0.13, -0.13]]}
      2: {velocity_limit: 2.0, theta_hat: 0.2, eps_tau: 0.1, step: [[-0.25, -0.25], [-0.15, -0.15], [-0.25, -0.25], [-0.15, -0.15]]}
      3: {velocity_limit: 5.0, theta_hat: 0.1, eps_tau: 0.1, step: [[0.0, 0.0], [-0.30, -0.30], [0.0, 0.0], [-0.10, -0.10]]}
      4: {velocity_limit: 5.0, theta_hat: 0.7, eps_tau: 0.0, step: [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]}
      5: {velocity_limit: 5.0, theta_hat: 0.2, eps_tau: 0.1, step: [[0.30, 0.30], [-0.30, -0.30], [0.35, 0.35], [-0.40, -0.40]]}
      6: {velocity_limit: 5.0, theta_hat: 0.3, eps_tau: 0.1, step: [[-0.20, -0.20], [-0.30, -0.30], [-0.20, -0.20], [0.15, 0.15]]}
  hardware:
    deadman_required: true    # nothing moves without a held deadman (teleop) seen within joy_timeout
    excitation:
      1: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      2: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      3: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.05}
      4: {velocity_limit: 1.0, theta_hat: 0.1, eps_tau: 0.0}
      5: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.0}
      6: {velocity_limit: 1.0, theta_hat: 0.05, eps_tau: 0.0}
    # M2 and M5 were not realisable on hardware (belt slip): no locomotion rows.
    locomotion:
      1: {velocity_limit: 3.0, theta_hat: 0.03, eps_tau: 0.1, step: [[-0.07, -0.07], [-0.15, -0.15], [-0.07, -0.07], [-0.25, -0.25]]}
      3: {velocity_limit: 5.0, theta_hat: 0.1, eps_tau: 0.1, step: [[0.0, 0.0], [-0.25, -0.25], [0.0, 0.0], [-0.25, -0.25]]}
      4: {velocity_limit: 3.5, theta_hat: 0.4, eps_tau: 0.1, step: [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]}
      6: {velocity_limit: 5.0, theta_hat: 0.1, eps_tau: 0.1, step: [[0.0, 0.0], [-0.30, -0.30], [0.0, 0.0], [-0.30, -0.30]]}
