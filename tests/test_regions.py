"""Region functions of eqs. (4)-(7): membership by construction, gradients by finite differences."""

import casadi as ca
import numpy as np
import pytest

from regiontrack.regions import (
    Box,
    Cylinder,
    DepthBand,
    Ellipsoid,
    HalfSpace,
    Intersection,
    Sphere,
    coordinate_index,
)

D = ca.SX.sym("dEtaS", 6)
FD_STEP = 1e-6


def region_function(region):
    f = ca.vertcat(*region.functions(D))
    return ca.Function("f", [D], [f, ca.jacobian(f, D)])


def values(fn, d):
    return np.array(fn(d)[0]).ravel()


def unit_vectors(rng, n, dim):
    u = rng.normal(size=(n, dim))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def assert_membership(fn, inside, outside):
    for d in inside:
        f = values(fn, d)
        assert np.all(f <= 0), (d, f)
    for d in outside:
        f = values(fn, d)
        assert np.max(f) > 0, (d, f)


def fd_gradient_error(fn, points):
    """Worst relative gap between the AD Jacobian and central differences."""
    worst = 0.0
    for d in points:
        J = np.array(fn(d)[1])
        fd = np.empty_like(J)
        for j in range(6):
            e = np.zeros(6)
            e[j] = FD_STEP
            fd[:, j] = (values(fn, d + e) - values(fn, d - e)) / (2 * FD_STEP)
        worst = max(worst, np.max(np.abs(J - fd)) / max(np.max(np.abs(J)), 1.0))
    return worst


def rand6(rng, n, scale=3.0):
    return rng.uniform(-scale, scale, (n, 6))


# ----------------------------------------------------------------------------- cases
def box_case(rng):
    coords = ["x", "z", "phi", "psi"]
    b = np.array([0.3, 0.5, 0.05, 0.1])
    c = np.array([0.2, -1.0, 0.01, -0.02])
    region = Box(coords, b, [1000, 1000, 3000, 3000], c)
    idx = [coordinate_index(k) for k in coords]
    inside, outside = [], []
    for _ in range(200):
        d = rand6(rng, 1)[0]
        u = rng.uniform(-0.999, 0.999, len(idx))
        d[idx] = c + u * b
        inside.append(d.copy())
        k = rng.integers(len(idx))           # push one coordinate just (or far) past its face
        u[k] = rng.choice([-1, 1]) * rng.choice([1.001, rng.uniform(1.001, 5)])
        d[idx] = c + u * b
        outside.append(d)
    def numpy_f(d):
        return (d[idx] - c) ** 2 - b**2
    return region, inside, outside, numpy_f


def sphere_case(rng, coords=("x", "y", "z")):
    R = 1.2
    c = rng.uniform(-1, 1, len(coords))
    region = Sphere(R, 2000, list(coords), c)
    idx = [coordinate_index(k) for k in coords]
    inside, outside = [], []
    for u in unit_vectors(rng, 200, len(idx)):
        d = rand6(rng, 1)[0]
        d[idx] = c + R * rng.uniform(0, 0.999) * u
        inside.append(d.copy())
        d[idx] = c + R * rng.choice([1.001, rng.uniform(1.001, 4)]) * u
        outside.append(d)
    return region, inside, outside, lambda d: np.array([np.sum((d[idx] - c) ** 2) - R**2])


def ellipsoid_case(rng):
    coords = ["x", "y", "z"]
    a = np.array([2.0, 0.5, 1.0])
    c = np.array([0.5, 0.0, -0.3])
    region = Ellipsoid(a, 500, coords, c)
    idx = [0, 1, 2]
    inside, outside = [], []
    for u in unit_vectors(rng, 200, 3):
        d = rand6(rng, 1)[0]
        d[idx] = c + a * u * rng.uniform(0, 0.999)
        inside.append(d.copy())
        d[idx] = c + a * u * rng.choice([1.001, rng.uniform(1.001, 4)])
        outside.append(d)
    return region, inside, outside, lambda d: np.array([np.sum(((d[idx] - c) / a) ** 2) - 1])


def cylinder_case(rng):
    R = 0.9
    c = np.array([1.0, -0.5])                # (x, z) across a y axis
    region = Cylinder("y", R, 800, c)
    idx = [0, 2]
    inside, outside = [], []
    for u in unit_vectors(rng, 200, 2):
        d = rand6(rng, 1)[0]
        d[1] = rng.uniform(-100, 100)           # anywhere along the axis
        d[idx] = c + R * rng.uniform(0, 0.999) * u
        inside.append(d.copy())
        d[idx] = c + R * rng.choice([1.001, rng.uniform(1.001, 4)]) * u
        outside.append(d)
    return region, inside, outside, lambda d: np.array([np.sum((d[idx] - c) ** 2) - R**2])


def depth_band_case(rng):
    z_min, z_max = -0.5, 1.5
    region = DepthBand(z_min, z_max, 300)
    inside, outside = [], []
    for _ in range(200):
        d = rand6(rng, 1)[0] * 10
        d[2] = rng.uniform(z_min + 1e-3, z_max - 1e-3)
        inside.append(d.copy())
        gap = rng.choice([1e-3, rng.uniform(1e-3, 5)])
        d[2] = z_max + gap if rng.random() < 0.5 else z_min - gap
        outside.append(d)
    mid, half = 0.5 * (z_min + z_max), 0.5 * (z_max - z_min)
    return region, inside, outside, lambda d: np.array([(d[2] - mid) ** 2 - half**2])


