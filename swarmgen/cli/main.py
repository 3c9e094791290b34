"""The ``swarmgen`` command: parse arguments, build a config, call one library function.

Errors in the user's input are one line on stderr (``swarmgen: error: ...``) and exit
status 2; nothing is written before the input has been validated.  So is a command
whose optional dependencies are not installed: it names the module and the extra that
installs it (``pip install 'swarmgen[render]'``), read from the package's declared extras
(:mod:`swarmgen.cli.extras`).  A :class:`SwarmgenError` that is not about the input sets
another status with its ``exit_code`` class attribute (a full disk: 1); its message is
still one line.  Ctrl-C prints one line saying how to pick the work up again, exit 130.

Conventions: what a command reads is positional (``DIR``, ``FILE``, ``CHECKPOINT``),
what it writes is ``--out``; the exceptions and their reasons are in docs/cli.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from ..config import (
    DEFAULT_CONDITIONS,
    DatasetConfig,
    RenderConfig,
    SceneConfig,
    SwarmgenError,
    TrajectoryConfig,
    load_yaml,
)
from ..config.render import BACKENDS, BASE_MODALITIES, GL_PLATFORMS, SHADOW_MODES, TRUTH_MODALITIES
from ..config.trajectory import SWARM_MODES
from ..pipeline.pool import default_workers
from . import campaign as _campaign
from . import tools as _tools
from . import train as _train
from .args import RENDER_MODULES, Parser, nonneg_float, positive_int, require, seed_int
from .extras import module_extras

# modules that add more subcommands: ``add_commands(subparsers)``; each imports its
# heavy dependencies inside the handlers, so building the parser stays light
COMMAND_MODULES = (_tools, _train, _campaign)


# the extra of each command (the first word, or the first two where they differ)
COMMAND_EXTRAS: dict[str, str] = {
    "render": "render", "corrupt": "render", "scene": "render", "campaign": "render",
    "preview": "tools", "plot": "tools", "video": "tools", "inspect": "tools", "verify": "tools",
    "export": "tools", "train": "train", "eval": "train", "reproduce": "train",
}
# pyrender pins PyOpenGL==3.1.0, which breaks MuJoCo's EGL: it goes in without its pins
PYRENDER_HINT = "pip install 'swarmgen[pyrender]' && pip install --no-deps pyrender==0.1.45"


def missing_extra(command: str, module: str) -> str | None:
    """The one-line message for ``command`` failing to import the third-party ``module``
    (a dotted name is fine), or None when ``module`` is not one of an extra's."""
    top = module.split(".")[0]
    extras = module_extras().get(top)
    if extras is None:
        return None
    own = COMMAND_EXTRAS.get(command.split()[0])
    extra = own if own in extras else extras[0]
    how = PYRENDER_HINT if extra == "pyrender" else f"pip install 'swarmgen[{extra}]'"
    return f"{command} needs {top}; install it with {how}"


def _command_name(args, argv: list[str]) -> str:
    if args is None:  # failed while parsing: the first word that names a command
        return next((a for a in argv if a in COMMAND_EXTRAS), "swarmgen")
    words = [getattr(args, "command", None) or "swarmgen"]
    for attr in ("scene_command", "plot_command", "campaign_command", "experiment"):
        if getattr(args, attr, None):
            words.append(getattr(args, attr))
    return " ".join(words)


def _corruption_names() -> str:
    from ..corrupt import names

    try:
        return ", ".join(names())
    except ModuleNotFoundError as e:  # the corruptions need OpenCV: the parser still builds without it
        return f"(listed once {e.name} is installed: pip install 'swarmgen[render]')"


def _name_list(text: str) -> list[str]:
    from ..corrupt import names

    items = [t.strip() for t in text.split(",") if t.strip()]
    valid = names()
    for t in items:
        if t not in valid:
            raise argparse.ArgumentTypeError(f"unknown corruption {t!r}; valid: {', '.join(valid)}")
    if not items:
        raise argparse.ArgumentTypeError("give at least one corruption name")
    return list(dict.fromkeys(items))


def _level_list(text: str) -> list[int]:
    try:
        items = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers 1..5, got {text!r}") from None
    bad = [i for i in items if not 1 <= i <= 5]
    if bad or not items:
        raise argparse.ArgumentTypeError(f"intensities must be in 1..5, got {text!r}")
    return sorted(set(items))


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", type=Path, metavar="FILE", help="scene spec YAML (default: the built-in neighbourhood, "
                   "as in scenes/neighborhood.yaml)")
    p.add_argument("--seed", type=seed_int, default=0, help="dataset seed; all randomness derives from it (default 0)")


