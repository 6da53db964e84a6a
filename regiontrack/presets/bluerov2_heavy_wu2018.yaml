# BlueROV2 (Heavy) parameters of Wu (2018), Tables 5.1-5.2: an older, independent
# identification for robustness studies, NOT the default. Its damping is 3-10x smaller than
# von Benzon's (bluerov2_heavy): the disagreement itself is a test of an adaptive law.
# Same parameter names and structure as bluerov2_heavy (positive magnitudes, NED, SNAME).
name: bluerov2_heavy_wu2018
description: "BlueROV2, Wu (2018) Tables 5.1-5.2 (older set, for robustness runs)"
sources:
  wu2018: "C.-J. Wu, '6-DoF modelling and control of a remotely operated vehicle', Master of Engineering thesis,
    Flinders University, 2018 (as summarised in shared/research/bluerov2.md)"
  vonbenzon2022: "M. von Benzon et al., J. Mar. Sci. Eng. 10(12):1898, 2022, doi:10.3390/jmse10121898"
  bluerobotics_t200: "Blue Robotics, T200 Thruster technical details, performance table at 16 V"
  derived: "computed here from the cited numbers; the formula is in the note"
parameters:
  m: {value: 11.5, unit: kg, source: wu2018, table: "5.1", meaning: "rigid-body mass"}
  I_x: {value: 0.16, unit: kg m^2, source: wu2018, table: "5.1", meaning: "rigid-body inertia about x"}
  I_y: {value: 0.16, unit: kg m^2, source: wu2018, table: "5.1", meaning: "rigid-body inertia about y"}
  I_z: {value: 0.16, unit: kg m^2, source: wu2018, table: "5.1", meaning: "rigid-body inertia about z"}
  x_g: {value: 0.0, unit: m, source: wu2018, table: "5.1", meaning: "CG, x"}
  y_g: {value: 0.0, unit: m, source: wu2018, table: "5.1", meaning: "CG, y"}
  z_g: {value: 0.02, unit: m, source: wu2018, table: "5.1", meaning: "CG, z (2 cm below the origin = CB)"}
  X_udot: {value: 5.5, unit: kg, source: wu2018, table: "5.2", meaning: "added mass, surge"}
  Y_vdot: {value: 12.7, unit: kg, source: wu2018, table: "5.2", meaning: "added mass, sway"}
  Z_wdot: {value: 14.57, unit: kg, source: wu2018, table: "5.2", meaning: "added mass, heave"}
  K_pdot: {value: 0.12, unit: kg m^2, source: wu2018, table: "5.2", meaning: "added inertia, roll"}
  M_qdot: {value: 0.12, unit: kg m^2, source: wu2018, table: "5.2", meaning: "added inertia, pitch"}
  N_rdot: {value: 0.12, unit: kg m^2, source: wu2018, table: "5.2", meaning: "added inertia, yaw"}
  X_u: {value: 4.03, unit: N s/m, source: wu2018, table: "5.2", meaning: "linear damping, surge"}
  Y_v: {value: 6.22, unit: N s/m, source: wu2018, table: "5.2", meaning: "linear damping, sway"}
  Z_w: {value: 5.18, unit: N s/m, source: wu2018, table: "5.2", meaning: "linear damping, heave"}
  K_p: {value: 0.07, unit: N m s/rad, source: wu2018, table: "5.2", meaning: "linear damping, roll"}
  M_q: {value: 0.07, unit: N m s/rad, source: wu2018, table: "5.2", meaning: "linear damping, pitch"}
  N_r: {value: 0.07, unit: N m s/rad, source: wu2018, table: "5.2", meaning: "linear damping, yaw"}
  X_uu: {value: 18.18, unit: N s^2/m^2, source: wu2018, table: "5.2", meaning: "quadratic damping, surge"}
  Y_vv: {value: 21.66, unit: N s^2/m^2, source: wu2018, table: "5.2", meaning: "quadratic damping, sway"}
  Z_ww: {value: 36.99, unit: N s^2/m^2, source: wu2018, table: "5.2", meaning: "quadratic damping, heave"}
  K_pp: {value: 1.55, unit: N m s^2/rad^2, source: wu2018, table: "5.2", meaning: "quadratic damping, roll"}
  M_qq: {value: 1.55, unit: N m s^2/rad^2, source: wu2018, table: "5.2", meaning: "quadratic damping, pitch"}
  N_rr: {value: 1.55, unit: N m s^2/rad^2, source: wu2018, table: "5.2", meaning: "quadratic damping, yaw"}
  x_b: {value: 0.0, unit: m, source: wu2018, table: "5.1", meaning: "CB, x (r_B = 0)"}
  y_b: {value: 0.0, unit: m, source: wu2018, table: "5.1", meaning: "CB, y"}
  z_b: {value: 0.0, unit: m, source: wu2018, table: "5.1", meaning: "CB, z"}
  V: {value: 0.011702344546381244, unit: m^3, source: derived,
      table: "B / (rho g) with B = 114.8 N (wu2018 Table 5.1), rho = 1000 kg/m^3, g = 9.81 m/s^2"}
  rho: {value: 1000.0, unit: kg/m^3, source: derived, table: "fresh water, chosen so that rho g V = B = 114.8 N (wu2018 5.1)"}
  g: {value: 9.81, unit: m/s^2, source: derived, table: "W / m = 112.8 N / 11.5 kg = 9.81 (wu2018 Table 5.1)"}
