"""The general 6-DOF structure and the vehicle presets.

M, C(v) v and g(eta) of the BlueROV2 presets (and of random general vehicles with a full
inertia matrix and CG/CB offsets) against first-principles formulas written out here in
NumPy -- the kinetic energy's quadratic form, the Newton-Euler rigid-body equations about
the body origin, Fossen's (2011) eq. (6.43) added-mass Coriolis matrix, weight and buoyancy
rotated into the body -- never the model's own m2c/gvect code; plus Kirchhoff's equations
for C(v) v from T = v'Mv/2 by AD, the Lyapunov identity, and ODIN as a special case of the
general form (byte-identical generated C).
"""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml

import regiontrack as rt
from regiontrack.compiled import generate_source
from regiontrack.config import ConfigError
from regiontrack.model import VehicleModel
from regiontrack.simulation import Simulator
from regiontrack.vehicles import CITATION_FIELDS, PRESET_NAMES, load_preset, preset_names

from conftest import lyapunov_derivative

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
BLUEROV2 = ("bluerov2_heavy", "bluerov2_heavy_wu2018")


# ----------------------------------------------------------------------------- first principles
def cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def kinetic_energy_rb(m, I_o, r_g, v):
    """T_RB = 1/2 m |v1 + v2 x r_g|^2 + 1/2 v2' (I_o - m S(r_g)^T S(r_g)) v2 written as
    1/2 m v1.v1 + m v1.(v2 x r_g) + 1/2 v2' I_o v2 (I_o about the body origin)."""
    v1, v2 = v[:3], v[3:]
    return 0.5 * m * v1 @ v1 + m * v1 @ cross(v2, r_g) + 0.5 * v2 @ I_o @ v2


def quadratic_form_matrix(T):
    """The symmetric matrix M with T(v) = v'Mv/2, by polarization on the unit vectors."""
    E = np.eye(6)
    return np.array([[T(E[i] + E[j]) - T(E[i]) - T(E[j]) if i != j else 2 * T(E[i]) for j in range(6)]
                     for i in range(6)])


def coriolis_rb_times_v(m, I_o, r_g, v):
    """Newton-Euler about the body origin (Fossen 2011 eqs. 3.19/3.29), velocity terms only:
    force m (v2 x v1 + v2 x (v2 x r_g)), moment v2 x I_o v2 + m r_g x (v2 x v1)."""
    v1, v2 = v[:3], v[3:]
    force = m * (cross(v2, v1) + cross(v2, cross(v2, r_g)))
    moment = cross(v2, I_o @ v2) + m * cross(r_g, cross(v2, v1))
    return np.r_[force, moment]


def coriolis_a(a, v):
    """Fossen (2011) eq. (6.43) for a diagonal M_A = diag(a) (a: positive magnitudes)."""
    u, vv, w, p, q, r = v
    a1, a2, a3, a4, a5, a6 = a
    return np.array([
        [0, 0, 0, 0, a3 * w, -a2 * vv],
        [0, 0, 0, -a3 * w, 0, a1 * u],
        [0, 0, 0, a2 * vv, -a1 * u, 0],
        [0, a3 * w, -a2 * vv, 0, a6 * r, -a5 * q],
        [-a3 * w, 0, a1 * u, -a6 * r, 0, a4 * p],
        [a2 * vv, -a1 * u, 0, a5 * q, -a4 * p, 0],
    ])


def rotation(phi, theta, psi):
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def restoring(W, B, r_g, r_b, eta):
    """g(eta) = -[f_G + f_B; r_g x f_G + r_b x f_B], weight down and buoyancy up in NED,
    rotated into the body frame."""
    R = rotation(*eta[3:])
    f_G = R.T @ np.array([0.0, 0.0, W])
    f_B = -R.T @ np.array([0.0, 0.0, B])
    return -np.r_[f_G + f_B, cross(r_g, f_G) + cross(r_b, f_B)]


