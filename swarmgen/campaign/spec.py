"""The campaign file: a base scene, flight and render config, and the axes to vary.

A campaign file is YAML (``campaigns/*.yaml`` holds examples)::

    name: tiny                      # default: the file name
    seed: 11                        # campaign seed; every run's dataset seed derives from it
    scene: ../scenes/neighborhood.yaml          # a scene file (relative to this file), a mapping, or absent
    trajectory: ../trajectories/lissajous_grid.yaml   # likewise
    render: {frames_per_shard: 2}   # RenderConfig keys
    base: {frames: 4, resolution: [32, 24]}     # axis values every run shares (not in the run ids)
    vary:                           # groups of runs; the campaign is their union
      - product: {scene_seed: [0, 1], drones: [3, 4]}   # cartesian product of the lists
      - runs: [{scene_seed: 2, drones: 5}]              # an explicit list of runs
        set: {spacing: 6}           # values every run of this group shares (in their ids)

Axes are named (``swarmgen.campaign.axes.AXES``) or dotted config paths.  A run's
parameters are its varied values (the group's product values or list entry, plus the
group's ``set``), canonicalised; they alone decide its id (see :mod:`.ids`).  Groups
may overlap: a run listed twice is one run.  Everything is checked when the file is
loaded, so a bad file fails before anything is written.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import (
    ConfigError,
    DatasetConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
    from_dict,
    load_yaml,
    require,
    to_dict,
)
from ..pipeline.render import identity
from . import axes as _axes
from .ids import canonical_params, run_id, run_seed

MAX_RUNS = 100_000


@dataclass(frozen=True)
class _Group:
    product: dict[str, Any] | None = None
    runs: tuple[dict[str, Any], ...] | None = None
    set: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class _File:
    name: str | None = None
    seed: int = 0
    scene: Any = None
    trajectory: Any = None
    render: dict[str, Any] = field(default_factory=dict)
    base: dict[str, Any] = field(default_factory=dict)
    vary: tuple[dict[str, Any], ...] = ()

    def __post_init__(self):
        require(0 <= self.seed < 2**63, f"seed: must be an integer in [0, 2**63), got {self.seed}")


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: its id, varied parameters (axis -> JSON value) and full config."""

    id: str
    params: dict
    config: DatasetConfig

    @property
    def views(self) -> int:
        return self.config.trajectory.frames * self.config.trajectory.drones

    @property
    def n_shards(self) -> int:
        return self.config.n_shards


@dataclass(frozen=True)
class CampaignSpec:
    """A loaded, validated campaign: name, seed, base config and runs (file order)."""

    name: str
    seed: int
    base: DatasetConfig
    runs: tuple[RunSpec, ...]
    source: str = "<campaign>"

    @property
    def views(self) -> int:
        return sum(r.views for r in self.runs)

    def base_identity(self) -> dict:
        """What the run ids are relative to: the base config's array-deciding part
        (GL platform and the unused base seed left out) and the campaign seed."""
        d = identity(self.base)
        d.pop("seed")
        return {"campaign_seed": self.seed, "base": d}


def _load_part(cls, value: Any, where: str, here: Path):
    if value is None:
        return cls()
    if isinstance(value, str):
        p = Path(value)
        return load_yaml(cls, p if p.is_absolute() else here / p)
    if isinstance(value, dict):
        return from_dict(cls, value, where)
    raise ConfigError(f"{where}: expected a file path or a mapping, got {value!r}")


def _canonical_values(raw: dict, where: str) -> dict[str, Any]:
    """Canonical params of one run's raw {axis: value}; rejects two axes setting one field."""
    params: dict[str, Any] = {}
    owner: dict[str, str] = {}
    for name, value in raw.items():
        try:
            axis = _axes.resolve(name)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None
        params[name] = _axes.canonical(axis, value, f"{where}.{name}")
        for p in axis.paths:
            for q, other in owner.items():
                if p == q or p.startswith(q + ".") or q.startswith(p + "."):
                    raise ConfigError(f"{where}: axes {other!r} and {name!r} both set {min(p, q, key=len)}; "
                                      "give one of them")
            owner[p] = name
    return params


def _apply(config: dict, params: dict[str, Any]) -> None:
    for name, value in params.items():
        for path, v in _axes.assignments(_axes.resolve(name), value).items():
            _axes.set_path(config, path, copy.deepcopy(v))


def _build(base: dict, params: dict, seed: int, where: str) -> DatasetConfig:
    d = copy.deepcopy(base)
    _apply(d, params)
    d["seed"] = seed
    try:
        return from_dict(DatasetConfig, d, "config")
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


