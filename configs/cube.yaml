# Simulation 1 (moving cube) with tuned gains: runs with fixed-step RK4 at 1 kHz and
# reproduces the paper's qualitative claim (every error inside its bound within about
# 10 s, yaw last). What changed from configs/paper_cube.yaml, and why:
#  - the region potential is the bounded-gradient shape (potential_limit): quadratic in
#    f_i up to the limit, linear beyond (C^1). With the paper's max(0, f)^2 the region
#    error grows like the cube of the distance, so from 2 m away the paper's kp gives a
#    reference velocity of ~1e4 m/s and ~1e7 N, and no single kp is both gentle far away
#    and quick near the boundary (measured: see README).
#  - the box is split in two entries (position, attitude) so each has its own limit;
#    the set of region functions is the paper's: one per coordinate.
#  - kp = 20 (position) and 200 (attitude) instead of 1000 / 3000; Kv rotational 20.
# Everything else (reference, region size, initial pose, Ld, alpha) is the paper's.
name: cube
description: "Paper sim 1 (moving cube), tuned for RK4 at 1 kHz"

vehicle:
  hull_radius: 0.315       # m; model parameters: ODIN defaults (odin.md 4.1) [assumed]

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10                 # Ld = 10 I_9 (paper)
  initial_estimate: 0.5    # theta_hat(0) = 0.5 theta_d [assumed]

controller:
  Kv: [500, 500, 500, 20, 20, 20]   # paper: [500, 500, 500, 10, 10, 10]
  alpha: 1                          # paper

reference:
  eta_o: ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0]   # paper
  scaling: [1, 1, 1, 1, 1, 1]                                         # paper

regions:
  - type: box
    coordinates: [x, y, z]
    half_widths: [0.3, 0.3, 0.3]   # m (paper)
    kp: 20                         # paper: 1000
    potential_limit: 0.0125        # m^2 of f: linear beyond |d| = 0.32 m
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]   # rad (paper)
    kp: 200                           # paper: 3000
    potential_limit: 0.003            # rad^2 of f: linear beyond |d| = 0.074 rad

initial_state:
  eta: [7, -3, 1, "pi/18", "-pi/18", "pi/12"]   # paper
  v: [0, 0, 0, 0, 0, 0]

simulation:
  duration: 65
  integrator: rk4
  step: 0.001              # s (1 kHz)
  output_step: 0.01        # s

metrics:
  entry_tolerance: 1.0e-3

plots:
  instants: [0, 5, 35, 65]
  error_window: 20
