"""The suburb: the blocks, houses and lots the ``neighborhood`` generator fills its
street grid with, which the ``mixed`` district and the organic street layout
(:mod:`.streets`) build with too.

A block between the streets (:func:`suburb_block`) is a raised slab whose rim is the
sidewalk (kerb height), filled with either residential lots (lawn, house with gable or
hip roof, driveway, parked car, garden trees, hedges), a park (lawn and tree clusters)
or a commercial lot (large flat-roofed buildings over a parking area with parked cars),
and lined with street trees; blocks on the map edge are outskirts (bare ground, copses,
meadows).

Building variety (``NeighborhoodConfig.roof_styles``, ``garage_probability``,
``porch_probability``, ``varied_materials``, docs/terrain.md) draws from the builder's
variety generator only (:func:`house_extras`, :func:`garage_pieces`, :func:`vary`), so
the layout is that of the paper's buildings for the same seed.
"""

from __future__ import annotations

import numpy as np

from . import shapes
from .builder import Builder
from .props import add_tree, park_vehicle
from .textures import VARIED

# ground paint (RGB)
ASPHALT, LANE, SIDEWALK = (72, 72, 76), (235, 225, 180), (178, 176, 170)
DRIVEWAY, PARKING, BARE = (160, 156, 148), (84, 84, 88), (128, 118, 92)
GRASS = [(86, 128, 58), (98, 140, 62), (78, 118, 52), (106, 136, 70)]

Z_ROAD = 0.03  # height of the carriageways above the ground
LAWN_DZ, DRIVE_DZ = 0.02, 0.04  # heights above the block slab (kerb)