def _group_params(g: _Group, i: int, src: str) -> list[dict]:
    where = f"{src}: vary[{i}]"
    if (g.product is None) == (g.runs is None):
        raise ConfigError(f"{where}: give either product: (axes with lists of values) or runs: (a list of runs)")
    shared = _canonical_values(g.set, f"{where}.set")
    raw_runs: list[dict]
    if g.product is not None:
        if not g.product:
            raise ConfigError(f"{where}.product: empty, so it has no runs; give axes with lists of values")
        for name, values in g.product.items():
            if not isinstance(values, list):
                raise ConfigError(f"{where}.product.{name}: expected a list of values, got {values!r}")
            if not values:
                raise ConfigError(f"{where}.product.{name}: empty list, so the product has no runs; "
                                  "give at least one value")
        n = math.prod(len(v) for v in g.product.values())
        if n > MAX_RUNS:
            raise ConfigError(f"{where}.product: {n} runs, more than {MAX_RUNS}; split the campaign")
        # canonicalise each value once, with its own position in the error message
        names = list(g.product)
        columns = []
        for k in names:
            try:
                axis = _axes.resolve(k)
            except ConfigError as e:
                raise ConfigError(f"{where}.product: {e}") from None
            columns.append([_axes.canonical(axis, v, f"{where}.product.{k}[{j}]")
                            for j, v in enumerate(g.product[k])])
        raw_runs = [dict(zip(names, combo)) for combo in itertools.product(*columns)]
        keyed = [(f"{where}.product", r) for r in raw_runs]
    else:
        if not g.runs:
            raise ConfigError(f"{where}.runs: empty list, so it has no runs; give at least one run")
        keyed = [(f"{where}.runs[{j}]", r) for j, r in enumerate(g.runs)]
    out = []
    for w, r in keyed:
        both = sorted(set(r) & set(shared))
        if both:
            raise ConfigError(f"{w}: axis {both[0]!r} is also in {where}.set; give it in one place")
        params = _canonical_values(r, w) if g.runs is not None else r
        merged = {**shared, **params}
        _canonical_values(merged, w)  # no two axes of the run set one field
        out.append(merged)
    return out


def load_campaign(path: str | Path) -> CampaignSpec:
    """Load and validate a campaign file; :class:`ConfigError` (one line) on any problem."""
    import yaml

    path = Path(path)
    src = str(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{src}: no such file; pass an existing campaign YAML file") from None
    except (UnicodeDecodeError, IsADirectoryError):
        raise ConfigError(f"{src}: not a text file; pass a campaign YAML file") from None
    except OSError as e:
        raise ConfigError(f"{src}: cannot read ({e.strerror}); check the path and permissions") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{src}: not valid YAML{line}; fix the syntax") from None
    return campaign_from_dict(data if data is not None else {}, src, path.parent)


def campaign_from_dict(data: dict, src: str = "<campaign>", here: Path | str = ".") -> CampaignSpec:
    """Build a :class:`CampaignSpec` from the parsed YAML mapping of a campaign file
    (relative scene/trajectory paths are taken from directory ``here``)."""
    f = from_dict(_File, data, src)
    here = Path(here)
    scene = _load_part(SceneConfig, f.scene, f"{src}.scene", here)
    traj = _load_part(TrajectoryConfig, f.trajectory, f"{src}.trajectory", here)
    render = from_dict(RenderConfig, f.render, f"{src}.render")
    base_cfg = DatasetConfig(seed=f.seed, scene=scene, trajectory=traj, render=render)
    base_params = _canonical_values(f.base, f"{src}: base")
    base_dict = to_dict(base_cfg)
    _apply(base_dict, base_params)
    base_cfg = _build(base_dict, {}, f.seed, f"{src}: base")
    base_dict = to_dict(base_cfg)
    if not f.vary:
        raise ConfigError(f"{src}: no runs; add a vary: list of groups (product: or runs:)")
    runs: dict[str, RunSpec] = {}
    for i, g in enumerate(f.vary):
        group = from_dict(_Group, g, f"{src}.vary[{i}]")
        for params in _group_params(group, i, src):
            rid = run_id(params)
            if rid in runs:
                if runs[rid].params != params:  # a 48-bit hash collision: never silently merge
                    raise ConfigError(f"{src}: runs {canonical_params(params)} and "
                                      f"{canonical_params(runs[rid].params)} share id {rid}; change one")
                continue
            cfg = _build(base_dict, params, run_seed(f.seed, rid), f"{src}: run {canonical_params(params)}")
            runs[rid] = RunSpec(rid, params, cfg)
    name = f.name if f.name is not None else Path(src).stem
    return CampaignSpec(name=name, seed=f.seed, base=base_cfg, runs=tuple(runs.values()), source=src)

