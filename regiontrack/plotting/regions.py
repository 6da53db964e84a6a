"""How each region type is drawn: its bounds along coordinates and its shape in 3-D.

Drawing is one dispatch on the :class:`regiontrack.regions.Region` class
(:data:`DRAWINGS`: a shape function and a bound label per class); the numbers come
from the Region itself (:meth:`~regiontrack.regions.Region.bounds`, its fields), and an
intersection is drawn as its parts.  Every region is a set in the scaled error
dEtaS = S(t) (eta - eta_o(t)) (eq. 5): a point d of its boundary is drawn at
eta = eta_o + S^-1 d.  Only the position part is drawn in 3-D (angle
coordinates of a region are ignored there, i.e. it is drawn at zero attitude
error); coordinates a region leaves free extend to the edges of the view.
Every artist carries a gid ``region:<type>`` (tests and tools find them by it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from .. import regions as rg
from ..reference import sample_scaling
from ..regions import COORDINATES

__all__ = ["scaling_matrices", "coordinate_bounds", "region_shapes", "draw_region", "draw_regions", "Shape",
           "Drawing", "DRAWINGS"]

POSITION = ("x", "y", "z")


def scaling_matrices(config, t: np.ndarray) -> np.ndarray:
    """S(t) at the sample times, shape (len(t), 6, 6)."""
    return sample_scaling(config.reference.scaling, t)


# ----------------------------------------------------------------------------- bounds along a coordinate
def _centre(r, n):
    return list(r.center) if r.center is not None else [0.0] * n


def _tex(c):
    from .style import COORD_TEX

    return COORD_TEX[c]


def coordinate_bounds(config, t: np.ndarray) -> dict[int, list[tuple[np.ndarray, np.ndarray, str]]]:
    """Per coordinate j of eta - eta_o, the (lower, upper, label) the regions imply over time.

    Exact for a diagonal S(t) (bound / S_jj); with a full S matrix no coordinate
    bounds are drawn (the distance-to-boundary figure shows every region).
    """
    S = scaling_matrices(config, t)
    diagonal = np.allclose(S, np.eye(6)[None] * np.diagonal(S, axis1=1, axis2=2)[:, None, :])
    out: dict[int, list] = {}
    if not diagonal:
        return out
    s = np.diagonal(S, axis1=1, axis2=2)
    for leaf in _leaves(config):
        for c, lo, hi in leaf.bounds():
            label = DRAWINGS[type(leaf)].bound_label(c)
            j = COORDINATES.index(c)
            out.setdefault(j, []).append((np.full_like(t, lo) / s[:, j], np.full_like(t, hi) / s[:, j], label))
    return out


# ----------------------------------------------------------------------------- 3-D shapes
@dataclass
class Shape:
    """Points of a region's boundary in eta positions (m), ready to draw.

    ``kind``: 'lines' (a list of (n, 3) polylines), 'grid' (a (rows, cols, 3) wireframe
    surface) or 'polygons' (a list of (n, 3) planar polygons, filled); ``arrow``:
    (start, vector) for a half-space's inward normal.
    """

    region: str
    kind: str
    points: Any   # by kind: a list of arrays, a (rows, cols, 3) array or (start, vector); see above
    fill: bool = False


def _to_eta(d, eta_o, S_inv):
    """Points of dEtaS (position part, (..., 3)) to eta positions: eta_o + S^-1 d."""
    return eta_o[:3] + d @ S_inv.T


def _d_range(view, eta_o, S):
    """The box of dEtaS positions that covers the view box (lo, hi) of eta positions."""
    lo, hi = view
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    d = (corners - eta_o[:3]) @ S.T
    return d.min(axis=0), d.max(axis=0)


def _box_edges_and_faces(lo, hi):
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if np.count_nonzero(corners[a] != corners[b]) == 1]
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return corners, edges, faces


def _box_shapes(r, eta_o, S, view):
    centre = dict(zip(r.coordinates, _centre(r, len(r.coordinates))))
    half = dict(zip(r.coordinates, r.half_widths))
    if not any(c in half for c in POSITION):
        return []          # an attitude box: nothing to draw in position space
    dlo, dhi = _d_range(view, eta_o, S)
    lo = np.array([centre[c] - half[c] if c in half else dlo[k] for k, c in enumerate(POSITION)])
    hi = np.array([centre[c] + half[c] if c in half else dhi[k] for k, c in enumerate(POSITION)])
    corners, edges, faces = _box_edges_and_faces(lo, hi)
    pts = _to_eta(corners, eta_o, np.linalg.inv(S))
    # the faces of coordinates the box leaves free are the view's edges, not the region's
    bounded = [k for k, c in enumerate(POSITION) if c in half]
    on_boundary = [f for f in faces if any(np.ptp(corners[f][:, k]) == 0 for k in bounded)]
    return [Shape(r.kind, "polygons", [pts[f] for f in on_boundary], fill=True),
            Shape(r.kind, "lines", [pts[[a, b]] for a, b in edges])]


def _quadric_shapes(kind, axes_by_coord, centre_by_coord, eta_o, S, view):
    """Ellipsoid, elliptic cylinder or slab with semi-axes along the given position coordinates."""
    pos = [c for c in POSITION if c in axes_by_coord]
    if not pos:
        return []
    c0 = np.array([centre_by_coord.get(c, 0.0) for c in POSITION])
    semi = np.array([axes_by_coord.get(c, 1.0) for c in POSITION])
    if len(pos) == 1:       # a slab between two planes
        k = POSITION.index(pos[0])
        return _slab_shapes(kind, k, c0[k] - semi[k], c0[k] + semi[k], eta_o, S, view)
    if len(pos) == 3:
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
        d = c0 + np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1) * semi
    else:                   # the free coordinate runs along the view
        free = next(k for k, c in enumerate(POSITION) if c not in axes_by_coord)
        k0, k1 = [k for k in range(3) if k != free]
        dlo, dhi = _d_range(view, eta_o, S)
        u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, 1, 2))
        d = np.zeros(u.shape + (3,))
        d[..., k0] = c0[k0] + semi[k0] * np.cos(u)
        d[..., k1] = c0[k1] + semi[k1] * np.sin(u)
        d[..., free] = dlo[free] + w * (dhi[free] - dlo[free])
    return [Shape(kind, "grid", _to_eta(d, eta_o, np.linalg.inv(S)))]


def _sphere_shapes(r, eta_o, S, view):
    centre = dict(zip(r.coordinates, _centre(r, len(r.coordinates))))
    return _quadric_shapes(r.kind, {c: r.radius for c in r.coordinates if c in POSITION}, centre, eta_o, S, view)


def _ellipsoid_shapes(r, eta_o, S, view):
    centre = dict(zip(r.coordinates, _centre(r, len(r.coordinates))))
    semi = {c: a for c, a in zip(r.coordinates, r.semi_axes) if c in POSITION}
    return _quadric_shapes(r.kind, semi, centre, eta_o, S, view)


def _cylinder_shapes(r, eta_o, S, view):
    across = [c for c in POSITION if c != r.axis]
    return _quadric_shapes(r.kind, {c: r.radius for c in across}, dict(zip(across, _centre(r, 2))),
                           eta_o, S, view)


def _plane_in_box(normal, offset, lo, hi):
    """Vertices (ordered) of the polygon where normal . p = offset cuts the box [lo, hi]; may be empty."""
    corners, edges, _ = _box_edges_and_faces(lo, hi)
    pts = []
    for a, b in edges:
        fa, fb = corners[a] @ normal - offset, corners[b] @ normal - offset
        if fa == 0:
            pts.append(corners[a])
        if fa * fb < 0:
            pts.append(corners[a] + fa / (fa - fb) * (corners[b] - corners[a]))
    if len(pts) < 3:
        return np.zeros((0, 3))
    pts = np.unique(np.round(np.array(pts), 12), axis=0)
    centre = pts.mean(axis=0)
    e1 = pts[0] - centre
    e1 /= np.linalg.norm(e1) or 1.0
    e2 = np.cross(normal / np.linalg.norm(normal), e1)
    angles = np.arctan2((pts - centre) @ e2, (pts - centre) @ e1)
    return pts[np.argsort(angles)]


def _plane_polygon(normal_d, offset_d, eta_o, S, view):
    """The plane normal_d . d = offset_d of dEtaS, in eta, clipped to the view (may be empty)."""
    normal = S.T @ normal_d                          # in eta: n . S (eta - eta_o) = offset
    return _plane_in_box(normal, offset_d + normal @ eta_o[:3], *view)


def _slab_shapes(kind, k, lower, upper, eta_o, S, view):
    e = np.eye(3)[k]
    polygons = [p for p in (_plane_polygon(e, lower, eta_o, S, view), _plane_polygon(e, upper, eta_o, S, view))
                if len(p) >= 3]
    return [Shape(kind, "polygons", polygons, fill=True)] if polygons else []


def _depth_band_shapes(r, eta_o, S, view):
    return _slab_shapes(r.kind, 2, r.z_min, r.z_max, eta_o, S, view)


def _half_space_shapes(r, eta_o, S, view):
    n = np.array([r.normal.get(c, 0.0) for c in POSITION])
    if not n.any():
        return []        # a bound on the attitude only
    polygon = _plane_polygon(n, r.offset, eta_o, S, view)
    if len(polygon) < 3:
        return []
    normal_eta = S.T @ n
    inward = -normal_eta / np.linalg.norm(normal_eta) * 0.12 * np.max(view[1] - view[0])
    return [Shape(r.kind, "polygons", [polygon], fill=True),
            Shape(r.kind, "arrow", (polygon.mean(axis=0), inward))]


@dataclass(frozen=True)
class Drawing:
    """How one Region class is drawn: ``shapes(region, eta_o (6,), S position block (3, 3), view (lo, hi))``
    and the legend label of its bound along a coordinate."""

    shapes: Callable[..., list[Shape]]
    bound_label: Callable[[str], str]


#: Region class -> its drawing (an intersection is drawn as its parts, :meth:`Region.leaves`)
DRAWINGS: dict[type[rg.Region], Drawing] = {
    rg.Box: Drawing(_box_shapes, lambda c: rf"$\pm b_{{{_tex(c)}}}$"),
    rg.Sphere: Drawing(_sphere_shapes, lambda c: r"sphere extent $\pm R$"),
    rg.Ellipsoid: Drawing(_ellipsoid_shapes, lambda c: rf"ellipsoid extent $\pm a_{{{_tex(c)}}}$"),
    rg.Cylinder: Drawing(_cylinder_shapes, lambda c: r"cylinder extent $\pm R$"),
    rg.DepthBand: Drawing(_depth_band_shapes, lambda c: r"depth band $[z_{min}, z_{max}]$"),
    rg.HalfSpace: Drawing(_half_space_shapes, lambda c: "half-space bound"),
}


def _leaves(config) -> list[rg.Region]:
    """The config's regions as Region objects, intersections split into their parts."""
    return [leaf for entry in config.regions for leaf in _as_region(entry).leaves()]


