# Simulation 2 (shrinking sphere through a narrowing pipe) with tuned gains: runs with
# fixed-step RK4 at 1 kHz and reproduces the paper's qualitative claim (ODIN passes the
# 3.8 m -> 2 m pipe without touching the wall: positive hull clearance throughout).
# What changed from configs/paper_pipe.yaml, and why:
#  - bounded-gradient region potential (potential_limit), for the reason given in
#    configs/cube.yaml: the paper's max(0, f)^2 makes the reference velocity grow like the
#    cube of the distance (measured: ~1e4 m/s and ~1e7 N at t = 0 with the paper's gains);
#  - kp = 300 for the sphere (paper 2000) with the potential linear beyond f = 0.001 m^2;
#    kp = 200 for the attitude box (paper 700) linear beyond f = 0.003 rad^2;
#  - Kv rotational 20 (paper 50).
# Everything else (reference, scaling, sphere radius, Ld, alpha, pipe) is as in paper_pipe.yaml.
name: pipe
description: "Paper sim 2 (shrinking sphere through a narrowing pipe), tuned for RK4 at 1 kHz"

vehicle:
  hull_radius: 0.315       # m

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10                 # Ld = 10 I_9 (paper)
  initial_estimate: 0.5    # [assumed]

controller:
  Kv: [300, 300, 300, 20, 20, 20]   # paper: [300, 300, 300, 50, 50, 50]
  alpha: 1

reference:
  eta_o: ["5 - 0.1*t", -2, 3, 0, 0, 0]                     # paper
  scaling: ["1 + 0.1*t", "1 + 0.1*t", "1 + 0.1*t", 1, 1, 1] # paper

regions:
  - type: sphere
    radius: 1.2            # m (paper); radius in eta: 1.2 / (1 + 0.1 t)
    kp: 300                # paper: 2000
    potential_limit: 0.001
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: 200                # paper: 700
    potential_limit: 0.003

initial_state:
  eta: [7, -1.2, 3.6, "pi/36", "-pi/36", "pi/18"]   # as paper_pipe.yaml [assumed]
  v: [0, 0, 0, 0, 0, 0]

simulation:
  duration: 65
  integrator: rk4
  step: 0.001
  output_step: 0.01

pipe:
  large_diameter: 3.8
  small_diameter: 2.0
  joint_x: 2.5
  center: [-2, 3]
  x_start: 8.0
  x_end: -2.0

plots:
  instants: [0, 20, 25, 55, 65]
  error_window: 20
