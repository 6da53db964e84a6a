# The shrinking sphere through the narrowing pipe (configs/pipe.yaml, tuned for RK4) on a
# realistic plant: an unknown ocean current, ODIN's 8 saturating, lagging thrusters and box
# projection of the adapted parameters. Controller, region, reference, initial pose and pipe
# are exactly those of configs/pipe.yaml; only `plant` and `adaptation.projection` are added
# (the same as in configs/cube_ocean.yaml, where the choice of remedy is explained).
name: pipe_ocean
description: "Shrinking sphere through the pipe in a 0.1 m/s current, ODIN thrusters, projection"

vehicle:
  hull_radius: 0.315

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10
  initial_estimate: 0.5
  projection:                    # anti-windup, see configs/cube_ocean.yaml
    bounds:
      m_T: [50, 400]
      I_T: [2, 20]
      d_Lt: [5, 100]
      d_Qh: [20, 400]
      d_Qz: [20, 500]
      d_Lr: [1, 20]
      d_Qr: [0.5, 12]
      W_minus_B: [-50, 50]
      zgW_minus_zbB: [10, 200]
    margin: 0.05

controller:
  Kv: [300, 300, 300, 20, 20, 20]
  alpha: 1

reference:
  eta_o: ["5 - 0.1*t", -2, 3, 0, 0, 0]
  scaling: ["1 + 0.1*t", "1 + 0.1*t", "1 + 0.1*t", 1, 1, 1]

regions:
  - type: sphere
    radius: 1.2
    kp: 300
    potential_limit: 0.001
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: 200
    potential_limit: 0.003

initial_state:
  eta: [7, -1.2, 3.6, "pi/36", "-pi/36", "pi/18"]
  v: [0, 0, 0, 0, 0, 0]

plant:
  added_mass: [65.46, 65.46, 65.46, 0, 0, 0]
  current:
    velocity: [0.0, 0.1, 0.0]       # m/s across the pipe axis  [assumed]
    gauss_markov:
      sigma: [0.025, 0.025, 0.0]
      time_constant: 30.0
      seed: 0
      sample_time: 0.1
    depth_factor: 1
  thrusters:
    lever_arm: 0.40
    limit: 60
    time_constant: 0.1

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
