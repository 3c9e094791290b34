"""Both render backends against an independent ray cast of the exported scene, and each other.

    .venv/bin/python bench/render_accuracy.py [--size 96] [--poses 10] [--json PATH]

The default scene (seed 0) is exported to binary glTF (``swarmgen.scene.export.
gltf_bytes``, what ``swarmgen scene export`` writes) and loaded back with trimesh;
every pixel centre of ``--poses`` views from the default 16-drone flight (spread
over frames and drones) plus one level view with sky is ray cast on those triangles
(float64 Moller-Trumbore, nearest hit, two-sided; XY tiles of the triangles prune
the candidates).  Rays come from ``swarmgen.flight.camera.pixel_rays`` (OpenCV pixel
centres, planar depth).  The same poses are rendered with the MuJoCo and the
pyrender backend at the product's defaults (baked shadows, msaa 0), both live in one
process.  Printed, per backend:

* depth agreement: share of *interior* ray-cast pixels (hit, and no depth edge or
  crease in the 3x3 neighbourhood) where |depth - ray depth| <= 1 cm + 0.1 % of the
  depth (24-bit depth buffer: one step is 0.3 mm at 50 m), and the median |error|;
* hit agreement: share of all pixels where "depth > 0" equals "the ray hit";
* class agreement: share of ray-hit pixels whose class id is the hit face's class
  (the exported nodes carry the class id);
* and the two backends against each other: depth within the same tolerance where
  both hit, class ids on all pixels.
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchlib import Report, add_common_args  # noqa: E402

from swarmgen.tools.raycast import TriangleCaster, interior_mask  # noqa: E402

BACKENDS = ("mujoco", "pyrender")
ABS_TOL, REL_TOL = 0.01, 1e-3  # metres, fraction of depth


class GlbRayCaster(TriangleCaster):
    """Nearest hit of rays on the triangles of a glTF scene loaded by trimesh (float64)."""

    def __init__(self, glb: bytes, cell: float = 8.0, chunk: int = 256):
        import trimesh

        tm = trimesh.load(io.BytesIO(glb), file_type="glb", force="scene")
        tris, cls = [], []
        for node in tm.graph.nodes_geometry:
            T, name = tm.graph[node]
            mesh = tm.geometry[name]
            v = np.asarray(mesh.vertices, np.float64) @ T[:3, :3].T + T[:3, 3]
            tris.append(v[np.asarray(mesh.faces)])
            cls.append(np.full(len(mesh.faces), int(mesh.metadata["class_id"]), np.int64))
        tri, cls = np.concatenate(tris), np.concatenate(cls)
        # bucket triangles into XY tiles by centroid; a tile's box spans its triangles
        cxy = np.floor(tri.mean(1)[:, :2] / cell).astype(np.int64)
        key = (cxy[:, 0] - cxy[:, 0].min()) * (cxy[:, 1].max() - cxy[:, 1].min() + 1) + cxy[:, 1] - cxy[:, 1].min()
        order = np.argsort(key, kind="stable")
        tri, cls, key = tri[order], cls[order], key[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        super().__init__(tri, starts, np.diff(np.r_[starts, len(key)]), np.minimum.reduceat(tri.min(1), starts) - 1e-3,
                         np.maximum.reduceat(tri.max(1), starts) + 1e-3, chunk)
        self.class_id = cls
        self.n_triangles = len(tri)


def ray_cast_truth(caster: GlbRayCaster, camera, poses) -> dict:
    """(N, H, W) arrays: ``depth`` (planar metres, 0 = miss / beyond far), ``hit``,
    ``class_id``, ``interior`` (hit and 1/depth affine over the 3x3 neighbourhood)."""
    from swarmgen.flight import intrinsics, pixel_rays

    K = intrinsics(camera.width, camera.height, camera.fov)
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    H, W = rows.shape
    out = {k: [] for k in ("depth", "hit", "class_id", "interior")}
    for T in poses:
        o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
        dist, face = caster.cast(o, d)
        depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(H, W)
        hit = (depth > 0) & (depth < camera.far * 0.999)
        depth = np.where(hit, depth, 0.0)
        f = np.where(hit.ravel(), face, 0)
        out["depth"].append(depth)
        out["hit"].append(hit)
        out["class_id"].append(np.where(hit.ravel(), caster.class_id[f], 0).reshape(H, W))
        out["interior"].append(interior_mask(depth, hit))
    return {k: np.stack(v) for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=128, help="image width = height, pixels")
    ap.add_argument("--poses", type=int, default=10, help="flight poses (plus one level view with sky)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.size = min(args.size, 96)
    rep = Report("render_accuracy", argv)

    from swarmgen.config import CameraConfig, DatasetConfig, rng_for
    from swarmgen.flight import camera_rotation, plan_flight, world_from_camera
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene
    from swarmgen.scene.export import gltf_bytes

    cfg = DatasetConfig()
    c0 = cfg.trajectory.camera
    camera = CameraConfig(width=args.size, height=args.size, fov=c0.fov, near=c0.near, far=c0.far)
    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    F, N = plan.world_from_camera.shape[:2]
    picks = [plan.world_from_camera[(k * F) // args.poses, (5 * k + 3) % N] for k in range(args.poses)]
    level = world_from_camera([0.0, 0.0, 30.0], camera_rotation(0.0, -10.0, 0.0))
    poses = np.stack(picks + [level])

    t = time.perf_counter()
    caster = GlbRayCaster(gltf_bytes(scene, cfg.render.shadows))
    truth = ray_cast_truth(caster, camera, poses)
    t_cast = time.perf_counter() - t

    views = {}
    renderers = {}
    try:
        for name in BACKENDS:
            renderers[name] = make_renderer(name, scene, camera, cfg.render.shadows, cfg.render.gl, cfg.render.msaa)
        for name, r in renderers.items():
            views[name] = [r.render(T) for T in poses]
    finally:
        for name in ("pyrender", "mujoco"):  # pyrender first: MuJoCo's close frees in the current context
            if name in renderers:
                renderers[name].close()

    hit, interior = truth["hit"], truth["interior"]
    rep.print(f"default scene: {len(scene.parts)} parts, {scene.n_triangles} triangles; exported glTF: "
              f"{caster.n_triangles} triangles in {len(caster.first)} tiles; {len(poses)} views "
              f"({args.poses} flight poses + 1 level view) at {args.size}x{args.size}; "
              f"shadows={cfg.render.shadows}, msaa={cfg.render.msaa}; ray cast in {t_cast:.0f} s")
    rep.print(f"ray-cast pixels: {hit.size}, hit {hit.sum()}, interior {interior.sum()}, "
              f"classes seen {len(np.unique(truth['class_id'][hit]))}")
    if interior.sum() < 0.3 * hit.size or (~hit).sum() < 100:
        raise SystemExit("too few interior or sky pixels for a meaningful comparison")
    tol = ABS_TOL + REL_TOL * truth["depth"]
    rows = []
    stacks = {}
    for name in BACKENDS:
        depth = np.stack([v.depth for v in views[name]]).astype(np.float64)
        seg = np.stack([v.segmentation for v in views[name]]).astype(np.int64)
        stacks[name] = depth, seg
        err = np.abs(depth - truth["depth"])
        rows.append([
            name,
            rep.figure(f"{name}.depth_within_tol_pct", 100 * float(np.mean(err[interior] <= tol[interior])),
                       ".3f"),
            rep.figure(f"{name}.depth_outside_px", int(np.sum(err[interior] > tol[interior])), ","),
            rep.figure(f"{name}.depth_median_err_mm", 1000 * float(np.median(err[interior])), ".3f"),
            rep.figure(f"{name}.depth_p99_err_mm", 1000 * float(np.quantile(err[interior], 0.99)), ".2f"),
            rep.figure(f"{name}.hit_agree_pct", 100 * float(np.mean((depth > 0) == hit)), ".3f"),
            rep.figure(f"{name}.class_agree_pct", 100 * float(np.mean(seg[hit] == truth["class_id"][hit])), ".3f"),
            rep.figure(f"{name}.class_differ_px", int(np.sum(seg[hit] != truth["class_id"][hit])), ","),
        ])
    rep.print()
    rep.table(["backend", "depth within 1 cm + 0.1 % (% of interior px)", "interior px outside",
               "median depth error (mm)", "99th pct depth error (mm)", "hit / miss agree (% of px)",
               "class id agree (% of hit px)", "hit px with another class"], rows)
    (da, sa), (db, sb) = stacks["mujoco"], stacks["pyrender"]
    both = (da > 0) & (db > 0)
    dtol = ABS_TOL + REL_TOL * np.maximum(da, db)
    rep.print()
    rep.print("mujoco vs pyrender: depth within tolerance on "
              f"{rep.figure('backends.depth_agree_pct', 100 * float(np.mean(np.abs(da - db)[both] <= dtol[both])), '.3f')} % "
              "of pixels both hit, hit/miss agree on "
              f"{rep.figure('backends.hit_agree_pct', 100 * float(np.mean((da > 0) == (db > 0))), '.3f')} %, "
              f"class ids agree on {rep.figure('backends.class_agree_pct', 100 * float(np.mean(sa == sb)), '.3f')} % "
              "of all pixels")
    rep.figure("pixels", int(hit.size))
    rep.figure("interior_pixels", int(interior.sum()))
    rep.figure("size", args.size)
    rep.figure("views", len(poses))
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
