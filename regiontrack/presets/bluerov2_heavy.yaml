# BlueROV2 Heavy (Blue Robotics, 8 x T200), parameters of von Benzon et al. 2022, Table A1
# (Heavy configuration). The table itself could not be opened here: the numbers are Table A1
# as transcribed by three independent open-source codes that agree (shared/research/bluerov2.md).
# SNAME notation, NED, body origin at the CG (r_G = 0). Hydrodynamic coefficients are stored
# as positive magnitudes: X_udot here is -X_udot of SNAME, X_u is -X_u, X_uu is -X_u|u|, ...
# so M_A = diag(X_udot, ..., N_rdot) and D(v) = diag(X_u + X_uu |u|, ...).
name: bluerov2_heavy
description: "BlueROV2 Heavy, von Benzon et al. (2022) Table A1"
sources:
  vonbenzon2022: "M. von Benzon, F. F. Sorensen, E. Uth, J. Jouffroy, J. Liniger, S. Pedersen, 'An Open-Source
    Benchmark Simulator: Control of a BlueROV2 Underwater Robot', J. Mar. Sci. Eng. 10(12):1898, 2022,
    doi:10.3390/jmse10121898 (Table A1 as transcribed by three agreeing open-source codes)"
  bluerobotics_t200: "Blue Robotics, T200 Thruster technical details, performance table at 16 V
    (as summarised in shared/research/bluerov2.md)"
  derived: "computed here from the cited numbers; the formula is in the note"
