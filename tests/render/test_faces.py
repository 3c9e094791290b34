"""Face recovery on hand-made geometry: orientation towards the camera, and coplanar
faces of different fine classes told apart by containment."""

from types import SimpleNamespace

import numpy as np

from swarmgen.render.truth.faces import PlaneTable, hit_faces

K = np.array([[20.0, 0, 15.5], [0, 20.0, 15.5], [0, 0, 1]])


def scene_of(vertices, faces, fine=None):
    part = SimpleNamespace(vertices=np.asarray(vertices, float), faces=np.asarray(faces), instance_id=1, fine=fine)
    return SimpleNamespace(parts=[part], moving_parts=np.zeros(0, np.int64),
                           part_vertices=lambda time=None: [part.vertices])


def looking(z, up):
    """A camera at (0, 0, z) looking straight down (up=False) or up (up=True)."""
    T = np.eye(4)
    T[:3, 3] = [0, 0, z]
    T[:3, :3] = np.diag([1.0, 1.0, 1.0]) if up else np.diag([1.0, -1.0, -1.0])
    return T


def test_normal_faces_the_camera_from_either_side():
    # a square at z = 0 wound counter-clockwise seen from above: normal +z
    sc = scene_of([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]], [[0, 1, 2], [0, 2, 3]])
    for z, up, want in ((10.0, False, [0, 0, 1]), (-10.0, True, [0, 0, -1])):
        T = looking(z, up)
        depth = np.full((1, 32, 32), 10.0, np.float32)
        face, n = hit_faces(sc, 0.0, depth, np.ones((1, 32, 32), np.uint16), T[None], K)
        assert np.all(face >= 0)
        world = n.reshape(-1, 3) @ T[:3, :3].T  # camera -> world
        np.testing.assert_allclose(world, np.broadcast_to(want, (32 * 32, 3)), atol=1e-6)


def test_coplanar_faces_of_different_fine_classes():
    # two coplanar triangles (the two halves of a square) with different fine ids
    sc = scene_of([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]], [[0, 1, 2], [0, 2, 3]],
                  fine=np.array([7, 9]))
    table = PlaneTable(sc)
    assert table.count[0] == 2 and table.split[0]
    depth = np.full((1, 32, 32), 10.0, np.float32)
    face, _ = hit_faces(sc, 0.0, depth, np.ones((1, 32, 32), np.uint16), looking(10.0, False)[None], K, table)
    # the diagonal x = y splits them: face 0 holds x > y, face 1 holds x < y (world, camera looking down)
    vv, uu = np.mgrid[0:32, 0:32]
    x, y = (uu - K[0, 2]) / K[0, 0] * 10, -(vv - K[1, 2]) / K[1, 1] * 10
    off = np.abs(x - y) > 1e-6
    np.testing.assert_array_equal(face[0][off], np.where(x > y, 0, 1)[off])