def half_space_case(rng):
    normal = {"x": 1.0, "z": -2.0, "psi": 0.5}
    offset = 0.5
    region = HalfSpace(normal, offset, 100)
    n = np.zeros(6)
    for k, w in normal.items():
        n[coordinate_index(k)] = w
    unit = n / np.linalg.norm(n)
    inside, outside = [], []
    for _ in range(200):
        p = rand6(rng, 1)[0] * 5
        p0 = p - (p @ n - offset) / (n @ n) * n     # on the boundary plane
        assert abs(p0 @ n - offset) < 1e-12
        dist = rng.choice([1e-3, rng.uniform(1e-3, 5)])
        inside.append(p0 - dist * unit)
        outside.append(p0 + dist * unit)
    return region, inside, outside, lambda d: np.array([n @ d - offset])


CASES = {
    "box": box_case,
    "sphere": sphere_case,
    "sphere_xy": lambda rng: sphere_case(rng, ("x", "y")),
    "ellipsoid": ellipsoid_case,
    "cylinder": cylinder_case,
    "depth_band": depth_band_case,
    "half_space": half_space_case,
}


@pytest.fixture(params=list(CASES), scope="module")
def case(request):
    rng = np.random.default_rng(list(CASES).index(request.param))
    region, inside, outside, numpy_f = CASES[request.param](rng)
    return request.param, region, region_function(region), inside, outside, numpy_f


def test_membership_by_construction(case):
    _, region, fn, inside, outside, _ = case
    assert_membership(fn, inside, outside)


def test_values_match_numpy(case):
    _, region, fn, inside, outside, numpy_f = case
    for d in inside[:50] + outside[:50]:
        assert np.allclose(values(fn, d), numpy_f(d), rtol=1e-13, atol=1e-13)


def test_gradient_matches_central_differences(case):
    _, region, fn, inside, outside, _ = case
    assert fd_gradient_error(fn, inside[:30] + outside[:30]) < 1e-8


def test_gains_one_per_function(case):
    _, region, fn, *_ = case
    assert len(region.gains()) == fn.size1_out(0) == region.size
    assert all(k > 0 for k in region.gains())


def test_box_scalar_gain_broadcasts():
    box = Box(["x", "y"], [1.0, 2.0], 50.0)
    assert box.gains() == [50.0, 50.0]


def test_box_functions_are_per_coordinate():
    """Eqs. (6)-(7): the box in all six coordinates is six functions, only its own coordinate in each."""
    b = np.array([0.3, 0.3, 0.3, 0.05, 0.05, 0.05])
    fn = region_function(Box(["x", "y", "z", "phi", "theta", "psi"], b, [1] * 6))
    d = np.array([0.1, -0.4, 0.0, 0.06, -0.01, 0.2])
    assert np.allclose(values(fn, d), d**2 - b**2, rtol=1e-15)
    J = np.array(fn(d)[1])
    assert np.allclose(J, np.diag(2 * d), rtol=1e-15)


# ----------------------------------------------------------------------------- intersection
def test_intersection_is_all_of_its_regions():
    rng = np.random.default_rng(3)
    sphere = Sphere(1.2, 2000, ["x", "y", "z"], [0.3, 0.0, 0.0])
    box = Box(["x", "y", "z", "phi"], [1.0, 0.8, 2.0, 0.05], [10, 10, 10, 30])
    half = HalfSpace({"x": -1.0, "y": -1.0}, 0.2, 5)
    band = DepthBand(-0.6, 0.9, 7)
    inter = Intersection([sphere, box, Intersection([half, band])])
    fn = region_function(inter)
    assert inter.gains() == sphere.gains() + box.gains() + half.gains() + band.gains()
    assert fn.size1_out(0) == 1 + 4 + 1 + 1

    def distances(d):  # signed distances to each boundary (negative inside), independent of f
        return np.array([
            np.linalg.norm(d[:3] - [0.3, 0, 0]) - 1.2,
            *(np.abs(d[[0, 1, 2, 3]]) - [1.0, 0.8, 2.0, 0.05]),
            (-d[0] - d[1] - 0.2) / np.sqrt(2),
            abs(d[2] - 0.15) - 0.75,
        ])

    n_in = n_out = 0
    for _ in range(4000):
        d = rng.uniform([-1.5, -1.5, -1.5, -0.08, -1, -1], [1.5, 1.5, 1.5, 0.08, 1, 1])
        dist = distances(d)
        if np.min(np.abs(dist)) < 1e-6:
            continue
        inside = bool(np.all(dist < 0))
        f = values(fn, d)
        assert bool(np.all(f <= 0)) == inside
        assert np.array_equal(f <= 0, dist < 0)  # each function agrees with its own region
        n_in += inside
        n_out += not inside
    assert n_in > 100 and n_out > 100
    pts = [rng.uniform(-1.5, 1.5, 6) for _ in range(30)]
    assert fd_gradient_error(fn, pts) < 1e-8


def test_unknown_coordinate_is_rejected():
    with pytest.raises(ValueError, match="unknown coordinate"):
        Box(["q"], [1.0], [1.0])
    with pytest.raises(ValueError, match="axis"):
        Cylinder("phi", 1.0, 1.0)


def test_potential_limits_default_to_the_paper_quadratic():
    sphere = Sphere(1.0, 10)
    box = Box(["x", "y"], [1.0, 1.0], [1, 1])
    assert sphere.limits() == [float("inf")]
    box.potential_limit = 0.3
    assert box.limits() == [0.3, 0.3]
    inter = Intersection([sphere, box])
    assert inter.limits() == [float("inf"), 0.3, 0.3]  # each member keeps its own
    inter.potential_limit = 2.0
    assert inter.limits() == [2.0, 2.0, 2.0]           # the intersection's own limit covers all
