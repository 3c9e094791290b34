"""Configuration of the detection labels: the bird's-eye-view map's window."""

from __future__ import annotations

from dataclasses import dataclass

from .base import require


@dataclass(frozen=True)
class LabelConfig:
    """The BEV map of every frame (``swarmgen.render.truth.bev``).

    bev_extent : (x, y) metres of the window, east and north, centred on the
                 formation (the mean of the drones' positions, snapped to the cells)
    bev_cell   : cell size, metres; the extent must hold a whole number of cells
    """

    bev_extent: tuple[float, float] = (64.0, 64.0)
    bev_cell: float = 0.25

    def __post_init__(self):
        require(0.01 <= self.bev_cell <= 10.0, f"labels.bev_cell: must be in [0.01, 10] metres, got {self.bev_cell}")
        require(len(self.bev_extent) == 2 and min(self.bev_extent) > 0,
                f"labels.bev_extent: need two positive lengths in metres (x, y), got {self.bev_extent}")
        for axis, e in zip("xy", self.bev_extent):
            n = e / self.bev_cell
            require(abs(n - round(n)) < 1e-6, f"labels.bev_extent: {axis} = {e} m is not a whole number of "
                                              f"{self.bev_cell} m cells; use a multiple of bev_cell")
            require(1 <= round(n) <= 8192, f"labels.bev_extent: {axis} = {e} m gives {round(n)} cells; "
                                           "use 1..8192 cells per axis")

    @property
    def bev_shape(self) -> tuple[int, int]:
        """(Y, X) cells of the BEV map (rows north, columns east)."""
        return round(self.bev_extent[1] / self.bev_cell), round(self.bev_extent[0] / self.bev_cell)


def label_config(cfg) -> LabelConfig:
    """The :class:`LabelConfig` of a DatasetConfig (``cfg.render.labels`` where the
    render config has one, else the defaults)."""
    return getattr(getattr(cfg, "render", None), "labels", None) or LabelConfig()
