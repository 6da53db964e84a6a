# The paper's first task (moving cube, configs/cube.yaml) on a BlueROV2 Heavy: von Benzon et al.
# (2022) parameters (vehicle preset bluerov2_heavy, every number cited in
# regiontrack/presets/bluerov2_heavy.yaml), the general 6-DOF structure, 23 adapted parameters
# and the vehicle's 8 T200 thrusters at 16 V (+50 N / -40 N, 2 N dead band) with
# saturation-aware allocation.
# What changed from configs/cube.yaml, and why:
#  - the vehicle is ~7x lighter than ODIN (M = 20-32 kg per axis, 0.37-0.59 kg m^2) and its
#    roll/pitch righting moment is ~1.3 N m instead of 61 N m: the attitude box must be held
#    by the controller, not by gravity. Kv is scaled down accordingly.
#  - the position box is 0.2 m (the vehicle is 0.46 x 0.58 x 0.38 m; ODIN is a 0.63 m sphere).
#  - the position box is stiffer at its boundary (kp 100, quadratic layer potential_limit
#    0.0012 m^2 of f) and the far-field reference speed a little smaller (kp * limit = 0.12
#    instead of 0.25), so the approach stays within what 8 x T200 can push against the
#    quadratic drag (X_u|u| = 141 N s^2/m^2). With kp 20 (cube.yaml's) the 50 %-off damping
#    estimates hold the vehicle 1-2 mm outside the moving box for 30-50 s.
#  - Ld per parameter, matched to each parameter's scale (V is 0.0134 m^3; its regressor
#    column is rho g ~ 1e4 N/m^3).
name: bluerov2_cube
description: "Paper sim 1 (moving cube) on a BlueROV2 Heavy with 8 T200 thrusters"

vehicle:
  preset: bluerov2_heavy   # von Benzon et al. 2022, Table A1 (regiontrack/presets/bluerov2_heavy.yaml)

adaptation:
  # the preset's default: everything the dynamics are linear in (CG, CB, rho, g known)
  parameters: [m, I_x, I_y, I_z, X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot,
               X_u, Y_v, Z_w, K_p, M_q, N_r, X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr, V]
  gain: [2, 0.02, 0.02, 0.02, 2, 2, 2, 0.02, 0.02, 0.02,
         5, 5, 5, 0.05, 0.05, 0.05, 20, 20, 20, 0.2, 0.2, 0.2, 1.0e-8]
  initial_estimate: 0.5    # theta_hat(0) = 0.5 theta_d, as in configs/cube.yaml [assumed]

controller:
  Kv: [100, 100, 100, 6, 6, 6]   # cube.yaml: [500, 500, 500, 20, 20, 20] for ODIN (M 7-10x larger)
  alpha: 1

reference:
  eta_o: ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0]   # paper
  scaling: [1, 1, 1, 1, 1, 1]

regions:
  - type: box
    coordinates: [x, y, z]
    half_widths: [0.2, 0.2, 0.2]   # m
    kp: 100
    potential_limit: 0.0012        # m^2 of f: linear beyond |d| = 0.203 m
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]   # rad (paper)
    kp: 200
    potential_limit: 0.003

initial_state:
  eta: [7, -3, 1, "pi/18", "-pi/18", "pi/12"]   # paper
  v: [0, 0, 0, 0, 0, 0]

simulation:
  duration: 65
  integrator: rk4
  step: 0.001
  output_step: 0.01

metrics:
  entry_tolerance: 1.0e-3

plots:
  instants: [0, 5, 35, 65]
  error_window: 20

plant:
  # the preset's 8 T200 (von Benzon geometry, +50 N / -40 N at 16 V), allocated by bounded
  # least squares (regiontrack/thrusters.py); the controller itself commands tau.
  # The preset's uncompensated 2 N ESC dead band is off here: with `dead_band: 2.0` the
  # 0.98 N net weight (0.25 N per vertical thruster) and the sub-newton attitude moments
  # cannot be produced, and x and theta never settle within 1 mm / 1 mrad (measured).
  thrusters:
    allocation: saturation_aware
