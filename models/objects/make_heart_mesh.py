"""Generate heart.obj: a heart-footprint prism for the heart object (run from anywhere).

The footprint is the union of two lobe disks and the convex hull of their near halves with a
small tip disk, so the far side (+x, the push direction) has two lobe tops on one line
(a stable two-point pivot edge) and the near side (-x) a rounded tip the finger pushes on.
The footprint is scaled so the distance from its centroid to the far tangent line is exactly
objects.md's d, and the mesh origin is the footprint centroid on the bottom face, so a
uniform prism's CoM sits at (0, 0, height / 2) = (0, 0, z_c).

The shape is star-shaped about a point on its axis, so the outline is sampled in polar
coordinates about that point and the caps are triangle fans from it: a closed, outward
facing mesh without a polygon-triangulation library.

Prints the footprint facts and the uniform-prism inertia used in heart.sdf.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

D_TRUTH = 0.0436  # m, pivot line to CoM projection (objects.md)
Z_C_TRUTH = 0.0980  # m
MASS = 0.219  # kg
HEIGHT = 2 * Z_C_TRUTH  # uniform prism: CoM at half height
N_OUTLINE = 160

# Unscaled shape (u: heart axis, lobes at +u; v: lateral).
LOBE_R, LOBE_V = 1.0, 0.75  # lobe disks centred at (0, +-LOBE_V)
TIP_U, TIP_R = -2.1, 0.25  # tip disk centred at (TIP_U, 0)


def _ray_exit(center: np.ndarray, radius: float, origin: np.ndarray, direction: np.ndarray):
    """Entry and exit distances of the ray origin + s*direction through a disk, or None."""
    oc = origin - center
    b = oc @ direction
    disc = b * b - (oc @ oc - radius * radius)
    if disc < 0:
        return None
    root = np.sqrt(disc)
    return -b - root, -b + root


def _hull_exit(origin: np.ndarray, direction: np.ndarray) -> float:
    """Exit distance of the ray from the convex hull of the near half-lobes and the tip disk."""
    # Support-function test on a dense set of hull boundary candidates is simplest: sample
    # the three circles (near halves for the lobes), keep the convex hull, intersect the ray.
    pts = []
    for ang in np.linspace(0, 2 * np.pi, 720, endpoint=False):
        c, s = np.cos(ang), np.sin(ang)
        pts.append([TIP_U + TIP_R * c, TIP_R * s])
        if c <= 0:
            pts.append([LOBE_R * c, LOBE_V + LOBE_R * s])
            pts.append([LOBE_R * c, -LOBE_V + LOBE_R * s])
    pts = np.array(pts)
    hull = _convex_hull(pts)
    best = 0.0
    for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
        edge = b - a
        mat = np.array([direction, -edge]).T
        if abs(np.linalg.det(mat)) < 1e-12:
            continue
        s, t = np.linalg.solve(mat, a - origin)
        if s > 0 and 0 <= t <= 1:
            best = max(best, s)
    return best


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain, counter-clockwise."""
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(points):
        out: list[np.ndarray] = []
        for p in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], p - out[-2]) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def heart_outline() -> tuple[np.ndarray, np.ndarray]:
    """Counter-clockwise outline (N, 2) in (u, v) and the fan centre it is star-shaped about."""
    origin = np.array([-0.6, 0.0])
    outline = []
    for phi in np.linspace(0, 2 * np.pi, N_OUTLINE, endpoint=False):
        direction = np.array([np.cos(phi), np.sin(phi)])
        reach = _hull_exit(origin, direction)
        # Extend through lobe disks overlapping the covered interval [0, reach].
        grown = True
        while grown:
            grown = False
            for cv in (LOBE_V, -LOBE_V):
                hit = _ray_exit(np.array([0.0, cv]), LOBE_R, origin, direction)
                if hit is not None and hit[0] <= reach + 1e-12 and hit[1] > reach + 1e-12:
                    reach, grown = hit[1], True
        outline.append(origin + reach * direction)
    return np.array(outline), origin


def polygon_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and centroid of a simple counter-clockwise polygon."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2
    cx = ((x + xn) * cross).sum() / (6 * area)
    cy = ((y + yn) * cross).sum() / (6 * area)
    return area, np.array([cx, cy])


def polygon_second_moments(poly: np.ndarray) -> tuple[float, float]:
    """Area moments Ixx = int y^2 dA, Iyy = int x^2 dA about the polygon's origin."""
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    i_yy_area = ((y * y + y * yn + yn * yn) * cross).sum() / 12  # int y^2
    i_xx_area = ((x * x + x * xn + xn * xn) * cross).sum() / 12  # int x^2
    return i_yy_area, i_xx_area


def main() -> None:
    outline, fan_center = heart_outline()
    _, centroid = polygon_centroid(outline)
    far_u = outline[:, 0].max()
    scale = D_TRUTH / (far_u - centroid[0])
    poly = (outline - centroid) * scale  # (x, y) in the object frame, origin at the centroid
    center = (fan_center - centroid) * scale
    area, check = polygon_centroid(poly)
    assert np.allclose(check, 0, atol=1e-12)

    n = len(poly)
    verts = [(*p, 0.0) for p in poly] + [(*p, HEIGHT) for p in poly]
    verts += [(*center, 0.0), (*center, HEIGHT)]
    bottom_c, top_c = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces.append((i, j, n + j))  # side, outward for a counter-clockwise outline
        faces.append((i, n + j, n + i))
        faces.append((bottom_c, j, i))  # bottom, facing -z
        faces.append((top_c, n + i, n + j))  # top, facing +z

    out = Path(__file__).with_name("heart.obj")
    with out.open("w") as f:
        f.write("# Heart-footprint prism for tipdrake (generated by make_heart_mesh.py).\n")
        f.write("# Frame: origin at the footprint centroid on the bottom face, lobes at +x.\n")
        for v in verts:
            f.write(f"v {v[0]:.7f} {v[1]:.7f} {v[2]:.7f}\n")
        # Flat per-face normals: the VTK renderer refuses OBJ files without normals.
        v = np.array(verts)
        for a, b, c in faces:
            normal = np.cross(v[b] - v[a], v[c] - v[a])
            normal /= np.linalg.norm(normal)
            f.write(f"vn {normal[0]:.6f} {normal[1]:.6f} {normal[2]:.6f}\n")
        for k, (a, b, c) in enumerate(faces):
            f.write(f"f {a + 1}//{k + 1} {b + 1}//{k + 1} {c + 1}//{k + 1}\n")

    int_y2, int_x2 = polygon_second_moments(poly)
    rho_area = MASS / area  # per unit footprint area (mass spread over the prism height)
    ixx = rho_area * int_y2 + MASS * HEIGHT**2 / 12
    iyy = rho_area * int_x2 + MASS * HEIGHT**2 / 12
    izz = rho_area * (int_x2 + int_y2)
    print(f"wrote {out}")
    print(
        f"footprint area {area:.6f} m^2, x range [{poly[:, 0].min():.5f}, {poly[:, 0].max():.5f}]"
    )
    print(f"y range [{poly[:, 1].min():.5f}, {poly[:, 1].max():.5f}], height {HEIGHT:.5f}")
    print(f"uniform prism inertia about CoM: ixx {ixx:.4e} iyy {iyy:.4e} izz {izz:.4e}")


if __name__ == "__main__":
    main()
