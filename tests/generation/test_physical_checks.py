"""Contact flags, rolling wheels, slip, joint speed and dynamic plausibility (C6 / C7).

Planted programs: each fails exactly the check it is built to fail under C7 and passes C4.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs import references
from mimic_envs.robots import load as load_robot
from reference_gen import check_program, run_unit_tests
from reference_gen.agents.requests import coder_request, unit_test_context
from reference_gen.agents.unit_test_rules import contract_rules
from reference_gen.library import catalogue as library
from reference_gen.validation.settings import CONFIGS, PAPER_CONFIGS, UnitTestSettings
from reference_gen.validation.unit_tests import contact_flags, end_effector_clearance

HOVER = """
import math
import numpy as np
DURATION = 2.0
CYCLIC = True
AERIAL = True
def base_position(phi):
    return (0.0, 0.0, 0.45 + 0.01 * math.sin(2 * math.pi * phi))
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    return np.array([[0.19, 0.142, -0.18], [0.19, -0.142, -0.18],
                     [-0.19, 0.142, -0.18], [-0.19, -0.142, -0.18]])
"""

SHAKE = """
import math
import numpy as np
DURATION = 1.0
CYCLIC = True
AERIAL = False
H = 0.27
SHIFT = (-0.05, -0.05)  # base over the three standing feet
def base_position(phi):
    return (SHIFT[0], SHIFT[1], H)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    z = 0.022 - H
    feet = np.array([[0.19, 0.142, z], [0.19, -0.142, z], [-0.19, 0.142, z], [-0.19, -0.142, z]])
    feet[:, 0] -= SHIFT[0]
    feet[:, 1] -= SHIFT[1]
    feet[0] = [0.22, 0.142, -0.16 + 0.04 * math.sin(2 * math.pi * 16 * phi)]  # FL shakes, 16 Hz
    return feet
"""

GALLOP = """
import math
import numpy as np
DURATION = 0.4
CYCLIC = True
AERIAL = True
SPEED = 1.5
STRIDE = SPEED * DURATION
DUTY = 0.4
H = 0.27
R = 0.022
LIFT = 0.08
G = 9.81
NOMINAL = [(0.19, 0.142), (0.19, -0.142), (-0.19, 0.142), (-0.19, -0.142)]
TOUCHDOWN = (0.4, 0.3, 0.0, 0.1)  # FL FR RL RR: rotary gallop RL, RR, FR, FL, suspension
def stance_phase(leg, phi):
    s = (phi - TOUCHDOWN[leg]) % 1.0
    return s / DUTY if s < DUTY else None
def push(phi):
    # Each stance foot pushes with a sin^2 bump over its stance, leaning towards the base so
    # its moment about the base vanishes (the front feet brake, the rear ones drive).
    fx = fz = 0.0
    for leg in range(4):
        u = stance_phase(leg, phi)
        if u is None:
            continue
        load = math.sin(math.pi * u) ** 2
        dx = NOMINAL[leg][0] + STRIDE * DUTY * (0.5 - u)  # foot ahead of the base
        fx += -load * dx / H
        fz += load
    return fx, fz
N = 512
F = np.array([push(k / N) for k in range(N)])
SCALE = G / F[:, 1].mean()  # the feet carry the weight over the cycle
ACC = np.stack([SCALE * (F[:, 0] - F[:, 0].mean()), SCALE * F[:, 1] - G])
W = 2 * math.pi * np.fft.rfftfreq(N, d=DURATION / N)
C = np.fft.rfft(ACC, axis=1)
C[:, 1:] = -C[:, 1:] / W[1:] ** 2
C[:, 0] = 0.0
K = np.arange(C.shape[1])
def offset(phi):
    e = np.exp(2j * math.pi * K[1:] * phi)
    return 2 * (C[:, 1:] * e).real.sum(axis=1) / N  # periodic path of that acceleration
def base_position(phi):
    dx, dz = offset(phi)
    return (STRIDE * phi + dx, 0.0, H + dz)
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_world(leg, phi):
    since = phi - TOUCHDOWN[leg]
    step = math.floor(since)
    s = since - step
    hold = NOMINAL[leg][0] + STRIDE * (TOUCHDOWN[leg] + step + 0.5 * DUTY)
    if s < DUTY:
        return np.array([hold, NOMINAL[leg][1], R])
    u = (s - DUTY) / (1 - DUTY)
    x = hold + STRIDE * (0.5 - 0.5 * math.cos(math.pi * u))
    z = R + LIFT * math.sin(math.pi * u) ** 4  # low, fast skims after lift-off and before touch-down
    return np.array([x, NOMINAL[leg][1], z])
