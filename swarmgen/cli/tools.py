"""``swarmgen`` subcommands of the tools subpackage (registered by cli/main.py):
preview, plot {trajectory,graph,corruptions,conditions,overlap,sensors}, video, inspect, verify, export."""

from __future__ import annotations

import argparse
from pathlib import Path

from .args import Parser, positive_float, positive_int, seed_int


def _thresholds(text: str) -> list[float]:
    try:
        items = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated distances in metres, got {text!r}") from None
    if not items or any(not (t > 0 and t < float("inf")) for t in items):
        raise argparse.ArgumentTypeError(f"distances must be positive metres, got {text!r}")
    return items


def _sky_depth(text: str) -> float:
    """--sky-depth: a number >= 0 or inf (the range against the far plane is checked by the export)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a depth in metres (a number, or inf), got {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be 0, inf or a positive depth in metres, got {text!r}")
    return value


def _drone(text: str):
    return None if text == "all" else seed_int(text)


def _dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", type=Path, metavar="DIR", help="dataset directory made by `swarmgen render`")


def _out(p: argparse.ArgumentParser, what: str = "PNG file") -> None:
    p.add_argument("--out", type=Path, help=f"{what} to write (default: named after the dataset, in the "
                   "current directory)")


def _fraction(text: str) -> float:
    """A number in [0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1], got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1], got {text!r}")
    return v


