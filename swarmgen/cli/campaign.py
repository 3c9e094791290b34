"""``swarmgen campaign plan|run|status``: many runs from one campaign file (registered by cli/main.py)."""

from __future__ import annotations

from pathlib import Path

from .args import RENDER_MODULES, Parser, positive_int, require


def add_commands(sub) -> None:
    """Add this module's subcommands to the ``swarmgen`` subparsers ``sub``."""
    c = sub.add_parser("campaign", help="many flights over many scenes from one campaign file",
                       description="Plan, render (locally or on Ray) and inspect a campaign: one ordinary "
                       "dataset per run under OUT/runs/<run-id>/ and a campaign manifest OUT/campaign.json. "
                       "See docs/campaigns.md.")
    csub = c.add_subparsers(dest="campaign_command", required=True, metavar="SUBCOMMAND", parser_class=Parser)

    p = csub.add_parser("plan", help="print the runs, views and estimated disk size and time; renders nothing")
    p.add_argument("file", type=Path, metavar="FILE", help="campaign YAML file (see campaigns/)")
    p.set_defaults(func=cmd_plan)

    r = csub.add_parser("run", help="render every missing shard of every run (resumable)",
                        description="Render the campaign into OUT. Rerun after a crash, Ctrl-C or after adding "
                        "values to an axis: only what is missing is rendered.")
    r.add_argument("file", type=Path, metavar="FILE", help="campaign YAML file (see campaigns/)")
    r.add_argument("--out", type=Path, required=True, help="campaign directory (shared storage for a cluster)")
    r.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray tasks")
    r.add_argument("--address", help="Ray cluster address (host:port, or auto for the cluster this machine "
                   "belongs to); default: start a local Ray instance")
    r.add_argument("--workers", type=positive_int, help="local: worker processes; ray without --address: CPUs "
                   "of the local instance; ray with --address: most tasks in flight (default: CPU count / "
                   "the whole cluster)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    s = csub.add_parser("status", help="done/missing shards per run of a campaign directory")
    s.add_argument("out", type=Path, metavar="OUT", help="campaign directory made by `swarmgen campaign run`")
    s.add_argument("--verify", action="store_true", help="also check every shard's sha256 against its manifest")
    s.set_defaults(func=cmd_status)


def cmd_plan(args) -> int:
    from ..campaign import load_campaign, plan_text

    print(plan_text(load_campaign(args.file)))
    return 0


def cmd_run(args) -> int:
    from ..campaign import load_campaign, run_campaign

    spec = load_campaign(args.file)
    backends = {r.config.render.backend for r in spec.runs}
    require(*RENDER_MODULES, *(("pyrender",) if "pyrender" in backends else ()),
            *(("ray",) if args.executor == "ray" else ()))
    summary = run_campaign(spec, args.out, executor=args.executor, workers=args.workers, address=args.address,
                           progress=not args.no_progress)
    print(summary.text())
    return 0


def cmd_status(args) -> int:
    from ..campaign import status_text

    text, ok = status_text(args.out, verify=args.verify)
    print(text)
    return 0 if ok else 1