def foot_positions(phi):
    b = np.array(base_position(phi))
    return np.array([foot_world(k, phi) - b for k in range(4)])
"""

BOW = """
import math
import numpy as np
DURATION = 2.0
CYCLIC = True
AERIAL = False
R = 0.086
FEET = [(0.1934, 0.142), (0.1934, -0.142), (-0.1934, 0.142), (-0.1934, -0.142)]
def depth(phi):
    return 0.5 - 0.5 * math.cos(2 * math.pi * phi)  # 0 -> 1 -> 0
def base_position(phi):
    return (0.0, 0.0, 0.40 - 0.08 * depth(phi))
def base_orientation(phi):
    return (0.0, 0.35 * depth(phi), 0.0)  # nose down: the front is lowered
def rotation(roll, pitch, yaw):
    cp, sp = math.cos(pitch), math.sin(pitch)
    return np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
def foot_positions(phi):
    r = rotation(*base_orientation(phi))
    b = np.array(base_position(phi))
    return np.array([r.T @ (np.array([x, y, R]) - b) for x, y in FEET])  # wheels stay put
"""

SPIN = """
import math
import numpy as np
DURATION = 4.0
CYCLIC = False
AERIAL = False
R = 0.086
H = 0.40
def base_position(phi):
    return (0.0, 0.0, H)
def base_orientation(phi):
    return (0.0, 0.0, 2 * math.pi * (phi - math.sin(2 * math.pi * phi) / (2 * math.pi)))
def foot_positions(phi):
    z = R - H
    return np.array([[0.1934, 0.142, z], [0.1934, -0.142, z], [-0.1934, 0.142, z], [-0.1934, -0.142, z]])
"""

LOCKED = "\ndef wheel_velocities(phi):\n    return np.zeros(4)  # held still: the wheels skid as the calves tilt\n"


def failing(report) -> list[str]:
    return [name for name, t in report.tests.items() if not t.passed]


def test_hovering_go2_fails_only_dynamic_plausibility():
    assert check_program(HOVER, "go2").passed  # C4: aerial, height and joints in range
    report = check_program(HOVER, "go2", config="C7")
    assert failing(report) == ["dynamic_plausibility"]
    details = report.tests["dynamic_plausibility"].details
    assert details["mean_residual"] == pytest.approx(1.0, abs=0.02)  # its whole weight


def test_go2_shaking_a_foot_at_16_hz_fails_only_joint_speed():
    assert check_program(SHAKE, "go2").passed
    report = check_program(SHAKE, "go2", config="C7")
    assert failing(report) == ["joint_speed"]
    msg = report.tests["joint_speed"].message
    assert "FL_calf_joint" in msg and "limit 15.70" in msg and "frames" in msg
    assert report.tests["joint_speed"].details["peak_speed"] > 15.7


def test_skimming_gallop_duty_follows_the_true_swing_timing():
    """A rotary gallop (duty 0.4, then a suspension) whose swing feet skim within 1.5 cm of the
    ground at up to 2.6 m/s after lift-off and before touch-down.

    Height alone calls the skims stance (duty over 0.6, the suspension gone); the planted rule
    gives the true swing timing, frame by frame within a frame or two of each touch-down and
    lift-off. With the flags right, what the program still does wrong is the skim itself: a
    foot that fast that close to the ground scuffs it at the first tracking error, and that is
    ``foot_slip``'s to fail (it measures slides within the contact height, planted or not), so
    under C7 it fails ``foot_slip`` and nothing else. Its base is honest: it moves as the
    stance feet push it (loads leaning towards the base, braking in front and driving behind)
    and falls freely in the suspension, so ``dynamic_plausibility`` passes.
    """
    report = check_program(GALLOP, "go2")
    assert report.passed
    ref = report.reference
    spec = load_robot("go2")
    low = end_effector_clearance(ref, spec) <= 0.015
    assert np.all(low.mean(axis=0) > 0.6)  # height alone: the skims count as stance
    phase = np.linspace(0.0, 1.0, ref.num_frames)[:, None]
    true = (phase - np.array([0.4, 0.3, 0.0, 0.1])) % 1.0 < 0.4  # the program's stance windows
    np.testing.assert_allclose(ref.contacts.mean(axis=0), true.mean(axis=0), atol=0.05)
    assert (ref.contacts != true).sum(axis=0).max() <= 4  # a frame or two at each end
    np.testing.assert_array_equal(ref.contacts, contact_flags(ref, spec))
    c7 = check_program(GALLOP, "go2", config="C7")
    assert failing(c7) == ["foot_slip"], c7.summary()  # 15 cm skims within the contact band
    assert c7.tests["dynamic_plausibility"].details["mean_residual"] < 0.2


def test_rolling_wheel_speeds_are_derived_for_a_bow_and_a_spin(wheel_slip_mujoco):
    for source in (BOW, SPIN):
        report = check_program(source, "go2w", config="C6")
        assert report.passed, report.summary()
        ref = report.reference
        assert ref.meta["wheel_velocity_source"].startswith("derived")
        along, clearance = wheel_slip_mujoco(ref)
        low = clearance <= 0.015
        assert low.all()  # wheels down throughout
        assert (np.abs(along) * ref.dt).max() < 0.005  # < 5 mm per frame along the track
    bow = check_program(BOW, "go2w").reference
    assert np.abs(bow.wheel_vel).max() > 0.5  # the calves tilt: a wheel held still would skid


def test_c6_fails_skidding_wheels_that_c4_passes():
    source = BOW + LOCKED
    assert check_program(source, "go2w").passed
    report = check_program(source, "go2w", config="C6")
    assert failing(report) == ["wheel_slip"]
    assert report.tests["wheel_slip"].details["worst_slide_m"] > 0.04


def test_extra_figures_are_reported_under_every_configuration():
    for config in CONFIGS:
        report = check_program(BOW + LOCKED, "go2w", config=config)
        both = {**report.tests, **report.figures}
        assert {"foot_slip", "wheel_slip", "joint_speed", "dynamic_plausibility"} <= set(both)
        if config in PAPER_CONFIGS:
            assert report.passed  # the paper's configurations do not gate on them
            assert "wheel_slip" in report.summary() and "wheel_slip" not in report.summary(False)


@pytest.mark.parametrize("record", library.LIBRARY, ids=lambda r: f"{r.robot}-{r.skill}")
def test_builtin_library_passes_c7(record):
    ref = references.load(record.robot, record.skill)
    report = run_unit_tests(ref, "C7")
    assert report.passed, report.summary()
    np.testing.assert_array_equal(ref.contacts, contact_flags(ref))


def test_rules_text_follows_the_configuration_and_the_thresholds():
    spec = load_robot("go2w")
    for config in ("C0", "C1", "C2"):
        text = contract_rules(spec, config) + unit_test_context(spec, config)
        assert "Air time" not in text and "penetrat" not in text.lower()
    c3 = contract_rules(spec, "C3")
    assert "Air time" in c3 and "No penetration" not in c3
    c4 = contract_rules(spec, "C4")
    assert "No penetration" in c4 and "skidding" not in c4.lower()
    c7 = contract_rules(spec, "C7") + unit_test_context(spec, "C7")
    for word in ("No skidding", "Joint speeds", "Dynamics", "`dynamic_plausibility`"):
        assert word in c7
    loose = UnitTestSettings(max_slip_distance=0.05, max_mean_residual=0.5)
    text = contract_rules(spec, "C7", loose)
    assert "5 cm over one contact" in text and "0.50 x the robot's weight" in text
    system = coder_request("trot", spec, plan="plan", config="C0").system
    assert "Air time" not in system and "1.5 cm of the ground and it is planted" in system


STAND = """
import math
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

