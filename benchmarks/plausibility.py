"""Plausibility figures of every built-in reference (issue: references a robot can perform).

For each built-in skill, built fresh from its program: contact duty per end effector with the
height-only rule (before) and with the planted rule (after), the worst slide within the
contact band (feet horizontally, wheels along their rolling direction), the peak joint speed
over its limit, the mean and peak inverse-dynamics root residual over the robot's weight, the
peak joint torque over its limit, and the C7 verdict. Timings are noisy on a shared machine.

    python benchmarks/plausibility.py [--skills Trot,Bound]

Not measured here: whether PPO learns a skill in short runs correlates with these figures
(that needs ``learning_curve.py``-style training of every skill, hours on CPU).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from _common import parse_args, save_results


@dataclass
class Args:
    skills: str = ""
    """Comma-separated skill names (default: every built-in)."""


def figures(record) -> dict:
    from reference_gen.library.build import build_reference
    from reference_gen.validation.unit_tests import end_effector_clearance, run_unit_tests

    t0 = time.perf_counter()
    report = build_reference(record)
    ref = report.reference
    c7 = run_unit_tests(ref, "C7")
    ms = (time.perf_counter() - t0) * 1e3
    from mimic_envs.robots import load as load_robot

    spec = load_robot(record.robot)
    before = (end_effector_clearance(ref, spec) <= 0.015).mean(axis=0)
    after = ref.contacts.mean(axis=0)
    t = c7.tests
    slide = t["wheel_slip" if spec.has_wheels else "foot_slip"].details["worst_slide_m"]
    dyn = t["dynamic_plausibility"].details
    return {
        "robot": record.robot,
        "skill": record.skill,
        "duty_before": [round(float(x), 3) for x in before],
        "duty_after": [round(float(x), 3) for x in after],
        "worst_slide_m": slide,
        "peak_speed_ratio": t["joint_speed"].details["peak_ratio"],
        "peak_speed_joint": t["joint_speed"].details["peak_joint"],
        "mean_residual": dyn["mean_residual"],
        "peak_residual": dyn["peak_residual"],
        "peak_torque_ratio": dyn["peak_torque_ratio"],
        "peak_torque_joint": dyn["peak_torque_joint"],
        "c4_passed": report.passed,
        "c7_passed": c7.passed,
        "c7_failed": [k for k, v in t.items() if not v.passed],
        "build_and_c7_ms": ms,
    }


def main() -> None:
    args = parse_args(Args, __doc__)
    from reference_gen.library.catalogue import LIBRARY

    wanted = {s for s in args.skills.split(",") if s}
    rows = [figures(r) for r in LIBRARY if not wanted or r.skill in wanted]
    head = (
        f"{'robot':<5} {'skill':<22} {'duty before':<20} {'duty after':<20} {'slide cm':>8} "
        f"{'speed/lim':>9} {'res mean':>8} {'res peak':>8} {'torque/lim':>10}  C7"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        duty_b = " ".join(f"{x:.2f}" for x in r["duty_before"])
        duty_a = " ".join(f"{x:.2f}" for x in r["duty_after"])
        verdict = "pass" if r["c7_passed"] else "FAIL " + ",".join(r["c7_failed"])
        print(
            f"{r['robot']:<5} {r['skill']:<22} {duty_b:<20} {duty_a:<20} "
            f"{r['worst_slide_m'] * 100:>8.2f} {r['peak_speed_ratio']:>9.2f} "
            f"{r['mean_residual']:>8.3f} {r['peak_residual']:>8.2f} "
            f"{r['peak_torque_ratio']:>10.2f}  {verdict}"
        )
    print(
        "\nPPO-learnability correlation: not measured (needs short PPO runs of every skill; "
        "see the module docstring)."
    )
    path = save_results("plausibility", dataclasses.asdict(args), {"skills": rows})
    print(f"results: {path}")


if __name__ == "__main__":
    main()
