# Region-based shape control of a group (Cheah, Hou & Slotine 2009) on ODIN's 6-DOF model:
# eight ODINs are driven into one moving sphere that shrinks to a third of its size while a pair
# potential keeps every two vehicles at least min_distance apart (docs/fleet.md).
# Gains: the RK4-tuned single-vehicle values of configs/pipe.yaml.
name: fleet_sphere
description: "8 ODINs into a moving, shrinking sphere, minimum distance 1 m"

vehicle:
  hull_radius: 0.315       # m, ODIN's 0.63 m sphere: hulls touch below 0.63 m

adaptation:
  parameters: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
  gain: 10                 # Ld = 10 I_9 per vehicle
  initial_estimate: 0.5    # theta_hat_i(0) = 0.5 theta_i

controller:
  Kv: [300, 300, 300, 20, 20, 20]
  alpha: 1

reference:
  eta_o: ["4 + 0.1*t", "-2 + 0.5*sin(0.05*t)", 3, 0, 0, 0]   # the sphere's centre moves 6 m
  # S1 = sigma(t) I_3, sigma from 1 to 3: the radius shrinks from 3.6 m to 1.2 m (and stays)
  scaling: ["3 - 2*exp(-0.1*t)", "3 - 2*exp(-0.1*t)", "3 - 2*exp(-0.1*t)", 1, 1, 1]

regions:
  - type: sphere
    radius: 3.6            # m in scaled coordinates: 3.6 / sigma(t) in eta
    kp: 1
    potential_limit: 0.25  # m^2 of f: linear beyond ~3.5 cm outside (scaled), so |dXi| <= 1.8; a
                           # narrower quadratic zone (configs/pipe.yaml: 0.001, ~0.1 mm) is a step for RK4
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.05]
    kp: 200
    potential_limit: 0.003

initial_state:             # the layout's centre and every vehicle's orientation and v(0)
  eta: [0, -4, 4, "pi/36", "-pi/36", "pi/18"]
  v: [0, 0, 0, 0, 0, 0]

fleet:
  count: 8
  min_distance: 1.0        # m: r of the pair potential (hull contact at 0.63 m)
  neighbour_radius: 1.2    # m: r_N >= r (Q_ij is zero beyond r anyway)
  pair_gain: 60            # k of Q_ij = k/2 max(0, r^2 - |p_i - p_j|^2)^2
  neighbours: all
  initial:
    layout: grid           # a 2 x 2 x 2 cube around initial_state.eta[:3]
    spacing: 1.6           # m

simulation:
  duration: 60
  integrator: rk4
  step: 0.001
  output_step: 0.01

plots:
  instants: [0, 10, 20, 40, 60]
