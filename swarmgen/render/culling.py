"""Per-view frustum culling: which scene parts can put a fragment into a view.

Pure NumPy (no GL).  Each part is bounded by an axis-aligned box in the world
(:func:`part_boxes`); a view's frustum is six planes (:func:`gl_frustum_planes`,
built from the camera OpenGL actually renders with).  A part is *culled* when its
box lies entirely on the outer side of one plane, pushed outwards by a margin
(:func:`visible`).  Such a part's triangles all lie outside that clip plane, so the
rasteriser would discard every one of them: none covers a pixel centre, writes
depth or colour, or changes any other part's fragments.  Drawing only the parts
that pass is therefore exact, provided the kept parts keep their relative order
(equal-depth ties are won by the first drawn) and nothing outside the view depends
on geometry: the sky is drawn by the renderer where no part wrote depth, the
atmosphere is applied from the read-back depth, the RGB lighting is per fragment
of the part itself (no reflections, no transparency), and the one thing that does
reach across the view's border, a shadow map, is handled by
:func:`visible`'s ``light`` argument.

The margin (default :data:`MARGIN_M` metres plus :data:`MARGIN_REL` of the
box's distance to the plane's apex) is far above float32 rounding of the GL vertex
transform (~1e-7 relative) and of the box corners (computed in float64 from the
same vertices GL draws); a pixel centre lies at least half a pixel inside the
view, so culling on the side planes has half a pixel of slack on top.
"""

from __future__ import annotations

import numpy as np

#: absolute outward margin of every plane, metres
MARGIN_M = 0.05
#: relative outward margin of the side planes (fraction of the half-angle tangents)
MARGIN_REL = 1e-3


def part_boxes(vertices) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding boxes of parts.

    vertices : sequence of (V_i, 3) float arrays, world metres
    returns  : centres (N, 3) float64 and half extents (N, 3) float64, metres
    """
    lo = np.array([np.asarray(v, np.float64).min(axis=0) for v in vertices]).reshape(-1, 3)
    hi = np.array([np.asarray(v, np.float64).max(axis=0) for v in vertices]).reshape(-1, 3)
    return (lo + hi) / 2.0, (hi - lo) / 2.0


def moved_boxes(centres: np.ndarray, halves: np.ndarray, motions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of parts after rigid motions: bounds of the moved boxes (conservative).

    centres, halves : (M, 3) float64 boxes at the parts' stored pose, metres
    motions         : (M, 4, 4) float64 rigid transforms applied to the parts
    returns         : centres (M, 3), half extents (M, 3) of axis-aligned boxes that
                      contain the moved boxes
    """
    R, t = motions[:, :3, :3], motions[:, :3, 3]
    return np.einsum("mij,mj->mi", R, centres) + t, np.einsum("mij,mj->mi", np.abs(R), halves)


def gl_frustum_planes(pos, forward, up, left: float, right: float, bottom: float, top: float,
                      near: float, far: float, margin: float = MARGIN_M,
                      rel: float = MARGIN_REL) -> np.ndarray:
    """The six planes of an OpenGL perspective frustum (``glFrustum`` + ``lookAt``).

    pos, forward, up : (3,) the camera centre (world metres) and its unit forward and
                       up directions (world); right = forward x up
    left .. top      : the frustum's extents on the near plane (glFrustum's arguments),
                       metres at distance ``near``
    near, far        : clip distances along ``forward``, metres
    margin, rel      : every plane is moved outwards by ``margin`` metres, and the side
                       planes are widened by the factor ``1 + rel``
    returns          : (6, 4) float64 planes (n, d) with unit inward normals n: a point
                       p is inside the (widened) frustum when n . p + d >= 0 for all six
                       (order: left, right, bottom, top, near, far)
    """
    import math

    pos = [float(x) for x in pos]
    f, u = [float(x) for x in forward], [float(x) for x in up]
    nf = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    f = [x / nf for x in f]
    s = [f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]]  # f x up
    ns = math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2)
    s = [x / ns for x in s]
    u = [s[1] * f[2] - s[2] * f[1], s[2] * f[0] - s[0] * f[2], s[0] * f[1] - s[1] * f[0]]  # s x f
    k = 1.0 + rel

    def widen(e, outward):  # the extent e moved outwards by the factor k
        return e * k if (e > 0) == outward else e / k

    # side planes through the apex: x / z in [left, right] / near (camera frame x = s, y = u, z = f)
    rows = [(s, near, -widen(left, False)), (s, -near, widen(right, True)),
            (u, near, -widen(bottom, False)), (u, -near, widen(top, True))]
    planes = np.empty((6, 4))
    for i, (a, ca, cf) in enumerate(rows):
        n = [ca * a[j] + cf * f[j] for j in range(3)]
        nn = math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
        n = [x / nn for x in n]
        planes[i] = (*n, -(n[0] * pos[0] + n[1] * pos[1] + n[2] * pos[2]) + margin)
    fp = f[0] * pos[0] + f[1] * pos[1] + f[2] * pos[2]
    planes[4] = (*f, -fp - near + margin)
    planes[5] = (-f[0], -f[1], -f[2], fp + far + margin)
    return planes


def visible(planes: np.ndarray, centres: np.ndarray, halves: np.ndarray,
            light: np.ndarray | None = None, light_axis=None, light_pad: float = 0.0) -> np.ndarray:
    """Which boxes can intersect the frustum.

    planes     : (6, 4) inward planes from :func:`gl_frustum_planes`
    centres, halves : (N, 3) boxes, metres
    light      : None, or (3,) unit direction in which a shadow-casting light's rays
                 travel (world): a box is then also kept when its shadow volume (the
                 box swept along ``light`` to infinity) can intersect the frustum,
                 since its depth in the shadow map can darken any fragment behind it
                 along the rays
    light_axis : with ``light``, None or ``(point, radius)``: the shadow map only
                 covers the cylinder of ``radius`` metres around the ray through
                 ``point`` (3,), so a box entirely outside it casts no shadow at all
    light_pad  : metres added to every box's half extents in the shadow tests (the
                 shadow map's filtering and slope offset reach a few texels)
    returns    : (N,) bool, False only for boxes that cannot put a fragment (or a
                 shadow) into the view
    """
    n, d = planes[:, :3], planes[:, 3]
    reach = centres @ n.T + halves @ np.abs(n).T  # (N, 6): max of n.p over the box
    out = reach < -d
    keep = ~out.any(axis=1)
    if light is not None:
        L = np.asarray(light, np.float64)
        halves = halves + light_pad
        out = centres @ n.T + halves @ np.abs(n).T < -d
        # a swept box leaves plane i's outside only if the rays move it inwards (n.L > 0)
        casts = ~(out & (n @ L <= 0)[None, :]).any(axis=1)
        if light_axis is not None:
            point, radius = light_axis
            rel = centres - np.asarray(point, np.float64)
            lateral = np.linalg.norm(rel - np.outer(rel @ L, L), axis=1)  # box centre to the axis
            casts &= lateral - np.linalg.norm(halves, axis=1) <= radius
        keep |= casts
    return keep
