# Simulation 2 of Li, Hou & Cheah (ICARCV 2010): a shrinking sphere region takes ODIN
# through a pipe that narrows from 3.8 m to 2 m diameter (paper Figs. 9-13).
# [paper] = as stated in the paper (SPEC.md); [assumed] = left open by the paper.
# The paper's gains make this loop stiff too, so it uses integrator auto (DOP853, then CVODES BDF);
# configs/pipe.yaml is the tuned variant for RK4 at 1 kHz.
name: paper_pipe
description: "Paper sim 2: shrinking sphere through a narrowing pipe, paper gains exactly as stated"

vehicle:
  hull_radius: 0.315       # m, ODIN's 0.63 m sphere; used for the pipe clearance
  # all model parameters: ODIN defaults of odin.md 4.1 [assumed]

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]  # [assumed]
  gain: 10                 # Ld = 10 I_9 [paper]
  initial_estimate: 0.5    # theta_hat(0) = 0.5 theta_d [assumed]

controller:
  Kv: [300, 300, 300, 50, 50, 50]   # [paper]
  alpha: 1                          # [paper]

reference:
  eta_o: ["5 - 0.1*t", -2, 3, 0, 0, 0]                     # [paper]
  scaling: ["1 + 0.1*t", "1 + 0.1*t", "1 + 0.1*t", 1, 1, 1] # S1 = (1 + 0.1 t) I_3, S2 = I [paper]

regions:
  - type: sphere           # (x_S - x_o)^2 + (y_S - y_o)^2 + (z_S - z_o)^2 <= R^2 [paper]
    radius: 1.2            # m; the region's radius in eta is R / (1 + 0.1 t)
    kp: 2000               # [paper] kp entries 1-3
  - type: box              # [assumed] the orientation region: the same +-0.05 rad as sim 1
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: [700, 700, 700]    # [paper] kp entries 4-6

initial_state:
  eta: [7, -1.2, 3.6, "pi/36", "-pi/36", "pi/18"]   # [assumed] inside the larger pipe, 1 m off its axis
  v: [0, 0, 0, 0, 0, 0]                             # [assumed]

simulation:
  duration: 65
  integrator: auto         # compiled DOP853 through the oscillatory start, CVODES BDF once stiff
  rtol: 1.0e-10            # accuracy against a converged reference (DOP853 1e-14, then BDF 1e-12):
  atol: 1.0e-10            # benchmarks/results/stiff.md
  sanity:                  # the paper's gains drive ODIN to 2e4-5e4 m/s within the first 50 us
    max_speed: 1.0e5       # m/s: above that, call it divergence (checked at every DOP853 step)
  output_step: 0.01

pipe:                       # [paper] diameters; [assumed] where the joint is
  large_diameter: 3.8       # m
  small_diameter: 2.0       # m
  joint_x: 2.5              # m: the reference passes it at t = 25 s, when the region radius is
                            # 1.2/3.5 = 0.34 m, below the 1.0 - 0.315 = 0.685 m the hull allows
  center: [-2, 3]           # (y, z) of the pipe axis, through the reference path
  x_start: 8.0
  x_end: -2.0

plots:
  instants: [0, 20, 25, 55, 65]   # paper Figs. 9-13
  error_window: 20
