# Simulation 1 of Li, Hou & Cheah (ICARCV 2010): ODIN tracking a moving cube (paper Figs. 3-8).
# Every number marked [paper] is as stated in the paper (SPEC.md, eqs. 24-25);
# [assumed] marks what the paper leaves open and this project settles.
# WARNING: the paper's gains make the loop extremely stiff from this initial pose
# (reference velocity ~1e4 m/s, force ~1e7 N at t = 0); fixed-step RK4 diverges,
# so this config uses integrator auto (compiled DOP853, then CVODES BDF once stiff). See configs/cube.yaml for
# a tuned variant that runs with RK4 at 1 kHz.
name: paper_cube
description: "Paper sim 1: moving cube, paper gains exactly as stated"

vehicle:
  # ODIN defaults (shared/research/odin.md 4.1) are used for every parameter not listed here.
  # [assumed] the paper gives no ODIN numbers.
  parameters:
    m_T: 190.46            # kg, rigid 125 + added 65.46 (sphere, 1/2 rho V)
    I_T: 6.20              # kg m^2, 0.5 m a^2
    d_Lt: 25.0             # N s/m
    d_Qh: 94.0             # N s^2/m^2
    d_Qz: 125.0            # N s^2/m^2
    d_Lr: 5.0              # N m s/rad
    d_Qr: 3.0              # N m s^2/rad^2
    W_minus_B: -9.81       # N (1 kgf positively buoyant)
    zgW_minus_zbB: 61.31   # N m (CG 5 cm below CB)
  hull_radius: 0.315       # m

adaptation:
  # [assumed] the paper adapts 9 parameters but does not list them: odin.md 4.2.
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10                 # Ld = 10 I_9 [paper]
  initial_estimate: 0.5    # theta_hat(0) = 0.5 theta_d [assumed]: a nominal model 50% off

controller:
  Kv: [500, 500, 500, 10, 10, 10]   # [paper]
  alpha: 1                          # [paper]

reference:
  # eta_o(t) [paper]: x_o = 5 + r sin(w t), y_o = -2 + r cos(w t), z_o = 3 + 0.05 t, r = 1 m, w = 0.1 rad/s
  eta_o: ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0]
  scaling: [1, 1, 1, 1, 1, 1]       # S = I_6 [paper]

regions:
  - type: box                       # eqs. (24)-(25) [paper]
    coordinates: [x, y, z, phi, theta, psi]
    half_widths: [0.3, 0.3, 0.3, 0.05, 0.05, 0.05]   # m, m, m, rad, rad, rad
    kp: [1000, 1000, 1000, 3000, 3000, 3000]          # [paper]

initial_state:
  eta: [7, -3, 1, "pi/18", "-pi/18", "pi/12"]   # [paper]
  v: [0, 0, 0, 0, 0, 0]                         # [assumed]

simulation:
  duration: 65             # s (paper's Fig. 8 is at t = 65 s)
  integrator: auto         # compiled DOP853 through the oscillatory start, CVODES BDF once stiff
  rtol: 1.0e-10            # accuracy against a converged reference (DOP853 1e-14, then BDF 1e-12):
  atol: 1.0e-10            # benchmarks/results/stiff.md
  sanity:                  # the paper's gains drive ODIN to 2e4-5e4 m/s within the first 50 us
    max_speed: 1.0e5       # m/s: above that, call it divergence (checked at every DOP853 step)
  output_step: 0.01        # s

metrics:
  entry_tolerance: 1.0e-3  # m or rad beyond the boundary still counts as "inside"

plots:
  instants: [0, 5, 35, 65]  # paper Figs. 5-8
  error_window: 20          # s, paper Figs. 3-4