THROWN = """
import math
import numpy as np
DURATION = 0.3
CYCLIC = False
AERIAL = True
def base_position(phi):
    t = DURATION * phi
    return (0.8 * t, 0.0, 0.35 + 1.0 * t - 0.5 * 9.81 * t * t)  # free fall
def base_orientation(phi):
    return (0.0, 0.0, 0.0)
def foot_positions(phi):
    return np.array([[0.19, 0.142, -0.18], [0.19, -0.142, -0.18],
                     [-0.19, 0.142, -0.18], [-0.19, -0.142, -0.18]])
"""


def test_physics_anchors_of_the_residual():
    """Standing on four planted feet and a rigid ballistic flight need no outside force."""
    for source in (STAND, THROWN):
        report = check_program(source, "go2", config="C7")
        assert report.passed, report.summary()
        details = report.tests["dynamic_plausibility"].details
        assert details["peak_residual"] < 0.02


def test_cli_check_and_generate_accept_c7(tmp_path, capsys, monkeypatch):
    from mimic_cli.main import main

    monkeypatch.setenv("MIMIC_HOME", str(tmp_path / "home"))
    program = tmp_path / "hover.py"
    program.write_text(HOVER)
    assert main(["check", str(program), "--robot", "go2"]) == 0
    assert main(["check", str(program), "--robot", "go2", "--config", "C7"]) == 1
    assert "[FAIL] dynamic_plausibility" in capsys.readouterr().out
    args = ["generate", "trot", "--robot", "go2", "--backend", "offline", "--no-save"]
    assert main([*args, "--config", "C7"]) == 0
    assert "dynamic_plausibility" in capsys.readouterr().out