parameters:
  m: {value: 13.5, unit: kg, source: vonbenzon2022, table: A1, meaning: "rigid-body mass"}
  I_x: {value: 0.26, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "rigid-body inertia about x (origin = CG)"}
  I_y: {value: 0.23, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "rigid-body inertia about y"}
  I_z: {value: 0.37, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "rigid-body inertia about z"}
  x_g: {value: 0.0, unit: m, source: vonbenzon2022, table: A1, meaning: "CG, x (r_G = 0: origin at the CG)"}
  y_g: {value: 0.0, unit: m, source: vonbenzon2022, table: A1, meaning: "CG, y"}
  z_g: {value: 0.0, unit: m, source: vonbenzon2022, table: A1, meaning: "CG, z"}
  X_udot: {value: 6.36, unit: kg, source: vonbenzon2022, table: A1, meaning: "added mass, surge (-X_udot)"}
  Y_vdot: {value: 7.12, unit: kg, source: vonbenzon2022, table: A1, meaning: "added mass, sway (-Y_vdot)"}
  Z_wdot: {value: 18.68, unit: kg, source: vonbenzon2022, table: A1, meaning: "added mass, heave (-Z_wdot)"}
  K_pdot: {value: 0.189, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "added inertia, roll (-K_pdot)"}
  M_qdot: {value: 0.135, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "added inertia, pitch (-M_qdot)"}
  N_rdot: {value: 0.222, unit: kg m^2, source: vonbenzon2022, table: A1, meaning: "added inertia, yaw (-N_rdot)"}
  X_u: {value: 13.7, unit: N s/m, source: vonbenzon2022, table: A1, meaning: "linear damping, surge (-X_u)"}
  Y_v: {value: 0.0, unit: N s/m, source: vonbenzon2022, table: A1, meaning: "linear damping, sway (-Y_v)"}
  Z_w: {value: 33.0, unit: N s/m, source: vonbenzon2022, table: A1, meaning: "linear damping, heave (-Z_w)"}
  K_p: {value: 0.0, unit: N m s/rad, source: vonbenzon2022, table: A1, meaning: "linear damping, roll (-K_p)"}
  M_q: {value: 0.8, unit: N m s/rad, source: vonbenzon2022, table: A1, meaning: "linear damping, pitch (-M_q)"}
  N_r: {value: 0.0, unit: N m s/rad, source: vonbenzon2022, table: A1, meaning: "linear damping, yaw (-N_r)"}
  X_uu: {value: 141.0, unit: N s^2/m^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, surge (-X_u|u|)"}
  Y_vv: {value: 217.0, unit: N s^2/m^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, sway (-Y_v|v|)"}
  Z_ww: {value: 190.0, unit: N s^2/m^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, heave (-Z_w|w|)"}
  K_pp: {value: 1.19, unit: N m s^2/rad^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, roll (-K_p|p|)"}
  M_qq: {value: 0.47, unit: N m s^2/rad^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, pitch (-M_q|q|)"}
  N_rr: {value: 1.5, unit: N m s^2/rad^2, source: vonbenzon2022, table: A1, meaning: "quadratic damping, yaw (-N_r|r|)"}
  x_b: {value: 0.0, unit: m, source: vonbenzon2022, table: A1, meaning: "CB, x"}
  y_b: {value: 0.0, unit: m, source: vonbenzon2022, table: A1, meaning: "CB, y"}
  z_b: {value: -0.01, unit: m, source: vonbenzon2022, table: A1, meaning: "CB, z (1 cm above the CG)"}
  V: {value: 0.0134, unit: m^3, source: vonbenzon2022, table: A1, meaning: "displaced volume"}
  rho: {value: 1000.0, unit: kg/m^3, source: vonbenzon2022, table: A1,
        meaning: "water density (some codes of the paper use 1028: then W - B = -2.7 N instead of +0.98 N)"}
  g: {value: 9.82, unit: m/s^2, source: vonbenzon2022, table: A1, meaning: "gravity"}
structure:
  rigid_body:
    mass: m
    inertia: [I_x, I_y, I_z]
    center_of_gravity: [x_g, y_g, z_g]
  added_mass: [X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot]
  linear_damping: [X_u, Y_v, Z_w, K_p, M_q, N_r]
  quadratic_damping: [X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr]
  hydrostatics:
    weight: "m*g"            # W = 132.6 N
    buoyancy: "rho*g*V"      # B = 131.6 N: W - B = +0.98 N (slightly heavy); z_B B = 1.3 N m righting
    center_of_buoyancy: [x_b, y_b, z_b]
# Everything the dynamics are linear in, with the CG, CB, rho and g known.
adapted: [m, I_x, I_y, I_z, X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot,
          X_u, Y_v, Z_w, K_p, M_q, N_r, X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr, V]
hull_radius: {value: 0.416, unit: m, source: derived, table: "half diagonal of the 0.46 x 0.58 x 0.38 m hull box
  (vonbenzon2022 Table A1 as transcribed): sqrt(0.23^2 + 0.29^2 + 0.19^2)"}
# 8 x T200: position r_j = R_z(alpha_j) r0, direction d_j = R_z(beta_j) d0 (body frame, z down)
thrusters:
  source: vonbenzon2022
  table: "thruster geometry of the paper's simulator (as transcribed in shared/research/bluerov2.md); B = [d; r x d]
    has rank 6 and its horizontal columns equal Wu (2018)'s thruster configuration matrix"
  groups:
    - {names: [T1, T2, T3, T4], r0: [0.156, 0.111, 0.085], d0: [0.7071067811865476, -0.7071067811865476, 0.0],
       alpha: [0.0, 5.05, 1.91, pi], beta: [0.0, pi/2, 3*pi/2, pi], unit: "m, rad", note: "horizontal"}
    - {names: [T5, T6, T7, T8], r0: [0.12, 0.218, 0.0], d0: [0.0, 0.0, -1.0],
       alpha: [0.0, 4.15, 1.01, pi], beta: [0.0, 0.0, 0.0, 0.0], unit: "m, rad", note: "vertical, pushing up"}
  limit: {value: 50.0, unit: N, source: bluerobotics_t200, table: "16 V, 1900 us: about +50.0 N forward"}
  reverse_limit: {value: 40.0, unit: N, source: bluerobotics_t200, table: "16 V, 1100 us: about -40.0 N reverse"}
  # opt-in (plant.thrusters.thrust_curve): the paper's command -> thrust map, about +-30 N at |u| = 1
  thrust_curve: {value: [8.9, 0.0, 176.0, 0.0, -404.1, 0.0, 389.9, 0.0, -140.3], unit: "N (coefficients of u^1..u^9)",
                 source: vonbenzon2022, table: "thruster map of the paper's simulator code (as transcribed in
                   shared/research/bluerov2.md): F(V) = -140.3 V^9 + 389.9 V^7 - 404.1 V^5 + 176.0 V^3 + 8.9 V"}
  dead_band: {value: 2.0, unit: N, source: derived, table: "T200 16 V: zero thrust from 1480 to 1520 us, i.e. 20 us
    of the 380-400 us half ranges that reach 40-50 N: 20/400 x 40 N = 2.0 N (bluerobotics_t200)"}