def add_commands(sub) -> None:
    """Add this module's subcommands to the ``swarmgen`` subparsers ``sub``."""
    p = sub.add_parser("preview", help="contact sheet of all drones at one frame (RGB, depth, classes)",
                       description="Write a PNG contact sheet of every drone at one frame: RGB (or a stored "
                       "corrupted variant), depth through a colour map with a scale bar (invalid pixels white) "
                       "and classes in their palette with a legend. Prints the path written.")
    _dir(p)
    p.add_argument("--frame", type=seed_int, help="global frame number (default: a middle frame)")
    p.add_argument("--variant", metavar="NAME/INTENSITY", help="show a stored corrupted RGB set, e.g. mb/3")
    _out(p)
    p.set_defaults(func=cmd_preview)

    plot = sub.add_parser("plot", help="plots of the flight, communication graph and corruptions")
    psub = plot.add_subparsers(dest="plot_command", required=True, metavar="PLOT", parser_class=Parser)
    t = psub.add_parser("trajectory", help="formation centre path (altitude as colour) and formation snapshots",
                        description="The formation centre's path over the flight with altitude as colour, every "
                        "drone's track, and snapshots of the rotating grid with camera headings. A quadrotor "
                        "flight (render --dynamics quadrotor) adds commanded vs flown paths, the tracking error, "
                        "the body attitude (roll, pitch, yaw) and the wind at the drones.")
    _dir(t)
    t.add_argument("--snapshots", type=positive_int, default=6, help="formation snapshots (default 6)")
    _out(t)
    t.set_defaults(func=cmd_plot_trajectory)
    sn = psub.add_parser("sensors", help="one drone's IMU and GNSS against the truth of the stored poses",
                         description="Gyro and accelerometer of one drone per body axis (every sample, the mean "
                         "per frame interval, and the truth derived from the stored world_from_body by finite "
                         "differences) and its GNSS error per world axis. Needs a quadrotor flight (render "
                         "--dynamics quadrotor): a kinematic dataset has no sensors.")
    _dir(sn)
    sn.add_argument("--drone", type=seed_int, default=0, metavar="K", help="drone index (default 0)")
    _out(sn)
    sn.set_defaults(func=cmd_plot_sensors)
    g = psub.add_parser("graph", help="drones and communication edges within distance thresholds",
                        description="Drones seen from above with an edge for every pair within each threshold, "
                        "one panel per threshold, mean degree (at the frame and over the flight) in the titles.")
    _dir(g)
    g.add_argument("--threshold", type=_thresholds, default=[25.0],
                   help="communication range(s) in metres, comma-separated for panels side by side "
                   "(default 25)")
    g.add_argument("--frame", type=seed_int, help="global frame number (default: a middle frame)")
    _out(g)
    g.set_defaults(func=cmd_plot_graph)
    c = psub.add_parser("corruptions", help="one view under every stored (corruption, intensity)",
                        description="One view, clean and under every stored corrupted variant.")
    _dir(c)
    c.add_argument("--frame", type=seed_int, help="global frame number (default: a middle frame)")
    c.add_argument("--drone", type=seed_int, default=0, help="drone index (default 0)")
    _out(c)
    c.set_defaults(func=cmd_plot_corruptions)
    pc = psub.add_parser("conditions", help="one view rendered under every condition of its scene, side by side",
                         description="Render one view of a dataset (DIR) or of a scene spec (--scene, with the "
                         "default flight) under every condition of the scene's table (time of day, sky, "
                         "atmosphere) and write them side by side. Needs the render extra.")
    pc.add_argument("dir", type=Path, metavar="DIR", nargs="?", help="dataset directory made by `swarmgen render`")
    pc.add_argument("--scene", type=Path, metavar="FILE",
                    help="scene spec YAML instead of DIR (the default flight flies over it)")
    pc.add_argument("--seed", type=seed_int, default=0, help="dataset seed with --scene (default 0)")
    pc.add_argument("--frame", type=seed_int, help="global frame number (default: a middle frame)")
    pc.add_argument("--drone", type=seed_int, default=0, help="drone index (default 0)")
    pc.add_argument("--out", type=Path, help="PNG file to write (default: named after the dataset or scene, in "
                    "the current directory)")
    pc.set_defaults(func=cmd_plot_conditions)
    po = psub.add_parser("overlap", help="which drones see the same surface: the (N, N) overlap matrix and graph",
                         description="The fraction of drone i's pixels whose surface point drone j sees unoccluded "
                         "(reprojected with the stored depth and poses; docs/format.md), as a matrix and as a "
                         "graph of the pairs that share at least --min-overlap of their views.")
    _dir(po)
    po.add_argument("--frame", type=seed_int, help="global frame number (default: a middle frame)")
    po.add_argument("--min-overlap", type=_fraction, default=0.5,
                    help="draw a pair in the graph when its mutual overlap is at least this fraction (default 0.5)")
    _out(po)
    po.set_defaults(func=cmd_plot_overlap)

    v = sub.add_parser("video", help="animated GIF or MP4 of one drone or the whole swarm",
                       description="An animated GIF (or MP4, by the --out suffix) through the flight: one "
                       "drone's RGB | depth | classes, or the whole swarm's RGB in its formation grid.")
    _dir(v)
    v.add_argument("--drone", type=_drone, default=0, metavar="D|all",
                   help="drone index, or `all` for the whole swarm's RGB (default 0)")
    v.add_argument("--fps", type=positive_float, default=10.0, help="frames per second (default 10)")
    v.add_argument("--stride", type=positive_int,
                   help="use every STRIDE-th frame (default: at most 300 frames in the video)")
    _out(v, ".gif or .mp4 file")
    v.set_defaults(func=cmd_video)

    i = sub.add_parser("inspect", help="table of what a dataset holds (--json for scripts)",
                       description="Shards, frames, drones, resolution, modalities, stored variants, size on "
                       "disk, class pixel shares, depth range and invalid fraction.")
    _dir(i)
    i.add_argument("--json", action="store_true", help="print JSON instead of the table")
    i.add_argument("--sample", type=seed_int, default=320,
                   help="views for the pixel statistics, whole frames spread over the flight "
                   "(default 320; 0 = every view)")
    i.set_defaults(func=cmd_inspect)

    ve = sub.add_parser("verify", help="check every file against the manifest; exit 1 with a list of problems",
                        description="Check every shard and variant file against the manifest's sizes, sha256 "
                        "checksums and format version, then its contents (NaNs, class ids, quaternions, ...). "
                        "Exit status 0 when clean, 1 with one line per problem otherwise.")
    _dir(ve)
    ve.add_argument("--checksums-only", action="store_true",
                    help="only presence, sizes and checksums (skip decoding the contents)")
    ve.set_defaults(func=cmd_verify)

    from ..tools.export import FORMATS

    e = sub.add_parser("export", help="write the dataset in another layout (AirSim, PNG/NPY, COCO, OpenCOOD)",
                       description="Export into OUT: `airsim` = the AirSim recording layout (Drone{i}/"
                       "airsim_rec.txt, images, corrupt_* folders; NED poses), `png` = plain per-view PNG/NPY "
                       "files, `coco` = images + annotations/instances.json (RLE instance masks, boxes, "
                       "per-view poses; pycocotools reads it), `opencood` = the OpenCOOD / OPV2V layout "
                       "(scenario/agent/timestamp YAML with CARLA-frame poses, camera and vehicle boxes, plus "
                       "camera0 PNGs). --out must be empty or a previous export of the same dataset (then it "
                       "resumes). See docs/export.md.")
    _dir(e)
    e.add_argument("--out", type=Path, dest="out_dir", metavar="OUT", help="output directory (required)")
    # OUT as a second positional: an older spelling of --out, still accepted anywhere on the line (docs/cli.md)
    e.add_argument("old_out", type=Path, nargs="?", metavar="OUT", help=argparse.SUPPRESS)
    e.add_argument("--format", required=True, choices=tuple(FORMATS), help="output layout")
    a = e.add_argument_group("airsim options", "the defaults give the layout of the paper's data, which its loader "
                             "reads; see docs/export.md for AirSim's own conventions")
    a.add_argument("--image-paths", choices=("absolute", "names"),
                   help="ImageFile entries of airsim_rec.txt: absolute paths (default, opened as written) or bare "
                   "file names in the images folder beside it (as AirSim's recorder writes)")
    a.add_argument("--first-index", type=int, choices=(0, 1),
                   help="number of the first vehicle: Drone0.. (default 0) or Drone1..")
    a.add_argument("--sky-depth", type=_sky_depth, metavar="VALUE",
                   help="depth in metres where nothing was hit: 0 (default, swarmgen's no-hit value), inf, or at "
                   "least the camera's far plane, e.g. 65504 (AirSim's half-float ceiling)")
    a.add_argument("--pfm-rows", choices=("bottom-up", "top-down"),
                   help="PFM row order: bottom-up (default, the PFM specification, OpenCV) or top-down (AirSim's "
                   "writers and airsim.read_pfm)")
    a.add_argument("--settings", action="store_true", default=None,
                   help="also write OUT/settings.json: AirSim settings with the capture settings (resolution, FOV) "
                   "and the vehicle names")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_export)


