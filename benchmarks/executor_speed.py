"""Executor speed: how long one trajectory program takes from source to unit-test verdict.

Measures, in one run, for a 150-frame program: sandbox start-up (cold, first call), program
sampling in the warm sandbox, inverse kinematics, MuJoCo forward kinematics, unit tests, and
the total of a warm ``check_program`` call. Target: total < 50 ms once the sandbox is warm, so
the repair loop is bound by the LLM alone.

    python benchmarks/executor_speed.py [--repeats 30] [--robot go2w] [--frames 150] [--config C7]
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from dataclasses import dataclass

from _common import parse_args, save_bar_plot, save_results

PROGRAM = """
import math
import numpy as np

DURATION = 1.0
CYCLIC = True
AERIAL = False
H = {height}  # base height, m
R = {radius}  # end-effector radius: foot centres sit R above the ground

def base_position(phi):
    return (0.5 * phi, 0.0, H + 0.01 * math.sin(2 * math.pi * phi))

def base_orientation(phi):
    return (0.0, 0.03 * math.sin(2 * math.pi * phi), 0.0)

def foot_positions(phi):
    feet = np.array([[0.19, 0.142, 0.0], [0.19, -0.142, 0.0],
                     [-0.19, 0.142, 0.0], [-0.19, -0.142, 0.0]])
    feet[:, 2] = R - base_position(phi)[2]
    swing = np.array([0.0, math.pi, math.pi, 0.0]) + 2 * math.pi * phi
    feet[:, 2] += 0.05 * np.maximum(np.sin(swing), 0.0)
    return feet
"""


@dataclass
class Args:
    repeats: int = 30
    """Warm runs to time (the median is reported)."""
    robot: str = "go2w"
    """Robot the program is written for."""
    frames: int = 150
    """Keyframes sampled (T+1)."""
    config: str = "C4"
    """Unit-test configuration (C7 gates on every check; all are computed under any)."""


def main() -> None:
    args = parse_args(Args, __doc__)

    from mimic_envs.robots import load as load_robot
    from reference_gen import check_program

    spec = load_robot(args.robot)
    source = PROGRAM.format(
        height=round(spec.standing_height - 0.02, 4), radius=spec.end_effector_radius
    )
    t0 = time.perf_counter()
    first = check_program(source, args.robot, frames=args.frames, config=args.config)
    cold_ms = (time.perf_counter() - t0) * 1e3
    assert first.passed, first.summary()

    stages = ("sandbox", "sampling", "ik", "fk", "contacts", "unit_tests", "total")
    samples: dict[str, list[float]] = {k: [] for k in stages}
    for _ in range(args.repeats):
        report = check_program(source, args.robot, frames=args.frames, config=args.config)
        for k in stages:
            samples[k].append(report.timings_ms.get(k, float("nan")))
    med = {k: statistics.median(v) for k, v in samples.items()}

    print(
        f"executor speed, {args.robot}, {args.frames} frames, {args.config}, median of "
        f"{args.repeats} warm runs"
    )
    print(f"{'stage':28s} {'ms':>9s}")
    print(f"{'sandbox start-up (cold)':28s} {first.timings_ms.get('startup', float('nan')):9.2f}")
    print(f"{'first check_program (cold)':28s} {cold_ms:9.2f}")
    labels = {
        "sandbox": "sandbox round trip",
        "sampling": "program sampling",
        "ik": "inverse kinematics",
        "fk": "forward kinematics (MuJoCo)",
        "contacts": "contact flags, wheel speeds",
        "unit_tests": "unit tests",
        "total": "total (warm)",
    }
    for k in stages:
        print(f"{labels[k]:28s} {med[k]:9.2f}")
    verdict = "meets" if med["total"] < 50 else "MISSES"
    print(f"\ntarget total < 50 ms when warm: {verdict} ({med['total']:.1f} ms)")
    path = save_results(
        "executor_speed",
        dataclasses.asdict(args),
        {
            "cold_ms": cold_ms,
            "startup_ms": first.timings_ms.get("startup"),
            "median_ms": med,
            "samples_ms": samples,
        },
    )
    plot = save_bar_plot(path.with_suffix(".png"), [labels[k] for k in stages],
                         [med[k] for k in stages], "ms (median, warm)",
                         f"executor stages, {args.robot}, {args.frames} frames")  # fmt: skip
    print(f"results: {path}" + (f" and {plot}" if plot else ""))


if __name__ == "__main__":
    main()
