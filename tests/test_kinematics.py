"""Kinematics of eq. (1): J1 from elementary rotations, J2 from a rotating frame's Euler rates."""

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from regiontrack.kinematics import (
    EulerSingularityError,
    check_pitch,
    euler_rate_matrix,
    euler_rate_matrix_inverse,
    jacobian,
    jacobian_inverse,
    rotation_matrix,
)

from oracles import rot_x as Rx, rot_y as Ry, rot_z as Rz, skew

_eta = ca.SX.sym("eta", 6)
J_FN = ca.Function("J", [_eta], [jacobian(_eta), jacobian_inverse(_eta)])
J1_FN = ca.Function("J1", [_eta], [rotation_matrix(_eta[3], _eta[4], _eta[5])])
J2_FN = ca.Function("J2", [_eta], [euler_rate_matrix(_eta[3], _eta[4]), euler_rate_matrix_inverse(_eta[3], _eta[4])])


def euler_zyx(R):
    """(phi, theta, psi) of R = Rz(psi) Ry(theta) Rx(phi), |theta| < pi/2."""
    return np.array([
        np.arctan2(R[2, 1], R[2, 2]),
        np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])),
        np.arctan2(R[1, 0], R[0, 0]),
    ])


def random_etas(n, seed, max_pitch=1.4):
    rng = np.random.default_rng(seed)
    eta = np.empty((n, 6))
    eta[:, :3] = rng.uniform(-10, 10, (n, 3))
    eta[:, 3] = rng.uniform(-np.pi, np.pi, n)
    eta[:, 4] = rng.uniform(-max_pitch, max_pitch, n)
    eta[:, 5] = rng.uniform(-np.pi, np.pi, n)
    return eta


@pytest.mark.parametrize("eta", random_etas(50, 1))
def test_J_times_J_inverse_is_identity(eta):
    J, Jinv = (np.array(m) for m in J_FN(eta))
    assert np.allclose(J @ Jinv, np.eye(6), rtol=0, atol=1e-12 / np.cos(eta[4]) ** 2)
    assert np.allclose(Jinv @ J, np.eye(6), rtol=0, atol=1e-12 / np.cos(eta[4]) ** 2)
    assert np.allclose(Jinv, np.linalg.inv(J), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("eta", random_etas(50, 2, max_pitch=3.0))
def test_J1_is_the_zyx_composition_of_elementary_rotations(eta):
    phi, theta, psi = eta[3:]
    expected = Rz(psi) @ Ry(theta) @ Rx(phi)
    J1 = np.array(J1_FN(eta))
    assert np.max(np.abs(J1 - expected)) < 1e-15 * 10
    # and it is a rotation
    assert np.allclose(J1.T @ J1, np.eye(3), atol=1e-14)
    assert np.linalg.det(J1) == pytest.approx(1.0, abs=1e-14)
    # J's upper-left block is J1, blocks off the diagonal are zero
    J = np.array(J_FN(eta)[0])
    assert np.array_equal(J[:3, :3], J1)
    assert not J[:3, 3:].any() and not J[3:, :3].any()


def test_J1_rotates_body_axes_to_earth():
    # pure yaw of 90 deg: body x points along earth y
    J1 = np.array(J1_FN([0, 0, 0, 0, 0, np.pi / 2]))
    assert np.allclose(J1 @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    J1 = np.array(J1_FN([0, 0, 0, 0, 0.3, 0]))
    # NED: z down, so positive pitch moves the body x axis toward -z
    assert np.allclose(J1 @ [1, 0, 0], [np.cos(0.3), 0, -np.sin(0.3)], atol=1e-15)


@pytest.mark.parametrize("k", range(40))
def test_J2_matches_euler_rates_of_a_rotating_frame(k):
    rng = np.random.default_rng(100 + k)
    eta = np.r_[np.zeros(3), rng.uniform(-2.5, 2.5), rng.uniform(-1.3, 1.3), rng.uniform(-2.5, 2.5)]
    w = rng.normal(0, 1.0, 3)  # body rates [p q r]
    R0 = Rz(eta[5]) @ Ry(eta[4]) @ Rx(eta[3])
    assert np.allclose(euler_zyx(R0), eta[3:], atol=1e-12)
    h = 1e-5
    # R' = R S(w) with constant body rates: R(t) = R0 expm(S(w) t)
    plus = euler_zyx(R0 @ expm(skew(w) * h))
    minus = euler_zyx(R0 @ expm(-skew(w) * h))
    diff = (plus - minus + np.pi) % (2 * np.pi) - np.pi  # unwrap across +-pi
    rates = diff / (2 * h)
    J2 = np.array(J2_FN(eta)[0])
    scale = np.linalg.norm(w) / np.cos(eta[4]) ** 2
    assert np.allclose(J2 @ w, rates, rtol=0, atol=1e-8 * scale)
    # and the lower-right block of J is J2
    assert np.array_equal(np.array(J_FN(eta)[0])[3:, 3:], J2)


@pytest.mark.parametrize("eta", random_etas(20, 3))
def test_euler_rate_inverse_is_the_inverse(eta):
    T, Tinv = (np.array(m) for m in J2_FN(eta))
    assert np.allclose(T @ Tinv, np.eye(3), atol=1e-12 / np.cos(eta[4]) ** 2)
    # closed form of odin.md 3.5
    phi, theta = eta[3], eta[4]
    expected = np.array([
        [1, 0, -np.sin(theta)],
        [0, np.cos(phi), np.cos(theta) * np.sin(phi)],
        [0, -np.sin(phi), np.cos(theta) * np.cos(phi)],
    ])
    assert np.allclose(Tinv, expected, atol=1e-15)


@pytest.mark.filterwarnings("ignore:invalid value encountered")
@pytest.mark.parametrize("theta", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-4, -np.pi / 2 + 5e-4,
                                   np.pi / 2 + 1e-6, 3 * np.pi / 2, np.nan, np.inf])
def test_check_pitch_raises_near_the_singularity(theta):
    with pytest.raises(EulerSingularityError, match="singular"):
        check_pitch(theta)


@pytest.mark.parametrize("theta", [0.0, 0.5, -1.2, np.pi / 2 - 0.01, -(np.pi / 2 - 0.01), np.pi, 1.5])
def test_check_pitch_accepts_regular_attitudes(theta):
    check_pitch(theta)


def test_check_pitch_names_where():
    with pytest.raises(ValueError, match="initial pitch"):
        check_pitch(np.pi / 2, where="initial pitch")
