"""The scene record: textured triangle meshes with class and instance ids.

The scene knows nothing about renderers.  Every object instance is one :class:`Part`
(a triangle mesh with per-vertex texture coordinates into one of the scene's
textures); backends compile parts into their own representation.

Conventions (also in docs/format.md): world frame x east, y north, z up, metres,
ground at z = 0.  Faces are wound counter-clockwise seen from outside.  Vertices are
not shared between faces (flat shading, per-face texture placement).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import ClassSpec, ConditionSpec, SwarmgenError
from ..config.scene import FINE_CLASSES
from .traffic import Traffic


@dataclass(frozen=True)
class Part:
    """One object instance.

    vertices : (V, 3) float64, metres, world
    faces    : (T, 3) int32 indices into vertices
    uv       : (V, 2) float32 texture coordinates in [0, 1] (origin bottom-left, glTF-style v up)
    texture  : key into :attr:`Scene.textures`
    class_id : semantic class id (see :attr:`Scene.classes`)
    instance_id : unique per part, 1..65535 (0 is reserved for "no object", e.g. sky)
    fine     : (T,) uint8 fine class id of every face (``config.scene.FINE_CLASSES``),
               or None when the generator does not tell the faces apart; every fine
               id of a part maps (``coarse``) onto the part's ``class_id``
    """

    name: str
    class_id: int
    instance_id: int
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    texture: str
    fine: np.ndarray | None = None


@dataclass(frozen=True)
class Scene:
    """A static scene: parts, textures (H, W, 3) uint8, class table and condition.

    condition     : the light and air it is rendered under (sun, sky, atmosphere);
                    ``lighting.relight`` gives the same scene under another one.
    sun_direction : (3,) float64 unit vector from the scene towards the condition's sun, world.
    bounds        : (2, 3) float64 min / max corner of the map's geometry, metres.
    shadowed_textures : textures with baked ground shadows (same keys as textures).
    bake          : what re-baking the shadows under another condition needs (or None).
    traffic       : the vehicles (poses, sizes, and the simulation of the moving ones);
                    None when the scene has no vehicle.  A moving vehicle's part holds
                    its vertices at t = 0; ``traffic.deltas(times)`` moves it.
    """

    parts: tuple[Part, ...]
    textures: dict[str, np.ndarray]
    classes: tuple[ClassSpec, ...]
    condition: ConditionSpec
    sun_direction: np.ndarray
    bounds: np.ndarray
    shadowed_textures: dict[str, np.ndarray] = field(default_factory=dict)
    bake: "object | None" = None  # lighting.GroundBake
    traffic: Traffic | None = None

    @property
    def moving_parts(self) -> np.ndarray:
        """(M,) indices of the parts that move (empty when traffic is parked or none)."""
        if self.traffic is None:
            return np.zeros(0, np.int64)
        return self.traffic.moving_parts

    def part_vertices(self, time: float | None = None) -> list[np.ndarray]:
        """Every part's (V, 3) vertices posed at ``time`` seconds (None: as stored, t = 0)."""
        verts = [p.vertices for p in self.parts]
        moving = self.moving_parts
        if time is None or len(moving) == 0:
            return verts
        delta = self.traffic.deltas([time])[0]
        for i, D in zip(moving, delta):
            verts[i] = verts[i] @ D[:3, :3].T + D[:3, 3]
        return verts

    def texture(self, name: str, shadows: str = "baked") -> np.ndarray:
        """Texture ``name`` with baked sun shadows when ``shadows == "baked"``."""
        if shadows == "baked" and name in self.shadowed_textures:
            return self.shadowed_textures[name]
        return self.textures[name]

    @property
    def n_triangles(self) -> int:
        return int(sum(len(p.faces) for p in self.parts))

    def instance_table(self) -> np.ndarray:
        """(max_instance + 1,) uint8: class id of every instance id (0 -> background)."""
        table = np.zeros(max(p.instance_id for p in self.parts) + 1, np.uint8)
        for p in self.parts:
            table[p.instance_id] = p.class_id
        return table

    def class_table(self) -> list[dict]:
        return [{"id": c.id, "name": c.name, "color": list(c.color)} for c in self.classes]

    @property
    def has_fine(self) -> bool:
        """Whether every part carries per-face fine class ids (``Part.fine``)."""
        return all(p.fine is not None for p in self.parts)

    def fine_table(self) -> list[dict]:
        """The fine class table (``config.scene.FINE_CLASSES``) as JSON-able records
        ``{"id", "name", "color", "coarse"}``, ``coarse`` = the id of its class in
        :attr:`classes` (the paper's five, whatever ids this scene gives them)."""
        ids = {c.name: c.id for c in self.classes}
        return [{"id": c.id, "name": c.name, "color": list(c.color), "coarse": ids[c.coarse]}
                for c in FINE_CLASSES]

    def fine_to_coarse(self) -> np.ndarray:
        """(256,) uint8 lookup: coarse class id of every fine id (ids not in the table
        map to the background class)."""
        background = next(c.id for c in self.classes if c.name == "background")
        lut = np.full(256, background, np.uint8)
        for c in self.fine_table():
            lut[c["id"]] = c["coarse"]
        return lut

    def face_offsets(self) -> np.ndarray:
        """(P + 1,) int64: part p's faces are ``face_offsets[p]:face_offsets[p + 1]`` of
        the scene's concatenated faces (the order of :meth:`merged`)."""
        return np.concatenate([[0], np.cumsum([len(p.faces) for p in self.parts])]).astype(np.int64)

    def face_fine(self) -> np.ndarray:
        """(T_total,) uint8 fine id of every face of the scene, parts concatenated in
        order (:meth:`face_offsets`); raises SwarmgenError when a part has none."""
        missing = [p.name for p in self.parts if p.fine is None]
        if missing:
            raise SwarmgenError(f"scene part {missing[0]!r} has no fine class ids (its generator does not label "
                                "faces); render this scene without segmentation_fine and bev")
        return np.concatenate([p.fine for p in self.parts]).astype(np.uint8)

    def merged(self, time: float | None = None):
        """All parts as one trimesh mesh with per-face ``class_id`` / ``instance_id``
        in ``face_attributes`` (for ray casting and export), moving vehicles posed at
        ``time`` seconds (None: as stored, their t = 0 pose)."""
        import trimesh  # the render extra: swarmgen[data] reads shards through this module without it

        offsets = np.cumsum([0] + [len(p.vertices) for p in self.parts])
        vertices = np.concatenate(self.part_vertices(time))
        faces = np.concatenate([p.faces + o for p, o in zip(self.parts, offsets)])
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        mesh.face_attributes["class_id"] = np.concatenate(
            [np.full(len(p.faces), p.class_id, np.uint8) for p in self.parts])
        mesh.face_attributes["instance_id"] = np.concatenate(
            [np.full(len(p.faces), p.instance_id, np.uint16) for p in self.parts])
        return mesh