def physical(P):
    """(m, I_o, r_g, a, W, B, r_b) of a preset's parameter values, read by name."""
    return (P["m"], np.diag([P["I_x"], P["I_y"], P["I_z"]]), np.array([P["x_g"], P["y_g"], P["z_g"]]),
            np.array([P[k] for k in ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")]),
            P["m"] * P["g"], P["rho"] * P["g"] * P["V"], np.array([P["x_b"], P["y_b"], P["z_b"]]))


def model_functions(model):
    p = ca.DM(model.parameter_values)
    eta, v = ca.SX.sym("eta", 6), ca.SX.sym("v", 6)
    M = model.mass_matrix(p)
    return ca.Function("f", [eta, v], [ca.densify(M), model.coriolis_matrix(p, v) @ v,
                                       model.restoring_forces(p, eta)])


def random_general_vehicle(rng):
    """A random general vehicle: full SPD inertia, CG and CB offsets, added mass, damping."""
    A = rng.normal(size=(3, 3))
    inertia = A @ A.T + 0.5 * np.eye(3)
    P = {"m": rng.uniform(5, 50), "g": 9.81, "rho": 1025.0, "V": rng.uniform(0.005, 0.05),
         "x_g": rng.normal(0, 0.05), "y_g": rng.normal(0, 0.05), "z_g": rng.normal(0, 0.05),
         "x_b": rng.normal(0, 0.05), "y_b": rng.normal(0, 0.05), "z_b": rng.normal(0, 0.05)}
    names = ["I_xx", "I_xy", "I_xz", "I_yy", "I_yz", "I_zz"]
    for name, (i, j) in zip(names, [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]):
        P[name] = inertia[i, j]
    added = [f"a{i}" for i in range(6)]
    P.update({name: rng.uniform(0, 20) for name in added})
    P.update({f"dl{i}": rng.uniform(0, 30) for i in range(6)})
    P.update({f"dq{i}": rng.uniform(0, 200) for i in range(6)})
    structure = {
        "rigid_body": {"mass": "m", "inertia": [["I_xx", "I_xy", "I_xz"], ["I_xy", "I_yy", "I_yz"],
                                                ["I_xz", "I_yz", "I_zz"]],
                       "center_of_gravity": ["x_g", "y_g", "z_g"]},
        "added_mass": added,
        "linear_damping": [f"dl{i}" for i in range(6)],
        "quadratic_damping": [f"dq{i}" for i in range(6)],
        "hydrostatics": {"weight": "m*g", "buoyancy": "rho*g*V", "center_of_buoyancy": ["x_b", "y_b", "z_b"]},
    }
    phys = (P["m"], inertia, np.array([P["x_g"], P["y_g"], P["z_g"]]), np.array([P[a] for a in added]),
            P["m"] * P["g"], P["rho"] * P["g"] * P["V"], np.array([P["x_b"], P["y_b"], P["z_b"]]))
    return VehicleModel(P, structure), phys


def vehicles():
    rng = np.random.default_rng(15)
    out = []
    for name in BLUEROV2:
        preset = load_preset(name)
        out.append((name, VehicleModel(preset.values, preset.structure), physical(preset.values)))
    for k in range(3):
        model, phys = random_general_vehicle(rng)
        out.append((f"random{k}", model, phys))
    return out


@pytest.mark.parametrize("name,model,phys", vehicles(), ids=lambda x: x if isinstance(x, str) else "")
def test_mass_coriolis_restoring_against_first_principles(name, model, phys):
    m, I_o, r_g, a, W, B, r_b = phys
    M_true = quadratic_form_matrix(lambda v: kinetic_energy_rb(m, I_o, r_g, v)) + np.diag(a)
    fn = model_functions(model)
    rng = np.random.default_rng(1)
    for _ in range(50):
        eta = np.r_[rng.uniform(-5, 5, 3), rng.uniform(-1.2, 1.2, 3)]
        v = rng.normal(0, 1.0, 6)
        M, Cv, g = (np.array(x) for x in fn(eta, v))
        np.testing.assert_allclose(M, M_true, rtol=1e-13, atol=1e-13)
        Cv_true = coriolis_rb_times_v(m, I_o, r_g, v) + coriolis_a(a, v) @ v
        np.testing.assert_allclose(Cv.ravel(), Cv_true, rtol=1e-11, atol=1e-11 * np.abs(Cv_true).max())
        g_true = restoring(W, B, r_g, r_b, eta)
        np.testing.assert_allclose(g.ravel(), g_true, rtol=1e-11, atol=1e-11 * max(W, B))
    assert np.linalg.eigvalsh(M_true).min() > 0


def test_bluerov2_numbers_as_published():
    """The derived quantities bluerov2.md quotes: W = 132.6 N, B = 131.6 N, z_B B = 1.3 N m, and
    M's diagonal = rigid body + added mass."""
    model = VehicleModel(load_preset("bluerov2_heavy").values, load_preset("bluerov2_heavy").structure)
    p = ca.DM(model.parameter_values)
    wb, xw, yw, zw = (float(x) for x in model.restoring_lumps(p))
    assert wb == pytest.approx(132.57 - 131.588, abs=1e-9) and zw == pytest.approx(1.31588)
    assert xw == yw == 0
    M = np.array(ca.evalf(ca.densify(model.mass_matrix(p))))
    np.testing.assert_allclose(np.diag(M), [13.5 + 6.36, 13.5 + 7.12, 13.5 + 18.68,
                                            0.26 + 0.189, 0.23 + 0.135, 0.37 + 0.222], rtol=1e-15)


@pytest.mark.parametrize("name,model,phys", vehicles()[1:3], ids=lambda x: x if isinstance(x, str) else "")
def test_coriolis_by_kirchhoff(name, model, phys):
    """C(v) v from T = v'Mv/2 by AD (Kirchhoff): [v2 x dT/dv1; v2 x dT/dv2 + v1 x dT/dv1]."""
    p = ca.DM(model.parameter_values)
    v = ca.SX.sym("v", 6)
    M = ca.densify(model.mass_matrix(p))
    dT = ca.gradient(0.5 * v.T @ M @ v, v)
    kirchhoff = ca.vertcat(ca.cross(v[3:], dT[:3]), ca.cross(v[3:], dT[3:]) + ca.cross(v[:3], dT[:3]))
    fn = ca.Function("k", [v], [kirchhoff, model.coriolis_matrix(p, v) @ v, model.coriolis_matrix(p, v)])
    rng = np.random.default_rng(2)
    for _ in range(50):
        k, cv, C = (np.array(x) for x in fn(rng.normal(0, 1.0, 6)))
        np.testing.assert_allclose(cv, k, rtol=1e-12, atol=1e-12 * np.abs(k).max())
        np.testing.assert_allclose(C, -C.T, atol=1e-14)


# ----------------------------------------------------------------------------- presets
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_every_number_in_a_preset_is_cited(name):
    assert set(PRESET_NAMES) <= set(preset_names())
    raw = yaml.safe_load((ROOT / "regiontrack" / "presets" / f"{name}.yaml").read_text())
    entries = dict(raw["parameters"], hull_radius=raw["hull_radius"])
    for key in ("limit", "reverse_limit", "dead_band", "thrust_curve"):
        if key in (raw.get("thrusters") or {}):
            entries[key] = raw["thrusters"][key]
    for key, entry in entries.items():
        assert all(entry.get(f) not in (None, "") for f in CITATION_FIELDS), (name, key, entry)
        assert entry["source"] in raw["sources"], (name, key)
    if raw.get("thrusters"):
        assert raw["thrusters"]["source"] in raw["sources"] and raw["thrusters"]["table"]
    model = VehicleModel(load_preset(name).values, load_preset(name).structure)
    from regiontrack.model import physical_problems
    assert physical_problems(model) == []
    assert set(load_preset(name).adapted) <= set(model.parameter_names)


def test_bluerov2_thruster_layout_as_evaluated_in_the_source_notes():
    """The layout computed from r0, alpha, d0, beta against the 3-decimal table of bluerov2.md."""
    positions, directions = (np.array(x) for x in (load_preset("bluerov2_heavy").thruster_settings()["positions"],
                                                   load_preset("bluerov2_heavy").thruster_settings()["directions"]))
    table = [(0.156, 0.111, 0.085), (0.156, -0.110, 0.085), (-0.157, 0.110, 0.085), (-0.156, -0.111, 0.085),
             (0.120, 0.218, 0), (0.120, -0.218, 0), (-0.121, 0.218, 0), (-0.120, -0.218, 0)]
    np.testing.assert_allclose(positions, table, atol=6e-4)
    s = np.sqrt(0.5)
    np.testing.assert_allclose(directions[:4], [(s, -s, 0), (s, s, 0), (-s, -s, 0), (-s, s, 0)], atol=1e-15)
    np.testing.assert_allclose(directions[4:], [(0, 0, -1)] * 4)
    from regiontrack.thrusters import allocation_matrix
    assert np.linalg.matrix_rank(allocation_matrix(positions, directions)) == 6


def bluerov2(**vehicle):
    cfg = yaml.safe_load((CONFIGS / "bluerov2_cube.yaml").read_text())
    cfg.pop("plant", None)
    cfg["vehicle"].update(vehicle)
    return cfg


def test_preset_numbers_are_overridable():
    base = rt.load_config(bluerov2())
    assert base.vehicle.parameters["X_u"] == 13.7 and base.vehicle.hull_radius == 0.416
    cfg = rt.load_config(bluerov2(parameters={"X_u": 20.0, "z_g": 0.02}, hull_radius=0.5,
                                  structure={"rigid_body": {"inertia": [[0.26, 0.01, 0], [0.01, 0.23, 0], [0, 0, 0.37]]}}))
    assert cfg.vehicle.parameters["X_u"] == 20.0 and cfg.vehicle.parameters["X_uu"] == 141.0
    assert cfg.vehicle.hull_radius == 0.5 and cfg.vehicle.structure.rigid_body.mass == "m"
    model = rt.build(cfg).model
    M = np.array(ca.evalf(ca.densify(model.mass_matrix(ca.DM(model.parameter_values)))))
    assert M[3, 4] == M[4, 3] == 0.01
    assert M[0, 4] == pytest.approx(13.5 * 0.02) and M[1, 3] == pytest.approx(-13.5 * 0.02)
    # the resolved config reloads to the same vehicle
    again = rt.load_config(cfg.model_dump())
    assert again.vehicle == cfg.vehicle and again.adaptation == cfg.adaptation


@pytest.mark.parametrize("vehicle,path,words", [
    ({"preset": "bluerov3"}, "vehicle", ["unknown vehicle preset", "bluerov2_heavy"]),
    ({"parameters": {"m": -13.5}}, "vehicle", ["rigid_body.mass must be positive", "positive definite"]),
    ({"parameters": {"I_x": -1.0}}, "vehicle", ["not positive definite"]),
    ({"parameters": {"Z_w": -3.0}}, "vehicle", ["linear_damping", ">= 0"]),
    ({"structure": {"rigid_body": {"inertia": [["I_x", 0.1, 0], [0, "I_y", 0], [0, 0, "I_z"]]}}},
     "vehicle", ["not symmetric"]),
    ({"structure": {"mass": ["m"] * 6}}, "vehicle.structure", ["mass (lumped) or rigid_body", "not both"]),
    ({"structure": {"added_mass": ["X_udot"] * 5}}, "vehicle.structure", ["added_mass needs 6 entries"]),
    ({"structure": {"hydrostatics": {"weight": "m*gg", "buoyancy": "B"}}}, "vehicle.structure.hydrostatics",
     ["unknown name"]),
])
def test_bad_general_structures_are_rejected_with_the_key(vehicle, path, words):
    with pytest.raises(ConfigError) as err:
        rt.load_config(bluerov2(**vehicle))
    text = str(err.value)
    assert path in text and all(w in text for w in words), text


def test_linearity_check_guards_the_general_structure():
    """Adapting m and z_g together makes m z_g (in M_RB and z_g W) bilinear: rejected at build."""
    cfg = bluerov2()
    cfg["adaptation"] = {"parameters": ["m", "z_g", "X_u"], "gain": 1.0}
    with pytest.raises(ConfigError, match=r"not linear.*\['m', 'z_g'\]"):
        rt.build(cfg)
    cfg["adaptation"]["parameters"] = ["m", "V", "X_u", "z_b"]   # z_b B = z_b rho g V: bilinear too
    with pytest.raises(ConfigError, match=r"not linear.*\['V', 'z_b'\]"):
        rt.build(cfg)


# ----------------------------------------------------------------------------- closed loop
def test_lyapunov_identity_for_the_general_structure():
    """dV/dt = -s'Kv s - s'D s - alpha dXi'dXi (eq. 22 as an equality) with the full M of the
    Wu 2018 preset (r_g = 2 cm couples M_RB), theta_hat away from theta."""
    system = rt.build(bluerov2(preset="bluerov2_heavy_wu2018"))
    M = np.array(ca.evalf(ca.densify(system.model.mass_matrix(ca.DM(system.model.parameter_values)))))
    assert M[0, 4] != 0   # the coupling is really there
    F = lyapunov_derivative(system)
    rng = np.random.default_rng(3)
    residuals = []
    for _ in range(60):
        x = np.r_[np.array([5, -2, 3, 0, 0, 0]) + rng.normal(0, [1, 1, 1, 0.1, 0.1, 0.1]), rng.normal(0, 0.5, 6),
                  system.theta_true * rng.uniform(0.3, 1.7, system.n_theta)]
        V_dot, bound, V = (float(z) for z in F(rng.uniform(0, 60), x))
        residuals.append(abs(V_dot - bound) / abs(bound))
        assert bound < 0 and V > 0
    assert max(residuals) < 1e-9


def test_odin_is_the_general_structure_with_no_offsets_bit_for_bit():
    """ODIN written in the general form (rigid_body m_T / I_T, r_g = 0, no added mass) generates
    byte-identical C to today's lumped form: the lumped form is one preset of the general one."""
    lumped = rt.load_config(CONFIGS / "cube.yaml")
    general = lumped.model_dump()
    general["vehicle"]["structure"].update(mass=None, rigid_body={"mass": "m_T", "inertia": ["I_T"] * 3})
    sources = [generate_source(Simulator(rt.build(c), progress=False).functions(), "rt_cube")
               for c in (lumped, general)]
    assert rt.build(general).model.general_inertia
    assert sources[0] == sources[1]


def test_embedded_export_documents_the_preset_parameters(tmp_path):
    """The export's parameter macros carry the preset's units and meanings (no build here)."""
    from regiontrack.export import export_controller

    export_controller(bluerov2(), tmp_path / "exp", precision="float", measure=False)
    header = (tmp_path / "exp" / "src" / "regiontrack_controller.h").read_text()
    assert "RT_THETA_X_uu 16   /**< X_uu [N s^2/m^2]: quadratic damping, surge (-X_u|u|) */" in header
    assert "RT_THETA_V 22   /**< V [m^3]: displaced volume */" in header