def cmd_preview(args) -> int:
    from ..tools.preview import preview

    print(preview(args.dir, args.frame, args.variant, args.out))
    return 0


def cmd_plot_trajectory(args) -> int:
    from ..tools.plots import plot_trajectory

    print(plot_trajectory(args.dir, args.out, args.snapshots))
    return 0


def cmd_plot_sensors(args) -> int:
    from ..tools.plots import plot_sensors

    print(plot_sensors(args.dir, args.drone, args.out))
    return 0


def cmd_plot_graph(args) -> int:
    from ..tools.plots import plot_graph

    print(plot_graph(args.dir, args.threshold, args.frame, args.out))
    return 0


def cmd_plot_corruptions(args) -> int:
    from ..tools.plots import plot_corruptions

    print(plot_corruptions(args.dir, args.frame, args.drone, args.out))
    return 0


def cmd_plot_conditions(args) -> int:
    from ..config import DatasetConfig, SceneConfig, SwarmgenError, from_dict, load_yaml
    from .args import RENDER_MODULES, require

    if (args.dir is None) == (args.scene is None):
        raise SwarmgenError("plot conditions: give a dataset directory DIR or --scene FILE (one of them)")
    require(*RENDER_MODULES)
    if args.dir is not None:
        from ..store import load_manifest

        cfg = from_dict(DatasetConfig, load_manifest(args.dir).config, f"{args.dir}/manifest.json")
        name = args.dir.resolve().name
    else:
        cfg = DatasetConfig(seed=args.seed, scene=load_yaml(SceneConfig, args.scene))
        name = args.scene.stem
    frame = cfg.trajectory.frames // 2 if args.frame is None else args.frame
    out = args.out or Path(f"{name}-conditions-f{frame:05d}-d{args.drone}.png")
    if out.suffix.lower() != ".png":
        raise SwarmgenError(f"--out {out}: pictures are written as PNG; give a path ending in .png")
    from ..pipeline.conditions import condition_views
    from ..tools.plots import plot_conditions

    views = condition_views(cfg, frame, args.drone)
    print(plot_conditions(views, out, f"{name}: frame {frame}, drone {args.drone} under every condition"))
    return 0


def cmd_plot_overlap(args) -> int:
    from ..render.truth import covisibility
    from ..tools.plots import plot_overlap
    from ..tools.preview import default_path
    from ..tools.views import read_frame

    fv = read_frame(args.dir, args.frame)
    _, overlap = covisibility(fv.depth, fv.world_from_camera, fv.K, with_bits=False)
    out = args.out or default_path(args.dir, "overlap", fv.frame)
    title = f"{args.dir.resolve().name}: view overlap, frame {fv.frame} ({fv.n_drones} drones)"
    print(plot_overlap(overlap, fv.position, out, title, args.min_overlap))
    return 0


def cmd_video(args) -> int:
    from ..tools.video import video

    print(video(args.dir, args.out, args.drone, args.fps, args.stride))
    return 0


def cmd_inspect(args) -> int:
    import json

    from ..tools.inspect import format_table, inspect_dataset

    info = inspect_dataset(args.dir, args.sample)
    print(json.dumps(info, indent=1) if args.json else format_table(info))
    return 0


def cmd_verify(args) -> int:
    from ..tools.verify import verify_dataset

    report = verify_dataset(args.dir, contents=not args.checksums_only)
    print(report.text())
    return 0 if report.ok else 1


def cmd_export(args) -> int:
    from ..config import SwarmgenError
    from ..tools.export import export_dataset

    if args.out_dir is not None and args.old_out is not None:
        raise SwarmgenError(f"export: two output directories ({args.old_out} and --out {args.out_dir}); give only --out")
    args.out = args.out_dir if args.out_dir is not None else args.old_out
    if args.out is None:
        raise SwarmgenError("export: give the output directory with --out OUT")
    if args.out.resolve() == args.dir.resolve() or args.dir.resolve() in args.out.resolve().parents:
        raise SwarmgenError(f"OUT {args.out}: inside the dataset directory; choose a directory outside {args.dir}")
    options = {k: getattr(args, k) for k in ("image_paths", "first_index", "sky_depth", "pfm_rows", "settings")
               if getattr(args, k) is not None}
    print(export_dataset(args.dir, args.out, args.format, progress=not args.no_progress, **options).text())
    return 0