def _as_region(region) -> rg.Region:
    """A Region, from itself or from its config entry."""
    return region if isinstance(region, rg.Region) else region.to_region()


def region_shapes(region, eta_o, S6, view) -> list[Shape]:
    """The boundary of one region (a Region or its config entry) at one instant, as drawable point
    sets (empty: nothing to draw)."""
    S = np.linalg.inv(np.linalg.inv(S6)[:3, :3])    # the position block of S, as seen at zero attitude error
    return [shape for leaf in _as_region(region).leaves()
            for shape in DRAWINGS[type(leaf)].shapes(leaf, np.asarray(eta_o, dtype=float), S, view)]


def _render(ax, shape: Shape, color) -> list:
    gid = f"region:{shape.region}"
    if shape.kind == "lines":
        art = Line3DCollection(shape.points, colors=[color], linewidths=1.0, gid=gid)
        ax.add_collection3d(art)
        return [art]
    if shape.kind == "polygons":
        art = Poly3DCollection(shape.points, facecolors=[color], edgecolors=[color], linewidths=0.6,
                               alpha=0.07 if shape.region == rg.Box.kind else 0.14, gid=gid)
        ax.add_collection3d(art)
        return [art]
    if shape.kind == "grid":
        p = shape.points
        art = ax.plot_wireframe(p[..., 0], p[..., 1], p[..., 2], color=color, linewidth=0.5, alpha=0.7,
                                rstride=1, cstride=1 if p.shape[0] > 2 else 2)
        art.set_gid(gid)
        return [art]
    if shape.kind == "arrow":
        start, vector = shape.points
        art = ax.quiver(*start, *vector, color=color, linewidth=1.2, arrow_length_ratio=0.3)
        art.set_gid(gid)
        return [art]
    raise ValueError(f"unknown shape kind {shape.kind!r}")  # pragma: no cover


def draw_region(ax, region, eta_o, S6, view, color) -> list:
    """Draw one region entry at one instant; returns the artists (empty if it has no position part)."""
    return [a for shape in region_shapes(region, eta_o, S6, view) for a in _render(ax, shape, color)]


def draw_regions(ax, config, eta_o, S6, view, color) -> list:
    return [a for leaf in _leaves(config) for a in draw_region(ax, leaf, eta_o, S6, view, color)]
