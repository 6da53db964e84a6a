# ODIN (University of Hawaii spherical AUV): the paper's vehicle, in the lumped form of
# shared/research/odin.md section 4 (diagonal M = M_RB + M_A per axis, 4 restoring lumps).
# No published ODIN hydrodynamic coefficients could be obtained: the numbers are ODIN's
# reported geometry plus first-principles sphere hydrodynamics; tags as in odin.md:
# [M] commonly reported, [P] proposal (first principles or chosen), not measured data.
name: odin
description: "ODIN spherical AUV, lumped 9-parameter form (odin.md 4.1-4.2)"
sources:
  odin_md: "regiontrack research notes shared/research/odin.md (ODIN facts [M]: Choi, Yuh & Takashige,
    'Design of an omni-directional intelligent navigator', TSI Press 1995; sphere hydrodynamics [P])"
# The order of the parameters is the order of the parameter vector p (keep it).
parameters:
  m_T: {value: 190.46, unit: kg, source: odin_md, table: "4.1 m_T [P]",
        meaning: "rigid-body mass 125 kg + added mass 65.46 kg, each translational axis"}
  I_T: {value: 6.20, unit: kg m^2, source: odin_md, table: "4.1 I_T [P]",
        meaning: "rigid-body inertia 0.5 m a^2 (+ 0 added), each rotational axis"}
  d_Lt: {value: 25.0, unit: N s/m, source: odin_md, table: "4.1 d_Lt [P]",
         meaning: "linear translational damping -X_u = -Y_v = -Z_w"}
  d_Qh: {value: 94.0, unit: N s^2/m^2, source: odin_md, table: "4.1 d_Qh [P]",
         meaning: "quadratic surge/sway damping, 1/2 rho C_d pi a^2 with C_d = 0.6"}
  d_Qz: {value: 125.0, unit: N s^2/m^2, source: odin_md, table: "4.1 d_Qz [P]",
         meaning: "quadratic heave damping, C_d = 0.8"}
  d_Lr: {value: 5.0, unit: N m s/rad, source: odin_md, table: "4.1 d_Lr [P]",
         meaning: "linear rotational damping -K_p = -M_q = -N_r"}
  d_Qr: {value: 3.0, unit: N m s^2/rad^2, source: odin_md, table: "4.1 d_Qr [P]",
         meaning: "quadratic rotational damping"}
  W_minus_B: {value: -9.81, unit: N, source: odin_md, table: "4.1 W-B [P]",
              meaning: "net weight W - B (1 kgf positively buoyant)"}
  xgW_minus_xbB: {value: 0.0, unit: N m, source: odin_md, table: "4 (CG straight below CB) [P]",
                  meaning: "x_g W - x_b B"}
  ygW_minus_ybB: {value: 0.0, unit: N m, source: odin_md, table: "4 (CG straight below CB) [P]",
                  meaning: "y_g W - y_b B"}
  zgW_minus_zbB: {value: 61.31, unit: N m, source: odin_md, table: "4.1 z_gW - z_bB [P]",
                  meaning: "z_g W - z_b B, righting moment (z_g = 0.05 m below CB)"}
structure:
  mass: [m_T, m_T, m_T, I_T, I_T, I_T]
  linear_damping: [d_Lt, d_Lt, d_Lt, d_Lr, d_Lr, d_Lr]
  quadratic_damping: [d_Qh, d_Qh, d_Qz, d_Qr, d_Qr, d_Qr]
  restoring: [W_minus_B, xgW_minus_xbB, ygW_minus_ybB, zgW_minus_zbB]
adapted: [m_T, I_T, d_Lt, d_Qh, d_Qz, d_Lr, d_Qr, W_minus_B, zgW_minus_zbB]
hull_radius: {value: 0.315, unit: m, source: odin_md, table: "2 diameter 0.63 m [M]"}
