"""`mimic check`: what it prints beside the verdict (non-gating figures that fail, warnings)
and how `--save` treats names (checked before the program runs; built-ins are shadowed)."""

from __future__ import annotations

import json

from mimic_cli.main import main
from mimic_cli.report_text import format_unit_tests
from mimic_envs import references
from reference_gen import run_unit_tests

STAND = """
import numpy as np
DURATION = 1.0
CYCLIC = True
AERIAL = False
def base_position(phi):
    return (0.0, 0.0, 0.28)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = 0.022 - 0.28
    return np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.19, 0.142, z], [-0.19, -0.142, z]])
"""

# Bounces 40 times in 2 s on planted feet: passes C4, fails joint speed and dynamics (C7).
BOUNCE = """
import math
import numpy as np
DURATION = 2.0
CYCLIC = True
AERIAL = False
XY = np.array([[0.1934, 0.142], [0.1934, -0.142], [-0.1934, 0.142], [-0.1934, -0.142]])
def base_position(phi):
    return (0.0, 0.0, 0.28 - 0.08 * (0.5 - 0.5 * math.cos(2 * math.pi * 40 * phi)))
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = base_position(phi)[2]
    return [[p[0], p[1], 0.022 - z] for p in XY]
"""


def test_a_pass_under_c4_shows_the_failing_figures_it_does_not_gate_on(write_program, capsys):
    assert main(["check", write_program(BOUNCE), "--robot", "go2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("PASSED")
    speed = next(line for line in out.splitlines() if "[info] joint_speed" in line)
    assert "FL_calf_joint reaches 16.24 rad/s (limit 15.70)" in speed
    assert speed.endswith("(not gating under C4; --config C7 gates it)")
    dynamics = next(line for line in out.splitlines() if "[info] dynamic_plausibility" in line)
    assert "needs 3.7 x its torque limit" in dynamics and "615%" in dynamics
    assert "[info] foot_slip" not in out  # a figure that passes is not printed


def test_slip_figures_name_c6_and_torque_warnings_show_on_a_pass():
    ref = references.load("go2w", "FrontFlip")
    text = format_unit_tests(run_unit_tests(ref, "C4"))
    line = next(x for x in text.splitlines() if "[info] dynamic_plausibility" in x)
    assert "warning: needs 2.6 x RL_thigh_joint torque at frame 100: over the motor limit" in line
    report = {
        "passed": True,
        "config": "C0",
        "score": 0.0,
        "tests": {},
        "figures": {"wheel_slip": {"passed": False, "value": -0.25, "message": "FL slides"}},
    }
    assert "(not gating under C0; --config C6 gates it)" in format_unit_tests(report)


def test_save_says_not_saved_when_the_check_fails(write_program, capsys):
    floor = STAND.replace("z = 0.022 - 0.28", "z = -0.03 - 0.28")  # all four feet 5 cm deep
    assert main(["check", write_program(floor), "--robot", "go2", "--save", "Bad"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("FAILED") and "not saved: the reference failed its unit tests" in out
    assert references.find("go2", "Bad") is None


def test_save_refuses_a_taken_name_before_running_the_program(write_program, capsys):
    assert main(["check", write_program(STAND), "--robot", "go2", "--save", "Stand"]) == 0
    assert "saved" in capsys.readouterr().out
    # a program that cannot even run: the name is refused first, so it is never executed
    assert (
        main(["check", write_program("syntax error ("), "--robot", "go2", "--save", "Stand"]) == 2
    )
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "reference go2/Stand already exists" in captured.err
    assert "--overwrite to replace it" in captured.err


def test_a_name_that_differs_only_in_case_is_refused_before_the_program_runs(write_program, capsys):
    assert main(["check", write_program(STAND), "--robot", "go2", "--save", "Stand"]) == 0
    capsys.readouterr()
    args = ["check", write_program("syntax error ("), "--robot", "go2", "--save", "STAND"]
    assert main([*args, "--overwrite"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "'STAND' differs only in case from your reference go2/Stand" in captured.err


def test_a_built_in_name_is_shadowed_not_replaced(write_program, capsys):
    assert main(["check", write_program(STAND), "--robot", "go2", "--save", "Trot"]) == 2
    err = capsys.readouterr().err
    assert "the built-in reference go2/Trot already exists at " in err and "shadow it" in err
    assert "`mimic remove Trot --robot go2` brings it back" in err
    assert "replace" not in err
    assert (
        main(["check", write_program(STAND), "--robot", "go2", "--save", "Trot", "--overwrite"])
        == 0
    )
    assert references.find("go2", "Trot", source="user") is not None
    assert references.find("go2", "Trot", source="builtin") is not None  # still installed


def test_save_refuses_a_reserved_or_malformed_name_first(write_program, capsys):
    for name in ("Custom", "bad_name"):
        assert (
            main(["check", write_program("syntax error ("), "--robot", "go2", "--save", name]) == 2
        )
        captured = capsys.readouterr()
        assert captured.out == "" and "error: skill name" in captured.err


def test_overwrite_deletes_the_replaced_references_transcript_and_says_so(write_program, capsys):
    assert main(["check", write_program(STAND), "--robot", "go2", "--save", "Stand"]) == 0
    out = capsys.readouterr().out
    assert "deleted" not in out  # nothing was replaced
    path = references.find("go2", "Stand")
    transcript = path.with_name("Stand.transcript.json")
    transcript.write_text('{"prompt": "a generated trot"}')  # as `mimic generate` leaves it
    args = ["check", write_program(BOUNCE), "--robot", "go2", "--save", "Stand", "--overwrite"]
    assert main(args) == 0
    saved = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("saved"))
    assert saved.endswith("; deleted Stand.transcript.json (it described the replaced reference)")
    assert not transcript.exists()
    assert references.load("go2", "Stand").meta["program"] == BOUNCE


def test_json_names_the_saved_file_and_the_deleted_transcript(write_program, capsys):
    args = ["check", write_program(STAND), "--robot", "go2", "--save", "Stand", "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)  # stdout is the JSON alone
    path = references.find("go2", "Stand")
    assert first["saved"] == str(path) and first["deleted"] == []
    transcript = path.with_name("Stand.transcript.json")
    transcript.write_text('{"prompt": "a generated trot"}')  # as `mimic generate` leaves it
    assert main([*args, "--overwrite"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["saved"] == str(path) and again["deleted"] == [str(transcript)]
    assert not transcript.exists()


def test_json_says_why_nothing_was_saved_and_has_no_save_entries_without_save(
    write_program, capsys
):
    floor = STAND.replace("z = 0.022 - 0.28", "z = -0.03 - 0.28")  # all four feet 5 cm deep
    assert main(["check", write_program(floor), "--robot", "go2", "--save", "Bad", "--json"]) == 1
    failed = json.loads(capsys.readouterr().out)
    assert failed["saved"] is None and failed["deleted"] == []
    assert failed["not_saved"] == "the reference failed its unit tests"
    assert main(["check", write_program(STAND), "--robot", "go2", "--json"]) == 0
    assert not {"saved", "deleted"} & json.loads(capsys.readouterr().out).keys()
