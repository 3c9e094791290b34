"""Object shapes built from trimesh primitives and convex hulls.

Each function returns a list of ``(mesh, material_kind, variant)`` pieces in the
object's local frame (origin on the ground at the footprint centre, x along the
object's length, z up); :func:`place` moves them into the world.  Sizes in metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

Piece = tuple[trimesh.Trimesh, str, int]


def _box(extents, center) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(center))


def _hull(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, float))


def house(length, width, wall_height, roof_height, roof: str, wall_var: int, roof_var: int,
          overhang: float = 0.4) -> list[Piece]:
    """Walls (box) and a roof: pitched ``gable`` (ridge along x) or ``hip``; ``flat``
    (a slab with a parapet, kind flatroof), ``shed`` (one slope, high along +y) or
    ``mansard`` (steep lower slopes on all four sides, a shallow hipped top)."""
    walls = _box((length, width, wall_height), (0, 0, wall_height / 2))
    L, W = length / 2 + overhang, width / 2 + overhang
    h0, h1 = wall_height, wall_height + roof_height
    if roof == "flat":
        rl, rw = length + 0.3, width + 0.3
        return [(walls, "wall", wall_var), (_box((rl, rw, 0.35), (0, 0, h0 + 0.175)), "flatroof", roof_var)]
    if roof == "shed":
        low = [(sx * L, -W, h0) for sx in (-1, 1)] + [(sx * L, -W, h0 - 0.15) for sx in (-1, 1)]
        high = [(sx * L, W, h0 + roof_height * 0.6) for sx in (-1, 1)] + [(sx * L, W, h0 - 0.15) for sx in (-1, 1)]
        return [(walls, "wall", wall_var), (_hull(low + high), "roof", roof_var)]
    if roof == "mansard":
        eave = [(sx * L, sy * W, h0) for sx in (-1, 1) for sy in (-1, 1)]
        bx, by = L - min(1.2, 0.3 * W), W - min(1.2, 0.3 * W)
        brk = [(sx * bx, sy * by, h0 + roof_height * 0.75) for sx in (-1, 1) for sy in (-1, 1)]
        top = [(sx * max(bx - by * 0.6, 0.3), sy * by * 0.4, h1) for sx in (-1, 1) for sy in (-1, 1)]
        under = [(x, y, h0 - 0.15) for x, y, _ in eave]
        return [(walls, "wall", wall_var), (_hull(eave + brk + top + under), "roof", roof_var)]
    ridge = L if roof == "gable" else max(L - W, 0.5)
    eave = [(sx * L, sy * W, h0) for sx in (-1, 1) for sy in (-1, 1)]
    top = [(-ridge, 0, h1), (ridge, 0, h1)]
    # a thin slab under the eaves keeps the hull closed and gives the roof a visible edge
    under = [(x, y, h0 - 0.15) for x, y, _ in eave]
    roof_mesh = _hull(eave + top + under)
    return [(walls, "wall", wall_var), (roof_mesh, "roof", roof_var)]


def porch(length, depth, height, x, y_wall, side: int, wall_var: int, roof_var: int) -> list[Piece]:
    """A porch against a wall at y = ``y_wall`` (house frame), reaching ``depth`` metres
    out on the ``side`` (+1 / -1) of y, centred at x: a floor (kind plinth), two posts
    (kind post) and a lean-to roof sloping away from the wall (kind roof)."""
    yc = y_wall + side * depth / 2
    floor = _box((length, depth, 0.25), (x, yc, 0.125))
    pieces = [(floor, "plinth", 0)]
    for sx in (-1, 1):
        pieces.append((_box((0.18, 0.18, height), (x + sx * (length / 2 - 0.15), y_wall + side * (depth - 0.15),
                                                   height / 2)), "post", 0))
    yo = y_wall + side * (depth + 0.2)
    roof = _hull([(x + sx * (length / 2 + 0.2), y_wall, height + 0.45) for sx in (-1, 1)]
                 + [(x + sx * (length / 2 + 0.2), yo, height) for sx in (-1, 1)]
                 + [(x + sx * (length / 2 + 0.2), y, height - 0.12) for sx in (-1, 1) for y in (y_wall, yo)])
    pieces.append((roof, "roof", roof_var))
    return pieces


def garage(length, width, height, wall_var: int) -> list[Piece]:
    return [(_box((length, width, height), (0, 0, height / 2)), "wall", wall_var),
            (_box((length + 0.3, width + 0.3, 0.25), (0, 0, height + 0.125)), "flatroof", 0)]


def large_building(length, width, height, wall_var: int, roof_var: int, rng) -> list[Piece]:
    """Box block with a flat roof, a parapet and rooftop units."""
    pieces = [(_box((length, width, height), (0, 0, height / 2)), "wall", wall_var),
              (_box((length + 0.4, width + 0.4, 0.6), (0, 0, height + 0.3)), "flatroof", roof_var)]
    for _ in range(int(rng.integers(1, 4))):
        s = rng.uniform(2, 5, 2)
        c = rng.uniform(-0.3, 0.3, 2) * (length, width)
        pieces.append((_box((s[0], s[1], 1.8), (c[0], c[1], height + 1.5)), "flatroof", roof_var + 1))
    return pieces


def deciduous_tree(height, crown_radius, rng, foliage_var: int) -> list[Piece]:
    trunk_h = height * rng.uniform(0.3, 0.45)
    trunk = trimesh.creation.cylinder(radius=max(0.12, crown_radius * 0.1), height=trunk_h, sections=6)
    trunk.apply_translation((0, 0, trunk_h / 2))
    crown = trimesh.creation.icosphere(subdivisions=0, radius=1.0)
    # squash and roughen the crown so no two trees share a silhouette
    crown.vertices *= rng.uniform(0.8, 1.15, crown.vertices.shape)
    crown.vertices *= (crown_radius, crown_radius, (height - trunk_h) / 2)
    crown = _hull(crown.vertices + (0, 0, trunk_h + (height - trunk_h) / 2))
    return [(trunk, "trunk", 0), (crown, "foliage", foliage_var)]


def conifer(height, radius, rng, var: int) -> list[Piece]:
    trunk_h = height * 0.15
    trunk = trimesh.creation.cylinder(radius=max(0.1, radius * 0.12), height=trunk_h, sections=6)
    trunk.apply_translation((0, 0, trunk_h / 2))
    pieces = [(trunk, "trunk", 1)]
    tiers = int(rng.integers(2, 4))
    for k in range(tiers):  # stacked cones, narrowing upwards
        z0 = trunk_h + k * (height - trunk_h) / (tiers + 1)
        r = radius * (1 - k / (tiers + 0.5))
        cone = trimesh.creation.cone(radius=r, height=(height - z0) * 0.7 if k < tiers - 1 else height - z0,
                                     sections=8)
        cone.apply_translation((0, 0, z0))
        pieces.append((cone, "conifer", var))
    return pieces


def shrub_row(length, width, height, var: int) -> list[Piece]:
    """A hedge: a box with a rounded top (hull of two boxes)."""
    core = _box((length, width, height * 0.8), (0, 0, height * 0.4))
    top = _box((length - 0.2, width * 0.6, height), (0, 0, height / 2))
    return [(_hull(np.vstack([core.vertices, top.vertices])), "hedge", var)]


def car(length, width, height, paint_var: int) -> list[Piece]:
    """Body with a tapered cabin (glass) and four wheels."""
    body_h = height * 0.55
    z0 = 0.25
    body = _hull([(sx * length / 2 * (0.97 if sz else 1), sy * width / 2, z0 + sz * body_h)
                  for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 1)])
    cl, cw = length * 0.5, width * 0.84
    cabin = _hull([(sx * cl / 2 - 0.1 * length, sy * cw / 2, z0 + body_h) for sx in (-1, 1) for sy in (-1, 1)]
                  + [(sx * cl / 2 * 0.7 - 0.12 * length, sy * cw / 2 * 0.92, height) for sx in (-1, 1)
                     for sy in (-1, 1)])
    pieces = [(body, "paint", paint_var), (cabin, "glass", 0)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            w = trimesh.creation.cylinder(radius=0.32, height=0.22, sections=8)
            w.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
            w.apply_translation((sx * length * 0.32, sy * (width / 2 - 0.08), 0.32))
            pieces.append((w, "tyre", 0))
    return pieces


def truck(length, width, height, paint_var: int, cargo_var: int) -> list[Piece]:
    """A cab at +x and a cargo box."""
    cab_l = min(2.4, length * 0.3)
    cab = _box((cab_l, width, height * 0.6), (length / 2 - cab_l / 2, 0, 0.5 + height * 0.3))
    glass = _box((0.1, width * 0.85, height * 0.22), (length / 2 + 0.02, 0, 0.5 + height * 0.45))
    cargo = _box((length - cab_l - 0.2, width, height - 0.5), (-cab_l / 2 - 0.1, 0, 0.5 + (height - 0.5) / 2))
    chassis = _box((length, width * 0.8, 0.4), (0, 0, 0.45))
    return [(cab, "paint", paint_var), (glass, "glass", 0), (cargo, "cargo", cargo_var),
            (chassis, "tyre", 0)]


def slab(x0, y0, x1, y1, z0, z1) -> trimesh.Trimesh:
    """Axis-aligned box from (x0, y0, z0) to (x1, y1, z1)."""
    return _box((x1 - x0, y1 - y0, z1 - z0), ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))


def quad(x0, y0, x1, y1, z) -> trimesh.Trimesh:
    """Upward-facing rectangle at height z (two triangles)."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return trimesh.Trimesh(v, np.array([[0, 1, 2], [0, 2, 3]]), process=False)


def place(pieces: list[Piece], x: float, y: float, heading: float, z: float = 0.0) -> list[Piece]:
    """Rotate pieces by ``heading`` (radians, counter-clockwise about z) and move to (x, y, z)."""
    T = trimesh.transformations.rotation_matrix(heading, (0, 0, 1))
    T[:3, 3] = (x, y, z)
    out = []
    for mesh, kind, var in pieces:
        m = mesh.copy()
        m.apply_transform(T)
        out.append((m, kind, var))
    return out