def suburb_block(b: Builder, name, nb, rng, x0, y0, x1, y1, edge: bool) -> None:
    """One block of the suburb between the streets, (x0, y0)-(x1, y1) metres: outskirts
    (trees and meadows) at the map edge or when too small for a sidewalk ring, else a
    raised slab with a sidewalk rim holding a park, a commercial lot or two rows of
    residential lots, and street trees (the mixed district builds its suburb with it)."""
    sw, kerb = nb.sidewalk_width, nb.kerb_height
    if edge or x1 - x0 <= 2 * sw + 1 or y1 - y0 <= 2 * sw + 1:
        _edge_zone(b, name, nb, rng, x0, y0, x1, y1)
        return
    b.ground.fill_rect(x0, y0, x1, y1, SIDEWALK, rng, noise=0.06)
    b.add_ground(f"{name}_sidewalk", "road", b.slab(x0, y0, x1, y1, 0.0, kerb, sw + 0.3), "sidewalk", side="kerb")
    ix0, iy0, ix1, iy1 = x0 + sw, y0 + sw, x1 - sw, y1 - sw
    u = rng.uniform()
    if u < nb.park_fraction:
        _park(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    elif u < nb.park_fraction + nb.large_building_fraction:
        _commercial(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    else:
        _residential(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    _street_trees(b, name, nb, rng, x0, y0, x1, y1, kerb)



def _lawn(b: Builder, name, rng, x0, y0, x1, y1, z) -> None:
    b.ground.fill_rect(x0, y0, x1, y1, GRASS[int(rng.integers(len(GRASS)))], rng, noise=0.18)
    b.add_ground(name, "vegetation", b.quad(x0, y0, x1, y1, z), "lawn")


def _edge_zone(b: Builder, name, nb, rng, x0, y0, x1, y1) -> None:
    """Outskirts between the road grid and the map edge: bare ground and copses."""
    if x1 <= x0 or y1 <= y0:  # a small map may leave no room beyond the last road
        return
    area = (x1 - x0) * (y1 - y0)
    for k in range(rng.poisson(area / 600.0)):
        add_tree(b, f"{name}_tree_{k}", rng, rng.uniform(x0, x1), rng.uniform(y0, y1), 0.0)
    for k in range(rng.poisson(area / 4000.0)):
        cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
        w, h = rng.uniform(10, 30, 2)
        _lawn(b, f"{name}_meadow_{k}", rng, max(x0, cx - w), max(y0, cy - h), min(x1, cx + w),
              min(y1, cy + h), 0.01 + 0.002 * k)


def _street_trees(b: Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    inset = nb.sidewalk_width / 2
    ring = [((x0, y0 + inset), (x1, y0 + inset)), ((x0, y1 - inset), (x1, y1 - inset)),
            ((x0 + inset, y0), (x0 + inset, y1)), ((x1 - inset, y0), (x1 - inset, y1))]
    k = 0
    for (ax, ay), (bx, by) in ring:
        length = np.hypot(bx - ax, by - ay)
        for s in np.arange(nb.street_tree_spacing / 2, length - 3, nb.street_tree_spacing):
            if rng.uniform() < 0.55:
                f = s / length
                add_tree(b, f"{name}_street_tree_{k}", rng, ax + f * (bx - ax), ay + f * (by - ay), kerb, 0.8)
                k += 1


def _park(b: Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    _lawn(b, f"{name}_lawn", rng, x0, y0, x1, y1, kerb + LAWN_DZ)
    area = (x1 - x0) * (y1 - y0)
    centres = rng.uniform((x0, y0), (x1, y1), (max(1, int(area / 1500)), 2))
    for k in range(int(area / 90)):
        c = centres[rng.integers(len(centres))]
        x, y = np.clip(c + rng.normal(0, 10, 2), (x0 + 1, y0 + 1), (x1 - 1, y1 - 1))
        add_tree(b, f"{name}_tree_{k}", rng, x, y, kerb, 1.2)


def _commercial(b: Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    b.ground.fill_rect(x0, y0, x1, y1, PARKING, rng, noise=0.1)
    b.add_ground(f"{name}_parking", "background", b.quad(x0, y0, x1, y1, kerb + LAWN_DZ), "parking")
    w, h = x1 - x0, y1 - y0
    n = 1 if min(w, h) < 50 else 2
    along_x = w >= h
    for k in range(n):  # buildings side by side along the long axis, parking in front
        if along_x:
            cx0, cx1 = x0 + k * w / n + 3, x0 + (k + 1) * w / n - 3
            cy0, cy1 = y0 + h * 0.35, y1 - 3
        else:
            cx0, cx1 = x0 + w * 0.35, x1 - 3
            cy0, cy1 = y0 + k * h / n + 3, y0 + (k + 1) * h / n - 3
        L, D = (cx1 - cx0) * rng.uniform(0.7, 0.95), (cy1 - cy0) * rng.uniform(0.7, 0.95)
        pieces = shapes.large_building(L, D, rng.uniform(8, 22), int(rng.integers(10)), int(rng.integers(2)), rng)
        if b.variety is not None and nb.varied_materials:
            pieces = vary(pieces, b.variety)
        b.add_object(f"{name}_building_{k}", "building",
                     b.pad(pieces, (cx0 + cx1) / 2, (cy0 + cy1) / 2, 0.0, kerb))
    # parking stalls in the front strip, cars in some of them
    if along_x:
        stalls = [(x, y0 + 4.0, np.pi / 2) for x in np.arange(x0 + 4, x1 - 4, 3.0)]
    else:
        stalls = [(x0 + 4.0, y, 0.0) for y in np.arange(y0 + 4, y1 - 4, 3.0)]
    for k, (x, y, hd) in enumerate(stalls):
        if along_x:
            b.ground.fill_rect(x - 1.55, y - 2.7, x - 1.45, y + 2.7, LANE)
        else:
            b.ground.fill_rect(x - 2.7, y - 1.55, x + 2.7, y - 1.45, LANE)
        if rng.uniform() < 0.6:
            park_vehicle(b, f"{name}_parked_{k}", nb.truck_fraction, rng, x, y, hd + rng.normal(0, 0.03),
                         kerb + LAWN_DZ)


def _residential(b: Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    """Two rows of lots along the block's long axis, each facing its street."""
    w, h = x1 - x0, y1 - y0
    along_x = w >= h
    length, depth = (w, h / 2) if along_x else (h, w / 2)
    # rows: (origin, a_dir, b_dir) with b pointing from the street into the lot
    if along_x:
        rows = [((x0, y0), (1, 0), (0, 1)), ((x0, y1), (1, 0), (0, -1))]
    else:
        rows = [((x0, y0), (0, 1), (1, 0)), ((x1, y0), (0, 1), (-1, 0))]
    lot = 0
    for origin, adir, bdir in rows:
        o, ad, bd = np.array(origin), np.array(adir, float), np.array(bdir, float)

        def world(a, bb, o=o, ad=ad, bd=bd):  # this block's frame
            return o + a * ad + bb * bd

        edges = [0.0]
        while edges[-1] < length:
            edges.append(edges[-1] + rng.uniform(*nb.lot_width))
        edges[-1] = length
        if len(edges) > 2 and edges[-1] - edges[-2] < nb.lot_width[0] * 0.6:
            edges.pop(-2)
        heading = np.arctan2(ad[1], ad[0])
        for a0, a1 in zip(edges[:-1], edges[1:]):
            lname = f"{name}_lot_{lot}"
            lot += 1
            p, q = world(a0, 0), world(a1, depth)
            _lawn(b, f"{lname}_lawn", rng, min(p[0], q[0]), min(p[1], q[1]), max(p[0], q[0]),
                  max(p[1], q[1]), kerb + LAWN_DZ)
            width = a1 - a0
            setback = rng.uniform(4.0, 7.0)
            hl = min(rng.uniform(*nb.house_footprint), width - 5.0)
            hd = min(rng.uniform(*nb.house_footprint), depth - setback - 2.0)
            if hl < 4 or hd < 4:
                continue
            ha = a0 + 1.0 + rng.uniform(0, max(0.0, width - hl - 5.0))  # house start along a
            hc = world(ha + hl / 2, setback + hd / 2)
            wall_h = rng.uniform(*nb.house_height)
            roof = "gable" if rng.uniform() < 0.6 else "hip"
            if tuple(nb.roof_styles) != ("gable", "hip"):
                roof = nb.roof_styles[int(b.variety.integers(len(nb.roof_styles)))]
            pieces = shapes.house(hl, hd, wall_h, rng.uniform(1.5, 3.5), roof,
                                  int(rng.integers(10)), int(rng.integers(6)))
            if b.variety is not None:
                # +1 when the street is on the house frame's +y side, -1 on its -y side
                front = -float(np.dot((-ad[1], ad[0]), bd))
                pieces = house_extras(b, nb, pieces, hl, hd, setback, front)
            b.add_object(f"{lname}_house", "building", b.pad(pieces, hc[0], hc[1], heading, kerb))
            # driveway beside the house towards the street
            da = ha + hl + 0.5
            if da + 3.2 <= a1 - 0.3:
                dlen = setback + hd * 0.6
                p, q = world(da, 0), world(da + 3.0, dlen)
                rx0, ry0, rx1, ry1 = min(p[0], q[0]), min(p[1], q[1]), max(p[0], q[0]), max(p[1], q[1])
                b.ground.fill_rect(rx0, ry0, rx1, ry1, DRIVEWAY, rng, noise=0.08)
                b.add_ground(f"{lname}_driveway", "background", b.quad(rx0, ry0, rx1, ry1, kerb + DRIVE_DZ),
                             "driveway")
                _garage(b, nb, f"{lname}_garage", world, heading, da, setback, hd, kerb)
                if rng.uniform() < nb.parked_car_probability:
                    c = world(da + 1.5, 3.2)
                    hd_car = np.arctan2(bd[1], bd[0]) + (np.pi if rng.uniform() < 0.5 else 0)
                    park_vehicle(b, f"{lname}_car", nb.truck_fraction, rng, c[0], c[1], hd_car, kerb + DRIVE_DZ)
            else:
                da = -100.0
            # garden trees, kept off the house and the driveway
            n_trees = int(rng.integers(nb.trees_per_lot[0], nb.trees_per_lot[1] + 1))
            for k in range(n_trees):
                for _ in range(10):
                    ta, tb = rng.uniform(a0 + 1.5, a1 - 1.5), rng.uniform(1.5, depth - 1.5)
                    in_house = ha - 2 < ta < ha + hl + 2 and setback - 2 < tb < setback + hd + 2
                    in_drive = da - 1.5 < ta < da + 4.5
                    if not (in_house or in_drive):
                        t = world(ta, tb)
                        add_tree(b, f"{lname}_tree_{k}", rng, t[0], t[1], kerb + LAWN_DZ)
                        break
            if rng.uniform() < nb.hedge_probability:  # hedge along the lot's side boundary
                hlen = depth * rng.uniform(0.4, 0.8)
                c = world(a1 - 0.5, depth - hlen / 2 - 0.5)
                hedge = shapes.shrub_row(hlen, 0.9, rng.uniform(1.0, 1.8), int(rng.integers(2)))
                b.add_object(f"{lname}_hedge", "vegetation",
                             b.follow(shapes.place(hedge, c[0], c[1], np.arctan2(bd[1], bd[0]), kerb + LAWN_DZ)))


# --------------------------------------------------------------------------- variety
def vary(pieces, vr: np.random.Generator):
    """Pieces with their wall, roof and flat-roof swatches swapped for varied ones
    (textures.VARIED): one draw per material kind for the whole building."""
    pick = {}
    out = []
    for mesh, kind, var in pieces:
        vk = kind + "_v"
        if vk in VARIED:
            if kind not in pick:
                pick[kind] = int(vr.integers(VARIED[vk][1]))
            out.append((mesh, vk, pick[kind] + (var if kind == "flatroof" else 0)))
        else:
            out.append((mesh, kind, var))
    return out


def house_extras(b: Builder, nb, pieces, hl, hd, setback, front):
    """A house's porch (on its street side, the house frame's ``front`` * y) and varied
    materials, drawn from the variety generator (the layout's draws are untouched)."""
    vr = b.variety
    if nb.porch_probability > 0 and vr.uniform() < nb.porch_probability:
        pl = min(hl * vr.uniform(0.35, 0.6), 6.0)
        pd = min(vr.uniform(1.6, 2.4), setback - 1.0)
        px = vr.uniform(-hl / 2 + pl / 2, hl / 2 - pl / 2)
        pieces = list(pieces) + shapes.porch(pl, pd, vr.uniform(2.4, 2.9), px, front * hd / 2, front,
                                             pieces[0][2], pieces[1][2])
    if nb.varied_materials:
        pieces = vary(pieces, vr)
    return pieces


def garage_pieces(b: Builder, nb, setback, hd):
    """The pieces of a detached garage behind a house ``setback`` m from the street with
    depth ``hd`` m, its start ``b0`` and depth (metres into the lot), or None when the lot
    gets none or has no room; draws from ``b.variety`` (every street network the same)."""
    if b.variety is None or nb.garage_probability == 0 or b.variety.uniform() >= nb.garage_probability:
        return None
    vr = b.variety
    b0 = max(setback + 0.5, 6.2)
    depth = min(vr.uniform(5.5, 6.5), setback + hd - b0)
    if depth < 4.5:
        return None
    pieces = shapes.garage(3.4, depth, vr.uniform(2.4, 2.9), int(vr.integers(10)))
    if nb.varied_materials:
        pieces = vary(pieces, vr)
    return pieces, b0, depth


def _garage(b: Builder, nb, name, world, heading, da, setback, hd, kerb) -> None:
    """A detached garage at the house end of the driveway (lot frame a along the street,
    b into the lot; the driveway is a in [da, da + 3]), clear of the parked car."""
    drawn = garage_pieces(b, nb, setback, hd)
    if drawn is None:
        return
    pieces, b0, depth = drawn
    c = world(da + 1.5, b0 + depth / 2)
    b.add_object(name, "building", b.pad(pieces, c[0], c[1], heading, kerb))



__all__ = ["ASPHALT", "BARE", "DRIVEWAY", "DRIVE_DZ", "GRASS", "LANE", "LAWN_DZ", "PARKING", "SIDEWALK", "Z_ROAD",
           "garage_pieces", "house_extras", "suburb_block", "vary"]
