# Four ODINs through the paper's narrowing pipe (Li, Hou & Cheah, sim 2: 3.8 m to 2 m diameter)
# in a line: the region is an ellipsoid along the pipe axis whose cross-section shrinks as the
# paper's sphere does (S = diag(1, 1 + 0.1 t, 1 + 0.1 t) on x, y, z), long enough for four
# vehicles min_distance apart; the pair potential strings them out along x (docs/fleet.md).
name: fleet_pipe
description: "4 ODINs through the paper's narrowing pipe in a line"

vehicle:
  hull_radius: 0.315       # m, ODIN's 0.63 m sphere; used for the pipe clearance and hull contact

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10                 # Ld = 10 I_9 per vehicle (paper)
  initial_estimate: 0.5    # theta_hat_i(0) = 0.5 theta_i [assumed]

controller:
  Kv: [300, 300, 300, 20, 20, 20]   # configs/pipe.yaml (paper: [300, 300, 300, 50, 50, 50])
  alpha: 1

reference:
  eta_o: ["5 - 0.1*t", -2, 3, 0, 0, 0]                 # the paper's reference point
  scaling: [1, "1 + 0.1*t", "1 + 0.1*t", 1, 1, 1]      # the paper's shrinking, across the pipe only

regions:
  - type: ellipsoid        # sum (d_j / a_j)^2 - 1 <= 0 in scaled coordinates
    semi_axes: [2.2, 1.2, 1.2]   # m: 2.2 m along the pipe (4 vehicles 1 m apart need +-1.5 m);
                                 # across it the paper's R = 1.2 m, i.e. 1.2 / (1 + 0.1 t) in eta
    kp: 20
    potential_limit: 0.05  # f is dimensionless: linear beyond ~3 cm (scaled) outside, |dXi| <= ~1.7
  - type: box              # the paper's orientation region
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: 200
    potential_limit: 0.003

initial_state:             # orientation and v(0) of every vehicle (positions: fleet.initial)
  eta: [7, -1.2, 3.6, "pi/36", "-pi/36", "pi/18"]   # as configs/paper_pipe.yaml
  v: [0, 0, 0, 0, 0, 0]

fleet:
  count: 4
  min_distance: 1.0        # m (hull contact at 0.63 m)
  neighbour_radius: 1.2    # m, >= min_distance
  pair_gain: 60
  initial:
    layout: list           # scattered in the large pipe (axis at y = -2, z = 3, radius 1.9 m)
    positions:
      - [8.5, -1.2, 3.6]
      - [7.0, -2.6, 2.5]
      - [5.5, -1.0, 2.4]
      - [4.0, -2.8, 3.7]

simulation:
  duration: 65
  integrator: rk4
  step: 0.001
  output_step: 0.01

pipe:                       # the paper's diameters and configs/paper_pipe.yaml's joint
  large_diameter: 3.8
  small_diameter: 2.0
  joint_x: 2.5
  center: [-2, 3]
  x_start: 9.0
  x_end: -4.0

plots:
  instants: [0, 20, 25, 45, 65]
