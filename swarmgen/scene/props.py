"""Props every district scatters: vehicles (drawn, then built, parked or in lanes) and trees.

One sampler per prop, so the same draws make the same vehicle or tree in every district:
:func:`draw_vehicle` (and :func:`draw_car`) draw a vehicle's parameters from the
generator without building its mesh (:func:`build_vehicle` does), :func:`park_vehicle`
adds a random one standing, :func:`lane_traffic` fills a road graph's lanes, and
:func:`add_tree` plants a conifer or a deciduous tree.  Positions in world metres,
headings radians counter-clockwise from +x, heights above the ground (see
:class:`.builder.Builder`).
"""

from __future__ import annotations

import math

import numpy as np

from . import shapes
from .builder import Builder
from .lanes import RoadGraph
from .traffic import IDM_S0


def draw_car(rng: np.random.Generator) -> tuple:
    """Parameters of ``shapes.car``: length, width, height (metres), colour variant."""
    return rng.uniform(3.9, 5.0), rng.uniform(1.7, 2.0), rng.uniform(1.4, 1.8), int(rng.integers(9))


def draw_vehicle(truck_fraction: float, rng: np.random.Generator) -> tuple[str, tuple]:
    """(kind, parameters of ``shapes.truck`` / ``shapes.car``) of a random vehicle, a
    truck with probability ``truck_fraction``, without building the mesh
    (:func:`build_vehicle` does, for the vehicles that find room)."""
    if rng.uniform() < truck_fraction:
        return "truck", (rng.uniform(6.5, 9.5), rng.uniform(2.3, 2.6), rng.uniform(3.0, 3.8),
                         int(rng.integers(9)), int(rng.integers(4)))
    return "car", draw_car(rng)


def build_vehicle(kind: str, params: tuple) -> list:
    """The pieces (own frame: x forward, z up from 0) of a vehicle from :func:`draw_vehicle`."""
    return shapes.truck(*params) if kind == "truck" else shapes.car(*params)


def random_vehicle(truck_fraction: float, rng: np.random.Generator) -> tuple[list, str]:
    """A random car or truck in its own frame, and its kind."""
    kind, params = draw_vehicle(truck_fraction, rng)
    return build_vehicle(kind, params), kind


def park_vehicle(b: Builder, name: str, truck_fraction: float, rng: np.random.Generator, x, y, heading,
                 z) -> None:
    """A random standing vehicle (:func:`random_vehicle`) at (x, y, heading), ``z`` above the ground."""
    pieces, kind = random_vehicle(truck_fraction, rng)
    b.add_vehicle(name, pieces, kind, x, y, heading, z)


def lane_traffic(b: Builder, graph: RoadGraph, lanes, per_km: float, rng: np.random.Generator, mode: str,
                 z: float, truck_fraction: float, name: str = "traffic") -> None:
    """Vehicles in the lanes ``lanes`` (ids into ``graph.lanes``) of builder ``b``: a
    Poisson number per lane (``per_km`` per km of lane), each wholly on its lane and
    clear of the one ahead by the IDM jam gap, posed on the lane (position and heading
    exact at its arc length), ``z`` above the ground.  Every traffic mode makes the same
    draws, so the rest of the scene is the same; ``none`` adds nothing, ``parked`` adds
    them standing, ``moving`` marks them for the simulation (``sim`` = (lane, arc)).
    Vehicles are drawn by :func:`draw_vehicle` (``truck_fraction`` trucks)."""
    for lane in lanes:
        piece = graph.lanes[lane]
        n = rng.poisson(piece.length * per_km / 1000.0)
        arcs = np.sort(rng.uniform(0.0, piece.length, n))
        drawn = [draw_vehicle(truck_fraction, rng) for _ in range(n)]
        last_front = -math.inf
        for s, (kind, params) in zip(arcs, drawn):
            length = params[0] + 0.2  # the mesh's box is at most 0.07 m longer than the nominal length
            s = max(s, length / 2 + 0.5)
            if s - length / 2 < last_front + IDM_S0 or s + length / 2 > piece.length - 0.5:
                continue
            last_front = s + length / 2
            if mode == "none":
                continue
            (xy,), (hd,), _ = piece.pose(np.array([s]))
            b.add_vehicle(f"{name}_{lane}_{int(s)}", build_vehicle(kind, params), kind, xy[0], xy[1], hd, z,
                          (lane, float(s)) if mode == "moving" else None)


def add_tree(b: Builder, name: str, rng: np.random.Generator, x, y, z, scale: float = 1.0) -> None:
    """A tree at (x, y), ``z`` above the ground, bent onto the terrain: a conifer (30 %)
    or a deciduous tree, its size times ``scale``, turned at random."""
    if rng.uniform() < 0.3:
        pieces = shapes.conifer(rng.uniform(6, 14) * scale, rng.uniform(1.5, 3.0) * scale, rng,
                                int(rng.integers(3)))
    else:
        pieces = shapes.deciduous_tree(rng.uniform(5, 12) * scale, rng.uniform(2.0, 4.5) * scale, rng,
                                       int(rng.integers(5)))
    b.add_object(name, "vegetation", b.follow(shapes.place(pieces, x, y, rng.uniform(0, 2 * np.pi), z)))


__all__ = ["add_tree", "build_vehicle", "draw_car", "draw_vehicle", "lane_traffic", "park_vehicle",
           "random_vehicle"]
