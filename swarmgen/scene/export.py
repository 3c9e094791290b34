"""Scene export to glTF (binary .glb), viewable in any 3D viewer."""

from __future__ import annotations

import numpy as np

from .model import Scene


def to_trimesh_scene(scene: Scene, shadows: str = "baked"):
    """A ``trimesh.Scene`` with one textured node per (class, texture).

    Parts are merged per class and texture so the file stays small (one copy of each
    texture); each node's name is the class name and its ``metadata`` holds the class
    id and the instance ids it contains.
    """
    # the render and tools extras, loaded when a scene is exported (the scene package imports without them)
    import trimesh
    from PIL import Image

    names = {c.id: c.name for c in scene.classes}
    out = trimesh.Scene()
    groups: dict[tuple[int, str], list] = {}
    for p in scene.parts:
        groups.setdefault((p.class_id, p.texture), []).append(p)
    materials = {name: trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(scene.texture(name, shadows)), metallicFactor=0.0,
        roughnessFactor=1.0) for name in scene.textures}
    for (cid, tex), parts in sorted(groups.items()):
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
        v = np.concatenate([p.vertices for p in parts])
        f = np.concatenate([p.faces + o for p, o in zip(parts, offsets)])
        uv = np.concatenate([p.uv for p in parts])
        mesh = trimesh.Trimesh(v, f, process=False,
                               visual=trimesh.visual.TextureVisuals(uv=uv, material=materials[tex]))
        mesh.metadata.update(class_id=int(cid), instance_ids=[int(p.instance_id) for p in parts])
        out.add_geometry(mesh, node_name=f"{names[cid]}_{tex}", geom_name=f"{names[cid]}_{tex}")
    return out


def gltf_bytes(scene: Scene, shadows: str = "baked") -> bytes:
    """``scene`` as binary glTF (.glb) bytes; the caller decides where they go."""
    return to_trimesh_scene(scene, shadows).export(file_type="glb")
