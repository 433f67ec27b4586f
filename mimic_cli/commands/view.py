"""``mimic view SKILL|FILE|RUN_DIR``: a reference, or a policy's rollout, in the browser."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "view"
HELP = "watch a reference or a trained policy's rollout in 3D in the browser ([ui] extra)"
ORDER = 36


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "target",
        help="a skill name, env id or reference .npz; or a `mimic train` run folder (its "
        "policy is simulated for one episode and shown beside the reference ghost)",
    )
    p.add_argument("--robot", help="robot of a skill name (go2 or go2w)")
    p.add_argument("--env", help="run folder: the env id to roll out in (default: the policy's)")
    p.add_argument("--seed", type=int, default=0, help="run folder: episode seed (default: 0)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface (default: 127.0.0.1; 0.0.0.0 to reach it from other machines)",
    )


def run(args: argparse.Namespace) -> int:
    from mimic_cli.ui import require_viser, start_server

    require_viser()
    from mimic_cli.commands.render import resolve_reference
    from mimic_cli.ui.editor import wait_forever
    from mimic_cli.ui.viewer import Viewer, record_rollout

    target = Path(args.target).expanduser()
    rollout = None
    if target.is_dir():
        print(f"simulating the policy in {target} for one episode ...", flush=True)
        rollout = record_rollout(target, args.env, args.seed)
        ref = rollout.reference
    else:
        ref = resolve_reference(args.target, args.robot)
    server, url = start_server(args.host, args.port)
    viewer = Viewer(server, ref, rollout)
    what = "rollout of " + rollout.env_id if rollout else f"{ref.robot} {ref.skill}"
    print(f"viewer ({what}): {url}", flush=True)
    print("Ctrl-C to stop", flush=True)
    wait_forever(server, viewer)
    return 0