def _add_workers(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=positive_int, help="worker processes (default: the CPUs this process may "
                   "use; 1 renders in this process). The data do not depend on it")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="swarmgen", description="Synthetic multi-drone perception datasets.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)

    r = sub.add_parser("render", help="render a swarm flight into HDF5 shards",
                       description="Render RGB, planar depth, semantic and instance ids for every drone and "
                       "frame into DIR/shard-*.h5 with a manifest. Resumable: rerun to finish.")
    r.add_argument("--out", type=Path, required=True, help="dataset directory")
    _add_scene_args(r)
    r.add_argument("--trajectory", type=Path, help="trajectory YAML (default: trajectories/lissajous_grid.yaml values)")
    r.add_argument("--drones", type=positive_int, help="number of drones (default from the trajectory: 16)")
    r.add_argument("--frames", type=positive_int, help="number of frames (default from the trajectory: 1400)")
    r.add_argument("--width", type=positive_int, help="image width in pixels (default 224)")
    r.add_argument("--height", type=positive_int, help="image height in pixels (default 224)")
    r.add_argument("--frames-per-shard", type=positive_int, default=RenderConfig.frames_per_shard,
                   help=f"frames per shard file (default {RenderConfig.frames_per_shard})")
    _add_workers(r)
    r.add_argument("--backend", choices=BACKENDS, default=RenderConfig.backend,
                   help=f"renderer (default {RenderConfig.backend})")
    r.add_argument("--gl", choices=GL_PLATFORMS, default="auto",
                   help="offscreen OpenGL platform (default auto: EGL where it works, else OSMesa)")
    r.add_argument("--shadows", choices=SHADOW_MODES, default=RenderConfig.shadows,
                   help="sun shadows: baked into the ground texture (free), renderer shadow map, or off")
    r.add_argument("--compression", choices=("none", "lzf", "gzip", "blosc"), default=RenderConfig.compression,
                   help=f"HDF5 compression of image arrays (default {RenderConfig.compression})")
    r.add_argument("--msaa", type=int, choices=(0, 2, 4, 8), default=RenderConfig.msaa,
                   help="multisample anti-aliasing of RGB (samples per pixel; 0 = off, fastest). Depth and "
                   "ids are always single-sample")
    r.add_argument("--dynamics", choices=("kinematic", "quadrotor"),
                   help="flight model: kinematic (default, the paper's formula) or quadrotor (MuJoCo rigid bodies "
                   "under an SE(3) controller, in the trajectory's wind; its time scale: trajectory.quadrotor)")
    r.add_argument("--swarm", choices=SWARM_MODES,
                   help="swarm mode: grid (default, the paper's rotating grid), independent (each drone its own "
                   "seeded path, minimum separation) or leader_follower (trajectory.swarm; docs/flight.md)")
    r.add_argument("--modalities", metavar="LIST",
                   help="what to store besides rgb, depth, segmentation and instance (always stored): a comma "
                   "list of " + ", ".join(TRUTH_MODALITIES) + ", or all (default: none of them; see docs/format.md)")
    r.add_argument("--condition", metavar="NAME",
                   help="time of day, sky and atmosphere from the scene's condition table (default: the scene "
                   "spec's, clear_noon); built in: " + ", ".join(c.name for c in DEFAULT_CONDITIONS)
                   + " (list them with `swarmgen scene conditions`)")
    r.add_argument("--visibility", type=_visibility, metavar="METRES",
                   help="meteorological visibility overriding the condition's (inf = clear air, no atmosphere)")
    r.add_argument("--traffic", metavar="MODE",
                   help="in-lane vehicles: parked (default, the static scene), moving (they drive the road "
                   "graph; parked cars stay) or none (density: the scene spec's neighborhood.cars_per_road_km)")
    r.add_argument("--speed-range", metavar="LO,HI",
                   help="desired speeds of driving vehicles, m/s, drawn uniformly per vehicle (default 8,14)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_render)

    c = sub.add_parser("corrupt", help="add corrupted RGB variants (motion blur, noise, weather) to a dataset",
                       description="Write corrupted copies of every RGB view next to the shards "
                       "(DIR/variants/TYPE-INTENSITY/). Resumable; the clean shards are never modified. No --out: "
                       "the variants belong to the dataset they were made from and are found there by the loader "
                       "and the tools.")
    c.add_argument("dir", type=Path, metavar="DIR", help="dataset directory made by `swarmgen render`")
    c.add_argument("--types", type=_name_list, default=["mb", "mb+sn"],
                   help="comma-separated corruption names (default mb,mb+sn); valid: " + _corruption_names())
    c.add_argument("--intensities", type=_level_list, default=[1, 3, 5], metavar="LIST",
                   help="comma-separated intensities 1..5 (default 1,3,5)")
    # ImageNet-C's word for the same levels: an older spelling, still accepted (docs/cli.md)
    c.add_argument("--severities", dest="intensities", type=_level_list, default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    _add_workers(c)
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_corrupt)

    s = sub.add_parser("scene", help="scene tools")
    ssub = s.add_subparsers(dest="scene_command", required=True, metavar="SUBCOMMAND", parser_class=Parser)
    e = ssub.add_parser("export", help="write the scene to binary glTF (.glb)")
    e.add_argument("--scene", type=Path, metavar="FILE", help="scene spec YAML (default: the built-in "
                   "neighbourhood, as in scenes/neighborhood.yaml)")
    _add_scene_seed(e)
    e.add_argument("--out", type=Path, required=True, help="output .glb file")
    e.add_argument("--shadows", choices=("baked", "off"), default="baked", help="bake sun shadows into textures")
    e.set_defaults(func=cmd_scene_export)
    sc = ssub.add_parser("conditions", help="list the scene's conditions (sun, sky, atmosphere)",
                         description="Print the condition table of a scene spec (the built-in one without --scene): "
                         "sun, ambient light, visibility and extinction; * marks the spec's chosen condition.")
    sc.add_argument("--scene", type=Path, metavar="FILE", help="scene spec YAML (default: the built-in table)")
    sc.set_defaults(func=cmd_scene_conditions)
    sp = ssub.add_parser("preview", help="pictures of a scene: top-down map and four oblique views, RGB and classes",
                         description="Build a scene and write PNGs to --out: a top-down map (the renderer, a "
                         "narrow camera far above, looking straight down, north up), four oblique views (50 m up "
                         "from the four sides, pitched 55 deg down), both also in class colours, and the height "
                         "field on terrain; print the paths and a one-line summary (docs/districts.md).")
    sp.add_argument("--scene", type=Path, metavar="FILE", help="scene spec YAML (default: the built-in neighbourhood)")
    # the spec as a positional FILE: an older spelling of --scene, still accepted (docs/cli.md)
    sp.add_argument("file", nargs="?", type=Path, metavar="FILE", help=argparse.SUPPRESS)
    sp.add_argument("--generator", metavar="NAME", help="scene generator, replacing the spec's (the scene "
                    "registry's names: neighborhood, downtown, rural, ...)")
    _add_scene_seed(sp)
    sp.add_argument("--relief", type=nonneg_float, metavar="R", help="terrain.relief in metres, replacing the spec's")
    sp.add_argument("--out", type=Path, required=True, help="output directory")
    sp.add_argument("--name", help="file name stem (default <generator>[-<spec stem>][-relief<R>]-s<seed>)")
    sp.add_argument("--map-size", type=positive_int, default=512, metavar="PX",
                    help="side of the top-down map, pixels (default 512)")
    # --size is HxW of the model's inputs everywhere else: refused here with the new name
    sp.add_argument("--size", dest="old_size", help=argparse.SUPPRESS)
    sp.add_argument("--view-size", type=positive_int, default=320, metavar="PX",
                    help="width of each oblique view, pixels (height 3/4 of it; default 320)")
    sp.add_argument("--colors", type=positive_int, help="palette PNGs of this many colours (2..256; smaller files)")
    sp.add_argument("--backend", choices=tuple(BACKENDS), default="mujoco", help="renderer (default mujoco)")
    sp.set_defaults(func=cmd_scene_preview)
    for module in COMMAND_MODULES:  # each adds its subcommands with set_defaults(func=...)
        module.add_commands(sub)
    return parser


def _add_scene_seed(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=seed_int, help="dataset seed: the scene of a dataset with this seed (default 0; "
                   "a spec that fixes its own seed: that one, and a different --seed is refused)")


def scene_seed(cfg: SceneConfig, seed: int | None, spec: Path | None) -> int:
    """The seed the scene is built from: the spec's own, else ``--seed`` (default 0), as in
    ``swarmgen render``; a ``--seed`` that the spec's would override is refused, not ignored."""
    if cfg.seed is None:
        return 0 if seed is None else seed
    if seed is not None and seed != cfg.seed:
        raise SwarmgenError(f"--seed {seed}: {spec} fixes the scene's seed ({cfg.seed}), which every dataset of "
                            f"it has; drop --seed, or remove `seed:` from {spec}")
    return cfg.seed


def _visibility(text: str):
    """--visibility: metres > 0, or inf (no atmosphere)."""
    if text.strip().lower() == "inf":
        return "inf"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres (a number > 0) or inf, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be metres > 0 or inf, got {text!r}")
    return value


def scene_config(args) -> SceneConfig:
    """The scene spec of ``--scene`` (or the built-in one) with ``--condition`` / ``--visibility``."""
    scene = load_yaml(SceneConfig, args.scene) if args.scene else SceneConfig()
    over = {k: getattr(args, k) for k in ("condition", "visibility") if getattr(args, k, None) is not None}
    return dataclasses.replace(scene, **over) if over else scene


def render_config(args) -> DatasetConfig:
    """The dataset config of ``swarmgen render`` arguments (YAML files, then flags)."""
    scene = scene_config(args)
    traffic = {}  # validated by TrafficConfig (one-line errors)
    if getattr(args, "traffic", None) is not None:
        traffic["mode"] = args.traffic
    if getattr(args, "speed_range", None) is not None:
        try:
            lo, hi = (float(x) for x in args.speed_range.split(","))
        except ValueError:
            raise SwarmgenError(f"--speed-range: expected LO,HI in m/s (e.g. 8,14), got {args.speed_range!r}") from None
        traffic["speed_range"] = (lo, hi)
    if traffic:
        scene = dataclasses.replace(scene, traffic=dataclasses.replace(scene.traffic, **traffic))
    traj = load_yaml(TrajectoryConfig, args.trajectory) if args.trajectory else TrajectoryConfig()
    over = {k: getattr(args, k) for k in ("drones", "frames") if getattr(args, k) is not None}
    cam = {k: getattr(args, k) for k in ("width", "height") if getattr(args, k) is not None}
    if cam:
        over["camera"] = dataclasses.replace(traj.camera, **cam)
    if args.dynamics is not None:
        over["dynamics"] = args.dynamics
    if getattr(args, "swarm", None) is not None:
        over["swarm"] = dataclasses.replace(traj.swarm, mode=args.swarm)
    traj = dataclasses.replace(traj, **over)
    render = RenderConfig(backend=args.backend, gl=args.gl, shadows=args.shadows,
                          frames_per_shard=args.frames_per_shard, compression=args.compression,
                          msaa=args.msaa, modalities=_modalities(args.modalities))
    return DatasetConfig(seed=args.seed, scene=scene, trajectory=traj, render=render)


def _modalities(text: str | None) -> tuple[str, ...]:
    if text is None:
        return BASE_MODALITIES
    names = tuple(m.strip() for m in text.split(",") if m.strip())
    if not names:
        raise SwarmgenError("--modalities: give a comma list, e.g. normals,flow, or all")
    return names  # RenderConfig checks the names (one line listing the valid ones)


def cmd_render(args) -> int:
    require(*RENDER_MODULES, *(("pyrender",) if args.backend == "pyrender" else ()))
    from ..pipeline.render import render_dataset

    cfg = render_config(args)
    if args.out.exists() and not args.out.is_dir():
        raise SwarmgenError(f"--out {args.out}: exists and is not a directory; choose a directory path")
    summary = render_dataset(cfg, args.out, workers=args.workers or default_workers(),
                             progress=not args.no_progress)
    print(summary.text())
    return 0


def cmd_corrupt(args) -> int:
    from ..pipeline.corrupt import corrupt_dataset

    summary = corrupt_dataset(args.dir, args.types, args.intensities, workers=args.workers or default_workers(),
                              progress=not args.no_progress)
    print(summary.text())
    return 0


def cmd_scene_export(args) -> int:
    from ..config import rng_for
    from ..scene import build_scene
    from ..scene.export import gltf_bytes
    from ..store.atomic import atomic_write

    cfg = load_yaml(SceneConfig, args.scene) if args.scene else SceneConfig()
    seed = scene_seed(cfg, args.seed, args.scene)
    scene = build_scene(cfg, rng_for(seed, "scene"))
    data = gltf_bytes(scene, args.shadows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out) as tmp:
        Path(tmp).write_bytes(data)
    print(f"wrote {args.out} (seed {seed}: {len(scene.parts)} parts, {scene.n_triangles} triangles, "
          f"{len(data) / 1e6:.1f} MB)")
    return 0


def cmd_scene_preview(args) -> int:
    from ..tools.scene_preview import default_name, preview_config, scene_preview

    if args.old_size is not None:
        raise SwarmgenError(f"scene preview: --size is now --map-size (the map side in pixels): --map-size "
                            f"{args.old_size}; --size means the HxW input size of train and reproduce")
    if args.file is not None and args.scene is not None:
        raise SwarmgenError(f"scene preview: two scene specs ({args.file} and --scene {args.scene}); give only "
                            "--scene FILE")
    spec = args.scene if args.scene is not None else args.file
    require(*RENDER_MODULES, "PIL", "cv2", *(("pyrender",) if args.backend == "pyrender" else ()))
    cfg = preview_config(load_yaml(SceneConfig, spec) if spec else SceneConfig(), args.generator, args.relief)
    seed = scene_seed(cfg, args.seed, spec)
    name = args.name or default_name(cfg, seed, spec, args.relief)
    summary = scene_preview(cfg, seed, args.out, name=name, size=args.map_size,
                            view_size=(args.view_size, max(1, args.view_size * 3 // 4)), backend=args.backend,
                            colors=args.colors)
    for path in summary.paths.values():
        print(path)
    print(summary.text())
    return 0


def cmd_scene_conditions(args) -> int:
    cfg = load_yaml(SceneConfig, args.scene) if args.scene else SceneConfig()
    rows = [["", "name", "sun az", "sun el", "sun colour", "sun", "shadows", "ambient", "visibility m",
             "beta 1/m", "airlight"]]
    for name, c in cfg.condition_table().items():
        rgb = lambda v: ",".join(f"{x:.2f}" for x in v)  # noqa: E731
        rows.append(["*" if name == cfg.condition else "", name, f"{c.sun_azimuth:g}", f"{c.sun_elevation:g}",
                     rgb(c.sun_color), f"{c.sun_intensity:g}", "yes" if c.sun_shadows else "no",
                     f"{c.ambient:g}", c.visibility if c.visibility == "inf" else f"{c.visibility:g}", f"{c.beta:.3g}", rgb(c.airlight)])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())
    print("(* = the spec's condition; colours linear RGB 0..1; beta = 3.912 / visibility; docs/conditions.md)")
    return 0


def interrupted_hint(args) -> str:
    """What survives a Ctrl-C of the command ``args`` and how to continue (one clause)."""
    command = getattr(args, "command", None)
    out = getattr(args, "out", None)
    if command in ("render", "corrupt", "campaign") and getattr(args, "campaign_command", "run") == "run":
        return "finished shards are kept; rerun the same command to resume"
    if command == "export":
        return "finished files are kept; rerun the same command to resume"
    if command == "train":
        return f"finished epochs are kept in {out / 'last.pt'}; rerun the same command to resume"
    if command == "reproduce":
        return f"finished epochs and runs are kept under {out}; rerun the same command to resume"
    if command == "eval":
        return "nothing was written; rerun the same command to evaluate again"
    return "nothing was half-written; rerun the same command"


def main(argv: list[str] | None = None) -> int:
    args = None
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except ModuleNotFoundError as e:
        words = sys.argv[1:] if argv is None else list(argv)
        message = missing_extra(_command_name(args, words), e.name) if e.name else None
        if message is None:  # not an optional dependency: a bug, keep the traceback
            raise
        print(f"swarmgen: error: {message}", file=sys.stderr)
        return 2
    except SwarmgenError as e:
        print(f"swarmgen: error: {e}", file=sys.stderr)
        return getattr(e, "exit_code", 2)
    except (PermissionError, IsADirectoryError, NotADirectoryError) as e:
        print(f"swarmgen: error: {e.filename}: {e.strerror}; choose a path you can write", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"swarmgen: interrupted; {interrupted_hint(args)}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
