"""Independent oracles of the rigid-body model, derived from first principles (never from regiontrack).

Nothing here imports the code under test: the kinematics are composed from elementary
rotations, the restoring forces from weight and buoyancy acting at their points, and the
Coriolis/centripetal terms from the kinetic energy T = 1/2 v' M v through Kirchhoff's
equations, with dT/dv by CasADi's AD (Fossen 2011, eqs. 3.49-3.50 and Thm. 3.2):

    d/dt dT/dnu1 + nu2 x dT/dnu1                  = tau1
    d/dt dT/dnu2 + nu2 x dT/dnu2 + nu1 x dT/dnu1  = tau2

so C(v) v = [nu2 x dT/dnu1; nu2 x dT/dnu2 + nu1 x dT/dnu1], and the skew-symmetric C(v)
with that product is [[0, -S(dT/dnu1)], [-S(dT/dnu1), -S(dT/dnu2)]] (S(a) b = a x b).
Conventions: NED earth frame, z down; eta = [x y z phi theta psi] with the zyx Euler angles.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

E = np.eye(3)


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation(phi, theta, psi):
    """R(Theta): body -> earth, the zyx composition Rz(psi) Ry(theta) Rx(phi)."""
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def euler_rate_matrix(phi, theta):
    """T(Theta) with Theta' = T omega: the inverse of the map from Euler rates to the body rate,
    omega = e1 phi' + Rx(phi)^T e2 theta' + Rx(phi)^T Ry(theta)^T e3 psi' (each rate about its
    own intermediate axis, expressed in the body frame)."""
    Rx, Ry = rot_x(phi), rot_y(theta)
    to_body = np.column_stack([E[0], Rx.T @ E[1], Rx.T @ Ry.T @ E[2]])
    return np.linalg.inv(to_body)


def J(eta):
    """eta' = J(eta) v (eq. 1)."""
    out = np.zeros((6, 6))
    out[:3, :3] = rotation(*eta[3:])
    out[3:, 3:] = euler_rate_matrix(eta[3], eta[4])
    return out


def skew(a):
    """S(a) with S(a) b = a x b, built column by column from the cross product."""
    return np.column_stack([np.cross(a, e) for e in E])


def restoring(net_weight, moment_arm, eta):
    """g(eta): minus the generalised force of weight W at r_g and buoyancy B at r_b.

    In the body frame gravity points along k = R^T e3, so the force is (W - B) k and the moment
    W r_g x k - B r_b x k = (W r_g - B r_b) x k; ``moment_arm`` = W r_g - B r_b (N m).
    """
    k = rotation(*eta[3:]).T @ E[2]
    return -np.r_[net_weight * k, np.cross(moment_arm, k)]


def _kinetic_gradient(M, v):
    """dT/dv of T = 1/2 v' M v by AD (the symmetric part of M is what T sees)."""
    vs = ca.SX.sym("v", 6)
    T = 0.5 * ca.dot(vs, ca.DM(np.asarray(M, dtype=float)) @ vs)
    return np.array(ca.Function("dT", [vs], [ca.gradient(T, vs)])(np.asarray(v, dtype=float))).ravel()


def kirchhoff_force(M, v):
    """C(v) v from Kirchhoff's equations (module docstring)."""
    v = np.asarray(v, dtype=float)
    p = _kinetic_gradient(M, v)
    nu1, nu2, p1, p2 = v[:3], v[3:], p[:3], p[3:]
    return np.r_[np.cross(nu2, p1), np.cross(nu2, p2) + np.cross(nu1, p1)]


def kirchhoff_matrix(M, v):
    """The skew-symmetric C(v) whose product with v is :func:`kirchhoff_force`."""
    p = _kinetic_gradient(M, v)
    S1, S2 = skew(p[:3]), skew(p[3:])
    return np.block([[np.zeros((3, 3)), -S1], [-S1, -S2]])
