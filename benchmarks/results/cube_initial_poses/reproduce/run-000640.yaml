name: cube
description: Paper sim 1 (moving cube), tuned for RK4 at 1 kHz
vehicle:
  preset: null
  parameters:
    m_T: 190.46
    I_T: 6.2
    d_Lt: 25.0
    d_Qh: 94.0
    d_Qz: 125.0
    d_Lr: 5.0
    d_Qr: 3.0
    W_minus_B: -9.81
    xgW_minus_xbB: 0.0
    ygW_minus_ybB: 0.0
    zgW_minus_zbB: 61.31
  structure:
    mass:
    - m_T
    - m_T
    - m_T
    - I_T
    - I_T
    - I_T
    linear_damping:
    - d_Lt
    - d_Lt
    - d_Lt
    - d_Lr
    - d_Lr
    - d_Lr
    quadratic_damping:
    - d_Qh
    - d_Qh
    - d_Qz
    - d_Qr
    - d_Qr
    - d_Qr
    restoring:
    - W_minus_B
    - xgW_minus_xbB
    - ygW_minus_ybB
    - zgW_minus_zbB
    rigid_body: null
    added_mass: null
    hydrostatics: null
  hull_radius: 0.315
adaptation:
  parameters:
  - m_T
  - I_T
  - d_Lt
  - d_Qh
  - d_Qz
  - d_Lr
  - d_Qr
  - W_minus_B
  - zgW_minus_zbB
  gain: 10.0
  initial_estimate: 0.5
  projection: null
  leakage: null
controller:
  type: region
  Kv:
  - 500.0
  - 500.0
  - 500.0
  - 20.0
  - 20.0
  - 20.0
  alpha: 1.0
  Kp: null
  Kd: null
  point:
    size: 0.001
    transition: 0.001
  damping_schedule: null
  sliding_mode: null
reference:
  eta_o:
  - 5 + sin(0.1*t)
  - -2 + cos(0.1*t)
  - 3 + 0.05*t
  - 0.0
  - 0.0
  - 0.0
  scaling:
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
regions:
- potential_limit: 0.0125
  type: box
  coordinates:
  - x
  - y
  - z
  half_widths:
  - 0.3
  - 0.3
  - 0.3
  kp: 20.0
  center: null
- potential_limit: 0.003
  type: box
  coordinates:
  - phi
  - theta
  - psi
  half_widths:
  - 0.05
  - 0.05
  - 0.05
  kp: 200.0
  center: null
initial_state:
  eta:
  - 4.202418467569011
  - -0.37130449265251286
  - 5.9600282386142664
  - -0.051942132609763825
  - 0.04068948184137511
  - -0.2751092365992787
  v:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - 0.0
simulation:
  duration: 65.0
  integrator: rk4
  step: 0.001
  output_step: 0.01
  rtol: 1.0e-08
  atol: 1.0e-08
  max_num_steps: 10000000
  chunk: 1.0
  sanity:
    max_position_error: 1000.0
    max_speed: 1000.0
    max_parameter: 100000000.0
metrics:
  entry_tolerance: 0.001
pipe: null
plots:
  instants:
  - 0.0
  - 5.0
  - 35.0
  - 65.0
  error_window: 20.0
  pdf: false
plant:
  added_mass: null
  current: null
  thrusters: null
fleet: null
