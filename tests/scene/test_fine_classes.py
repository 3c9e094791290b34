"""The fine class table: table sanity, per-face fine ids on every part, the
default scene unchanged by them, and per-pixel fine ids whose coarse class is the class
of the part an independent ray cast (tools.raycast.TriangleCaster, face -> part ->
class) hits at the pixel centre."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig, rng_for
from swarmgen.config.scene import DEFAULT_CLASSES, FINE_CLASSES, fine_class_id
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.render.truth.faces import hit_faces
from swarmgen.render.truth.fine import FineLookup
from swarmgen.scene import build_scene
from swarmgen.tools.raycast import TriangleCaster
from tests.support import scene_digest

CAM = CameraConfig(width=96, height=80)

# sha256 (tests.support.scene_digest) of the default scene (seed 0, "scene" stream): names,
# ids, vertices, faces, uv, fine ids, textures (albedo and shadowed), bounds and the
# vehicles' states at 0 and 9.7 s; the fine ids added to the parts leave the rest unchanged
DIGESTS = {"default": "4dfe27fbe637b8c70785f91f3d36bf64c97f04fd01dc953cf87e9194dad3180e"}


@pytest.fixture(scope="module")
def scene():
    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)), traffic="moving")
    return build_scene(cfg, rng_for(2, "scene"))


def test_table():
    ids = [c.id for c in FINE_CLASSES]
    names = [c.name for c in FINE_CLASSES]
    assert len(FINE_CLASSES) >= 12
    assert len(set(ids)) == len(ids) and len(set(names)) == len(names)
    assert FINE_CLASSES[0].name == "none" and FINE_CLASSES[0].id == 0
    assert {c.coarse for c in FINE_CLASSES} == {c.name for c in DEFAULT_CLASSES}
    assert fine_class_id("roof") == 9
    with pytest.raises(KeyError):
        fine_class_id("sky")


def test_every_face_has_a_fine_id_of_its_parts_class(scene):
    assert scene.has_fine
    lut = scene.fine_to_coarse()
    names = {c.id: c.name for c in FINE_CLASSES}
    for p in scene.parts:
        assert p.fine.shape == (len(p.faces),) and p.fine.dtype == np.uint8
        assert np.all(lut[p.fine] == p.class_id), p.name
    used = {names[i] for i in np.unique(scene.face_fine())}
    # what the geometry tells apart in this scene: all but "none" (parking and flat
    # roofs need a commercial block, which this small map lacks)
    assert used >= set(names.values()) - {"none", "parking", "flat_roof"}, sorted(set(names.values()) - used)
    # the generator's kinds land where they belong
    house = next(p for p in scene.parts if p.name.endswith("_house"))
    tri = house.vertices[house.faces]
    top = tri[:, :, 2].min(1) >= tri[:, :, 2].min() + 1.0  # faces off the ground: wall tops or roof
    assert set(np.unique(house.fine[~top])) == {fine_class_id("wall")}
    assert fine_class_id("roof") in house.fine[top]
    slab = next(p for p in scene.parts if p.name.endswith("_sidewalk"))
    n = np.cross(*(slab.vertices[slab.faces][:, 1:] - slab.vertices[slab.faces][:, :1]).transpose(1, 0, 2))
    up = n[:, 2] > 0.5 * np.linalg.norm(n, axis=1)
    assert np.all(slab.fine[up] == fine_class_id("sidewalk")) and np.all(slab.fine[~up] == fine_class_id("kerb"))
    kinds = scene.traffic.kind
    for v, part in enumerate(scene.traffic.part_index):
        want = fine_class_id(("car", "truck")[kinds[v]])
        assert np.all(scene.parts[part].fine == want)
    table = scene.fine_table()
    assert [t["coarse"] for t in table] == [scene.classes[[c.name for c in scene.classes].index(c.coarse)].id
                                           for c in FINE_CLASSES]


def test_default_scene_unchanged():
    s = build_scene(SceneConfig(), rng_for(0, "scene"))
    assert scene_digest(s) == DIGESTS["default"]


@pytest.fixture(scope="module", params=["neighborhood", "downtown", "rural"])
def district(request, scene):
    """The module's neighbourhood, and small maps of the other districts (their parts
    carry fine ids through the same builder)."""
    if request.param == "neighborhood":
        return scene
    from swarmgen.config.scene import DowntownConfig, RuralConfig

    sub = {"downtown": {"downtown": DowntownConfig(size=(200.0, 200.0))},
           "rural": {"rural": RuralConfig(size=(250.0, 250.0))}}[request.param]
    cfg = SceneConfig(generator=request.param, traffic="moving", **sub)
    return build_scene(cfg, rng_for(2, "scene"))


def test_pixel_fine_ids_against_a_ray_cast(district):
    """Fine ids from the rendered-like inputs (ray-cast depth and instance, as the
    renderer gives them) through FineLookup's region tests (and, for comparison, through
    hit_faces); the reference is the ray cast's own face: its part's class (coarse) and
    its fine id."""
    scene = district
    times = (0.0, 6.0)
    lookup = FineLookup(scene)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    tr = scene.traffic
    checked = coarse_ok = fine_ok = mixed = face_ok = pixels = 0
    for t in times:
        verts = scene.part_vertices(t)
        counts = np.array([len(p.faces) for p in scene.parts])
        tri = np.concatenate([v[p.faces] for v, p in zip(verts, scene.parts)])
        caster = TriangleCaster(tri, np.cumsum(counts) - counts, counts, np.array([v.min(0) for v in verts]) - 1e-3,
                                np.array([v.max(0) for v in verts]) + 1e-3)
        part_of_face = np.repeat(np.arange(len(scene.parts)), counts)
        face_class = np.repeat([p.class_id for p in scene.parts], counts)
        # oblique views onto houses, trees and a moving vehicle
        pos = tr.states([t])["position"][0][tr.moving][0]
        poses = [world_from_camera([pos[0] - 12, pos[1] - 12, 14.0], camera_rotation(45.0, -40.0, 0.0)),
                 world_from_camera([20.0, -30.0, 35.0], camera_rotation(10.0, -55.0, 0.0)),
                 world_from_camera([-40.0, 25.0, 25.0], camera_rotation(200.0, -35.0, 0.0))]
        T = np.stack(poses)
        depth = np.zeros((len(T), CAM.height, CAM.width), np.float32)
        inst = np.zeros((len(T), CAM.height, CAM.width), np.uint16)
        faces = []
        for n, Tn in enumerate(T):
            o, d, per_metre = pixel_rays(K, Tn, rows.ravel(), cols.ravel())
            dist, face = caster.cast(o, d)
            hit = np.isfinite(dist)
            depth[n].ravel()[hit] = (dist * per_metre)[hit]
            inst[n].ravel()[hit] = np.array([p.instance_id for p in scene.parts])[part_of_face[face[hit]]]
            faces.append(face)
        fine, rest = lookup.classify(inst, depth, T, K)  # region tests (the render job's path)
        assert not rest.any()  # every two-class part of the neighbourhood has one
        face_px, _ = hit_faces(scene, t, depth, inst, T, K)
        by_face = lookup.fine(inst, face_px)  # through the face hit instead
        face_ok += int((by_face == fine).sum())
        pixels += fine.size
        for n in range(len(T)):
            face = faces[n]
            hit = face >= 0
            got = fine[n].ravel()[hit]
            want_cls = face_class[face[hit]]
            want_fine = scene.face_fine()[face[hit]]
            coarse_ok += int((scene.fine_to_coarse()[got] == want_cls).sum())
            fine_ok += int((got == want_fine).sum())
            checked += int(hit.sum())
            mixed += int(lookup.needs_faces(inst[n]).sum())
            assert np.all(fine[n].ravel()[~hit] == 0)
    assert checked > 10000 and mixed > 500, (checked, mixed)
    assert coarse_ok == checked  # the coarse class never disagrees
    print(f"{len(scene.parts)} parts, {mixed} pixels of two-class parts; fine ids equal the ray cast's on {fine_ok} of {checked} pixels; the face-hit path agrees on "
          f"{face_ok} of {pixels}")
    assert fine_ok >= 0.999 * checked
    assert face_ok >= 0.999 * pixels