structure:
  rigid_body:
    mass: m
    inertia: [I_x, I_y, I_z]
    center_of_gravity: [x_g, y_g, z_g]
  added_mass: [X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot]
  linear_damping: [X_u, Y_v, Z_w, K_p, M_q, N_r]
  quadratic_damping: [X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr]
  hydrostatics:
    weight: "m*g"            # W = 112.8 N
    buoyancy: "rho*g*V"      # B = 114.8 N: W - B = -2.0 N (buoyant); z_g W = 2.26 N m righting
    center_of_buoyancy: [x_b, y_b, z_b]
adapted: [m, I_x, I_y, I_z, X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot,
          X_u, Y_v, Z_w, K_p, M_q, N_r, X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr, V]
hull_radius: {value: 0.416, unit: m, source: derived, table: "as bluerov2_heavy (same hull: 0.46 x 0.58 x 0.38 m box,
  vonbenzon2022 Table A1 as transcribed)"}
thrusters:
  source: vonbenzon2022
  table: "same vehicle and thruster geometry as bluerov2_heavy; Wu (2018)'s thruster configuration matrix has the
    same horizontal columns and vertical columns equal up to per-thruster signs (shared/research/bluerov2.md)"
  groups:
    - {names: [T1, T2, T3, T4], r0: [0.156, 0.111, 0.085], d0: [0.7071067811865476, -0.7071067811865476, 0.0],
       alpha: [0.0, 5.05, 1.91, pi], beta: [0.0, pi/2, 3*pi/2, pi], unit: "m, rad", note: "horizontal"}
    - {names: [T5, T6, T7, T8], r0: [0.12, 0.218, 0.0], d0: [0.0, 0.0, -1.0],
       alpha: [0.0, 4.15, 1.01, pi], beta: [0.0, 0.0, 0.0, 0.0], unit: "m, rad", note: "vertical, pushing up"}
  limit: {value: 50.0, unit: N, source: bluerobotics_t200, table: "16 V, 1900 us: about +50.0 N forward"}
  reverse_limit: {value: 40.0, unit: N, source: bluerobotics_t200, table: "16 V, 1100 us: about -40.0 N reverse"}
  dead_band: {value: 2.0, unit: N, source: derived, table: "as bluerov2_heavy: 20 us of the T200's 1480-1520 us dead band at 16 V"}
