"""What the shard tasks of one process reuse: the scene, one live renderer, shard arrays.

Building a scene takes seconds and a GL renderer holds a context, so a process that
renders shard after shard (a job's worker, a campaign executor's task) keeps them in
a :class:`ShardResources`: the scene's geometry is built once and re-lit per condition
(``scene.lighting.relight`` gives the same arrays as building under the condition), one
renderer is live at a time (another config's closes the previous one), and the shard
image arrays are an :class:`~.shard_task.ArrayPool`.  Nothing in it changes what is
rendered: :func:`~.shard_task.render_shard_arrays` is given the same scene and an
equivalent renderer either way.
"""

from __future__ import annotations

from ..config import DatasetConfig, rng_for, to_json
from ..render import make_renderer
from ..scene import build_scene
from .shard_task import ArrayPool, ground_of


class ShardResources:
    """Per-process scene, renderer and array pool for the shard tasks of one config at a
    time (a campaign visits many: a new config replaces the previous one's)."""

    def __init__(self) -> None:
        self._geometry: tuple | None = None  # (key, scene built without its condition)
        self._scene: tuple | None = None  # (key, scene under the config's condition)
        self._renderer: tuple | None = None  # (key, live renderer)
        self.arrays = ArrayPool()

    def scene(self, cfg: DatasetConfig):
        """The scene of ``cfg`` (built once per geometry, re-lit per condition)."""
        from ..scene.lighting import relight

        geometry = cfg.scene.without_condition()
        gkey = (to_json(geometry), cfg.scene_seed)
        if self._geometry is None or self._geometry[0] != gkey:
            self._geometry = (gkey, build_scene(geometry, rng_for(cfg.scene_seed, "scene")))
        key = (to_json(cfg.scene), cfg.scene_seed)
        if self._scene is None or self._scene[0] != key:
            self._scene = (key, relight(self._geometry[1], cfg.scene.condition_spec()))
        return self._scene[1]

    def ground(self, cfg: DatasetConfig):
        """:func:`~.shard_task.ground_of` ``cfg``'s scene (None above the datum, without
        building the scene)."""
        if getattr(cfg.trajectory.path, "altitude_reference", "datum") != "terrain":
            return None
        return ground_of(cfg, self.scene(cfg))

    def renderer(self, cfg: DatasetConfig):
        """A live renderer of ``cfg``'s scene with its camera and render options (one GL
        renderer per process: asking for another config's closes this one)."""
        key = (to_json(cfg.scene), cfg.scene_seed, to_json(cfg.trajectory.camera), to_json(cfg.render))
        if self._renderer is None or self._renderer[0] != key:
            self.close_renderer()
            r = cfg.render
            self._renderer = (key, make_renderer(r.backend, self.scene(cfg), cfg.trajectory.camera, r.shadows,
                                                 r.gl, r.msaa, culling=r.culling))
        return self._renderer[1]

    def close_renderer(self) -> None:
        """Close the live renderer (its GL context), if any."""
        if self._renderer is not None:
            _, r = self._renderer
            self._renderer = None
            r.close()

