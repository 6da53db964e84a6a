# How often does the vehicle leave the shrinking pipe region in a cross current when the true
# parameters are off by up to 30 % from the nominal model?  configs/pipe_ocean.yaml (current,
# ODIN thrusters, projection) in 0.1 and 0.2 m/s cross currents, two Gauss-Markov realisations
# each, theta_true drawn per run uniform within +-30 % of the nominal values, theta_hat(0) = half
# the nominal values (the config's convention, now of the nominal model, not of the truth).
#   regiontrack sweep configs/sweeps/pipe_currents.yaml --out results/sweeps/pipe_currents
# The true parameters are runtime parameters p of the compiled C (the sweep marks them, see
# docs/sweeps.md): the 40 runs compile 4 libraries, one per current speed and Gauss-Markov seed
# (the current's table is baked into the C), not one per run.
name: pipe_currents
description: "configs/pipe_ocean.yaml in 0.1 and 0.2 m/s cross currents, theta_true within +-30 % of nominal, over seeds"
base: ../pipe_ocean.yaml
seed: 13
runs: 10
overrides:
  adaptation.initial_estimate:                       # theta_hat(0) = 0.5 x nominal (configs/pipe_ocean.yaml)
    m_T: 95.23
    I_T: 3.1
    d_Lt: 12.5
    d_Qh: 47.0
    d_Qz: 62.5
    d_Lr: 2.5
    d_Qr: 1.5
    W_minus_B: -4.905
    zgW_minus_zbB: 30.655
grid:
  plant.current.velocity: [[0.0, 0.1, 0.0], [0.0, 0.2, 0.0]]   # m/s across the pipe axis
  plant.current.gauss_markov.seed: [1, 2]                      # the current's fluctuation
random:                                              # theta_true: nominal x U(0.7, 1.3)
  vehicle.parameters.m_T: {uniform: {low: 133.322, high: 247.598}}
  vehicle.parameters.I_T: {uniform: {low: 4.34, high: 8.06}}
  vehicle.parameters.d_Lt: {uniform: {low: 17.5, high: 32.5}}
  vehicle.parameters.d_Qh: {uniform: {low: 65.8, high: 122.2}}
  vehicle.parameters.d_Qz: {uniform: {low: 87.5, high: 162.5}}
  vehicle.parameters.d_Lr: {uniform: {low: 3.5, high: 6.5}}
  vehicle.parameters.d_Qr: {uniform: {low: 2.1, high: 3.9}}
  vehicle.parameters.W_minus_B: {uniform: {low: -12.753, high: -6.867}}
  vehicle.parameters.zgW_minus_zbB: {uniform: {low: 42.917, high: 79.703}}
