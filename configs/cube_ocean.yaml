# The moving cube (configs/cube.yaml, tuned for RK4) on a realistic plant: an unknown ocean
# current, ODIN's 8 saturating, lagging thrusters and box projection of the adapted parameters.
# The controller, region, reference and initial pose are exactly those of configs/cube.yaml;
# only `plant` and `adaptation.projection` are added. The energy study (benchmarks/energy.py)
# starts from this file and varies the current, the region size and the controller type.
name: cube_ocean
description: "Moving cube in a 0.1 m/s current, ODIN thrusters (60 N, 0.1 s lag), projection"

vehicle:
  hull_radius: 0.315

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10
  initial_estimate: 0.5
  # Anti-windup: smooth projection onto a physically plausible box (absolute bounds).
  # Chosen over sigma/e-modification because it leaves the ideal-case law untouched while
  # theta_hat is inside the box (no bias, eq. 22 still holds as an inequality when theta_d
  # is inside), and it bounds theta_hat hard when saturation or the current would wind it up.
  # The box must contain theta_hat(0) = 0.5 theta_d and, with a margin, the true values.
  projection:
    bounds:
      m_T: [50, 400]            # kg   (ODIN: rigid 125 + added ~65; wide enough that theta_hat(0) = 95 kg is not in the layer)
      I_T: [2, 20]              # kg m^2
      d_Lt: [5, 100]            # N s/m
      d_Qh: [20, 400]           # N s^2/m^2
      d_Qz: [20, 500]           # N s^2/m^2
      d_Lr: [1, 20]             # N m s/rad
      d_Qr: [0.5, 12]           # N m s^2/rad^2
      W_minus_B: [-50, 50]      # N
      zgW_minus_zbB: [10, 200]  # N m
    margin: 0.05                # layer width, fraction of each box width

controller:
  Kv: [500, 500, 500, 20, 20, 20]
  alpha: 1

reference:
  eta_o: ["5 + sin(0.1*t)", "-2 + cos(0.1*t)", "3 + 0.05*t", 0, 0, 0]
  scaling: [1, 1, 1, 1, 1, 1]

regions:
  - type: box
    coordinates: [x, y, z]
    half_widths: [0.3, 0.3, 0.3]
    kp: 20
    potential_limit: 0.0125
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: 200
    potential_limit: 0.003

initial_state:
  eta: [7, -3, 1, "pi/18", "-pi/18", "pi/12"]
  v: [0, 0, 0, 0, 0, 0]

plant:
  added_mass: [65.46, 65.46, 65.46, 0, 0, 0]   # 1/2 rho V of the 0.63 m sphere (odin.md 4.1)
  current:
    velocity: [0.0, 0.1, 0.0]       # m/s, earth frame (NED): 0.1 m/s towards east  [assumed]
    gauss_markov:
      sigma: [0.025, 0.025, 0.0]    # m/s, stationary std (25 % of the mean speed)  [assumed]
      time_constant: 30.0           # s  [assumed]
      seed: 0
      sample_time: 0.1              # s, grid of the seeded realisation (a multiple of the step)
    depth_factor: 1                 # uniform with depth
  thrusters:
    lever_arm: 0.40                 # m, ODIN layout of odin.md 4.1 (4 horizontal, 4 vertical)
    limit: 60                       # N per thruster (odin.md placeholder, not published)
    time_constant: 0.1              # s, first-order thruster lag  [assumed]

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
