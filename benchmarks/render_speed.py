"""Video frame cost: the renderer's settings against the models' own, side by side.

Draws the same Go2 scene (robot, reference ghost, camera on the base) with the models' own
visual settings (4096 px shadow map, 4x anti-aliasing, floor reflection: what the videos used
before) and with :class:`mimic_envs.envs.rendering.GhostRenderer`'s (1024 px, 2x, no
reflection), at each size, alternating the two so machine load hits both alike. Reports
wall and CPU milliseconds per frame (CPU time counts the renderer's threads; on a shared
machine it is the steadier figure).

    python benchmarks/render_speed.py [--frames 20] [--sizes 480x360,640x480] [--robot go2]
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from dataclasses import dataclass

from _common import parse_args, save_results


@dataclass
class Args:
    frames: int = 20
    """Frames timed per setting and size (after one warm-up frame)."""
    sizes: str = "480x360,640x480"
    """Comma-separated WIDTHxHEIGHT."""
    robot: str = "go2"
    """Robot drawn."""


def main() -> None:
    args = parse_args(Args, __doc__)

    import mujoco

    from mimic_envs.envs import rendering
    from mimic_envs.envs.config import RenderConfig
    from mimic_envs.robots import load as load_robot

    spec = load_robot(args.robot)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    data.qpos[:] = spec.home_qpos
    mujoco.mj_forward(model, data)
    ghost = data.qpos.copy()
    ghost[0] += 0.05
    base = model.body(spec.base_body).id

    rows = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        cfg = RenderConfig(width=w, height=h)
        made = {
            "models' own": rendering.GhostRenderer(model, cfg, base, model_quality=True),
            "GhostRenderer": rendering.GhostRenderer(model, cfg, base),
        }
        timings: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in made}
        for _ in range(args.frames + 1):  # alternate, so load changes hit both alike
            for label, r in made.items():
                t, c = time.perf_counter(), time.process_time()
                r.render(data, ghost)
                timings[label][0].append((time.perf_counter() - t) * 1e3)
                timings[label][1].append((time.process_time() - c) * 1e3)
        for label, r in made.items():
            r.close()
            wall, cpu = (statistics.median(v[1:]) for v in timings[label])
            rows.append({"size": size, "settings": label, "wall_ms": wall, "cpu_ms": cpu})

    print(f"video frame cost, {args.robot} with ghost, median of {args.frames} frames")
    print(f"{'size':9s} {'settings':14s} {'wall ms':>8s} {'CPU ms':>8s} {'frames/s':>9s}")
    for row in rows:
        fps = 1e3 / row["wall_ms"]
        print(
            f"{row['size']:9s} {row['settings']:14s} {row['wall_ms']:8.0f} {row['cpu_ms']:8.0f} "
            f"{fps:9.1f}"
        )
    for size in args.sizes.split(","):
        old, new = (r["cpu_ms"] for r in rows if r["size"] == size)
        print(f"{size}: GhostRenderer takes {new / old:.2f}x the CPU time per frame")
    path = save_results("render_speed", dataclasses.asdict(args), {"rows": rows})
    print(f"results: {path}")


if __name__ == "__main__":
    main()
