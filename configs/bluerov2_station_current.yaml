# Station keeping in a current: a BlueROV2 Heavy (von Benzon et al. 2022 parameters, preset
# bluerov2_heavy) holds a fixed box at 2 m depth in a uniform 0.2 m/s current from the west
# (flowing east), with its 8 T200 thrusters (+50 N / -40 N at 16 V, saturation-aware allocation).
# The current enters the plant through the velocity relative to the water (added mass and
# damping, Fossen 2011 eq. 10.1) and is NOT in the controller's model: it is an unmodelled
# disturbance the adaptive law and the region potential must absorb. Sway drag at 0.2 m/s is
# Y_v|v| 0.2^2 = 8.7 N; the vehicle settles where the region's pull balances it, 5 mm past the
# downstream face. The quadratic layer of the potential is thicker than in bluerov2_cube.yaml
# (potential_limit 0.004 instead of 0.0012) so that the pull there is enough; with 0.0012 the
# current holds the vehicle 15 cm outside (measured). The price: a faster approach, during which
# the thrusters saturate for ~0.5 s (handled by the saturation-aware allocation).
name: bluerov2_station_current
description: "BlueROV2 Heavy holding a box in a 0.2 m/s current, 8 T200 thrusters"

vehicle:
  preset: bluerov2_heavy

adaptation:
  parameters: [m, I_x, I_y, I_z, X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot,
               X_u, Y_v, Z_w, K_p, M_q, N_r, X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr, V]
  gain: [2, 0.02, 0.02, 0.02, 2, 2, 2, 0.02, 0.02, 0.02,
         5, 5, 5, 0.05, 0.05, 0.05, 20, 20, 20, 0.2, 0.2, 0.2, 1.0e-8]   # as bluerov2_cube.yaml
  initial_estimate: 0.5

controller:
  Kv: [100, 100, 100, 6, 6, 6]   # as bluerov2_cube.yaml
  alpha: 1

reference:
  eta_o: [0, 0, 2, 0, 0, 0]      # hold (0, 0, 2 m), level, heading north
  scaling: [1, 1, 1, 1, 1, 1]

regions:
  - type: box
    coordinates: [x, y, z]
    half_widths: [0.2, 0.2, 0.2]   # m
    kp: 100
    potential_limit: 0.004   # m^2 of f: quadratic to 1 cm past the boundary, where the pull is ~17 N
  - type: box
    coordinates: [phi, theta, psi]
    half_widths: [0.05, 0.05, 0.1]   # rad
    kp: 200
    potential_limit: 0.003

initial_state:
  eta: [1.0, -1.0, 1.0, 0.1, -0.1, 0.4]   # 1.7 m and 23 deg of heading from the box
  v: [0, 0, 0, 0, 0, 0]

plant:
  current:
    velocity: [0.0, 0.2, 0.0]    # m/s, earth frame (NED): 0.2 m/s towards east, uniform
  thrusters:
    allocation: saturation_aware   # layout and limits: the preset's (see bluerov2_cube.yaml)

simulation:
  duration: 60
  integrator: rk4
  step: 0.001
  output_step: 0.01

metrics:
  entry_tolerance: 1.0e-2   # m / rad: the unmodelled current holds the vehicle a few mm past the boundary

plots:
  instants: [0, 5, 20, 60]
  error_window: 30
