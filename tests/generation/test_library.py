"""The built-in skill library: programs, shipped references, prompt matching, and each skill's
defining motion property measured on its reference arrays."""

from __future__ import annotations

import ast
import json
import math
import zipfile

import mujoco
import numpy as np
import pytest

from mimic_envs import references
from mimic_envs.ground import rotations
from mimic_envs.references import BUILTIN_DIR
from mimic_envs.robots import load as load_robot
from reference_gen import check_program, run_unit_tests
from reference_gen.library import build, matching
from reference_gen.library import catalogue as library
from reference_gen.validation.executor import default_frames
from reference_gen.validation.unit_tests import end_effector_clearance

RECORDS = library.list_skills()
IDS = [f"{r.robot}-{r.skill}" for r in RECORDS]
WHEEL_RADIUS = 0.086
WHEEL_OFFSET = 0.0508  # contact patch outboard of the wheel axle point (go2w.xml)
ROLLING = {"AerialCrossover", "ReverberatingYawPulse", "HandstandSkate", "WheelieRoll",
           "SpinTransition"}  # fmt: skip


@pytest.fixture(scope="module")
def shipped() -> dict[tuple[str, str], references.Reference]:
    """The shipped built-in references, by (robot, skill)."""
    return {
        (r.robot, r.skill): references.load_file(BUILTIN_DIR / r.robot / f"{r.skill}.npz")
        for r in RECORDS
    }


def ref_of(shipped, robot: str, skill: str) -> references.Reference:
    return shipped[(robot, skill)]


# --------------------------------------------------------------------------- helpers

PROPERTY_TESTS: dict[tuple[str, str], list[str]] = {}
"""(robot, skill) -> the names of the tests of this module that check the skill's defining
property; filled by :func:`defines_property` as the module is read."""


def defines_property(robot: str, skill: str):
    """Mark a test as checking the defining motion property of one built-in skill."""

    def mark(test):
        PROPERTY_TESTS.setdefault((robot, skill), []).append(test.__name__)
        return test

    return mark


def body_rotation(ref) -> np.ndarray:
    """Total rotation about the body axes (roll, pitch, yaw), integrated frame to frame."""
    q = ref.base_quat
    step = rotations.quat_mul(rotations.quat_conj(q[:-1]), q[1:])
    return rotations.quat_to_rotvec(step).sum(axis=0)


def yaw_unwrapped(ref) -> np.ndarray:
    return np.unwrap(rotations.quat_yaw(ref.base_quat))


def feet_in_base(ref) -> np.ndarray:
    """(T+1, 4, 3) end-effector points in the base frame."""
    q = np.repeat(ref.base_quat[:, None, :], 4, axis=1)
    return rotations.quat_rotate_inverse(q, ref.foot_pos - ref.base_pos[:, None, :])


def clearance(ref) -> np.ndarray:
    return end_effector_clearance(ref, load_robot(ref.robot))


def com_trajectory(ref) -> np.ndarray:
    """World centre of mass of the whole robot per frame (MuJoCo kinematics)."""
    spec = load_robot(ref.robot)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    out = np.empty((ref.num_frames, 3))
    for t in range(ref.num_frames):
        data.qpos[:] = spec.home_qpos
        data.qpos[:3] = ref.base_pos[t]
        data.qpos[3:7] = ref.base_quat[t]
        data.qpos[spec.leg_qpos_adr] = ref.joint_pos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out[t] = data.subtree_com[0]
    return out


def longest_flight(ref) -> np.ndarray:
    """Frame indices of the longest run with no end effector in contact."""
    idx = np.flatnonzero(~ref.contacts.any(axis=1))
    assert idx.size, "no aerial frames"
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    return max(runs, key=len)


def fitted_gravity(ref) -> float:
    """-2 x the quadratic coefficient of the centre of mass height over the longest flight."""
    run = longest_flight(ref)
    z = com_trajectory(ref)[run, 2]
    return float(-2.0 * np.polyfit(run * ref.dt, z, 2)[0])


def forward_speed(ref) -> float:
    return float(np.linalg.norm((ref.base_pos[-1] - ref.base_pos[0])[:2]) / ref.duration_s)


def assert_upright_at_rest(ref, spec) -> None:
    angle = float(rotations.quat_angle(ref.base_quat[-1], np.array([1.0, 0.0, 0.0, 0.0])))
    assert angle < 0.05, f"final orientation {angle:.3f} rad from upright"
    assert abs(ref.base_pos[-1, 2] - spec.standing_height) < 0.03
    assert ref.contacts[-1].all()
    assert np.abs(ref.base_lin_vel[-1]).max() < 0.05


# --------------------------------------------------------------------------- catalogue


def test_catalogue_covers_the_design_skills():
    names = {(r.robot, r.skill) for r in RECORDS}
    expected = {("go2", "Trot"), ("go2", "Bound")} | {
        ("go2w", s)
        for s in (
            "Trot",
            "FrontFlip",
            "SideFlip",
            "AerialCrossover",
            "ReverberatingYawPulse",
            "CrabDiagonalScuttle",
            "HandstandWalk",
            "HandstandSkate",
            "WheelieRoll",
            "SpinTransition",
        )
    }
    assert names == expected
    for r in RECORDS:
        assert r.path.is_file(), r.path
        assert r.program == f"{r.robot}_{library.snake_case(r.skill)}.py"
        assert r.tag in library.TAGS
        assert r.prompt and r.description and r.keywords
    assert [r.skill for r in library.list_skills("Go2")] == ["Trot", "Bound"]


@pytest.mark.parametrize("record", RECORDS, ids=IDS)
def test_program_imports_only_math_and_numpy(record):
    tree = ast.parse(library.load_program(record.robot, record.skill))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= {"math", "numpy"}


@pytest.mark.parametrize("record", RECORDS, ids=IDS)
def test_every_builtin_program_passes_check_program(record):
    report = check_program(library.load_program(record.robot, record.skill), record.robot)
    assert report.error is None, report.summary()
    assert report.passed and report.config == "C4", report.summary()
    ref = report.reference
    # the executor's default: one frame per env control step, at least 150
    assert ref.num_frames == default_frames(ref.duration_s, load_robot(record.robot))
    assert ref.aerial == record.aerial


# --------------------------------------------------------------------------- shipped files


@pytest.mark.parametrize("record", RECORDS, ids=IDS)
def test_shipped_file_loads_and_passes_the_unit_tests(record, shipped):
    ref = references.load(record.robot, record.skill)
    assert ref.source == str(BUILTIN_DIR / record.robot / f"{record.skill}.npz")
    report = run_unit_tests(ref)
    assert report.passed, report.summary()
    meta = ref.meta
    assert meta["prompt"] == record.prompt
    assert meta["generator"] == build.GENERATOR
    assert meta["created"] == build.BUILTIN_CREATED
    assert meta["program"] == library.load_program(record.robot, record.skill)
    assert meta["unit_tests"]["passed"] is True and meta["unit_tests"]["config"] == "C4"


def test_shipped_files_equal_a_fresh_compile():
    results = build.compile_library(check=True)
    stale = [(r.record.skill, r.status) for r in results if r.status != "ok"]
    assert not stale, f"rebuild with `python -m reference_gen.library`: {stale}"
    for r in results:
        assert build.reference_differences(r.reference, r.path, atol=1e-9) == []


def test_compiling_is_reproducible_and_skips_unchanged_files(tmp_path):
    first = build.compile_library(tmp_path / "a", ["FrontFlip", "Bound"])
    assert [r.status for r in first] == ["written", "written"]
    again = build.compile_library(tmp_path / "a", ["FrontFlip", "Bound"])
    assert [r.status for r in again] == ["unchanged", "unchanged"]
    build.compile_library(tmp_path / "b", ["FrontFlip", "Bound"])
    for rel in ("go2w/FrontFlip.npz", "go2/Bound.npz"):
        a, b = tmp_path / "a" / rel, tmp_path / "b" / rel
        with zipfile.ZipFile(a) as z:
            fixed_stamps = all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())
        if fixed_stamps:  # numpy >= 2 writes fixed zip timestamps: files are byte-identical
            assert a.read_bytes() == b.read_bytes()
        ra, rb = references.load_file(a), references.load_file(b)
        assert build.reference_differences(ra, b) == []
        assert ra.meta == rb.meta


def test_compile_refuses_a_failing_program(tmp_path, monkeypatch):
    bad = library.load_program("go2", "Trot").replace(
        "BASE_HEIGHT = 0.28", "BASE_HEIGHT = 0.95"
    )  # base above 2 x standing height, feet out of reach
    monkeypatch.setattr(build, "load_program", lambda robot, skill: bad)
    (result,) = build.compile_library(tmp_path, ["Bound"])
    assert result.status == "failed" and not result.passed
    assert not (tmp_path / "go2" / "Bound.npz").exists()


def test_cli_prints_a_table(tmp_path, capsys):
    assert build.main(["--skill", "WheelieRoll", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "WheelieRoll" in out and "yes" in out and "150" in out and "written" in out
    assert build.main(["--skill", "WheelieRoll", "--out", str(tmp_path), "--check"]) == 0
    assert build.main(["--skill", "NoSuchSkill"]) == 2


# --------------------------------------------------------------------------- prompt matching


@pytest.mark.parametrize("record", RECORDS, ids=IDS)
def test_canonical_prompt_and_name_match(record):
    assert matching.match_prompt(record.prompt, record.robot) is record
    assert matching.match_prompt(record.skill, record.robot) is record
    reworded = record.prompt.replace("the wheeled quadruped", "the robot") + ", please"
    assert matching.match_prompt(reworded, record.robot) is record


@pytest.mark.parametrize(
    ("prompt", "robot", "skill"),
    [
        (
            "the wheeled quadruped performs a full front flip and lands on all four wheels",
            "go2w",
            "FrontFlip",
        ),
        ("do a forward somersault", "go2w", "FrontFlip"),
        ("front-flip", "Go2W", "FrontFlip"),
        ("the robot flips sideways through 360 degrees", "go2w", "SideFlip"),
        ("barrel roll in the air", "go2w", "SideFlip"),
        ("trotting gait", "go2", "Trot"),
        ("the dog bounds forward with a flight phase", "go2", "Bound"),
        ("crab walk sideways", "go2w", "CrabDiagonalScuttle"),
        ("walk in a handstand on the front legs", "go2w", "HandstandWalk"),
        ("do a handstand and skate forward on the front wheels", "go2w", "HandstandSkate"),
        ("wheelie on the front wheels", "go2w", "WheelieRoll"),
        (
            "rolling forward at 0.5 m/s on the front wheels while the rear legs are raised and "
            "the torso is parallel to ground",
            "go2w",
            "WheelieRoll",
        ),
        ("a 360° spin on its wheels", "go2w", "SpinTransition"),
        ("damped yaw oscillation", "go2w", "ReverberatingYawPulse"),
        ("carve forward on the wheels and cross the legs over in mid air", "go2w",
         "AerialCrossover"),
    ],
)  # fmt: skip
def test_paraphrases_match(prompt, robot, skill):
    record = matching.match_prompt(prompt, robot)
    assert record is not None and record.skill == skill


@pytest.mark.parametrize(
    ("prompt", "robot"),
    [
        ("juggle three tennis balls while riding a unicycle", "go2w"),
        ("a backflip landing on four wheels", "go2w"),
        ("do a flip", "go2w"),  # ambiguous: front or side
        ("do a handstand", "go2w"),  # ambiguous: walk or skate
        ("front flip", "go2"),  # not a Go2 skill
        ("walk forward", "go2w"),
        ("", "go2w"),
        ("trot", "no-such-robot"),
    ],
)
def test_unknown_or_ambiguous_prompts_match_nothing(prompt, robot):
    assert matching.match_prompt(prompt, robot) is None


# --------------------------------------------------------------------------- no sliding


NON_ROLLING = [r for r in RECORDS if r.skill not in ROLLING]


@pytest.mark.parametrize("record", NON_ROLLING, ids=[f"{r.robot}-{r.skill}" for r in NON_ROLLING])
def test_stance_feet_do_not_slide(record, shipped):
    ref = ref_of(shipped, record.robot, record.skill)
    # horizontal displacement of each end effector, m per frame (T, 4)
    step = np.linalg.norm(np.diff(ref.foot_pos, axis=0)[..., :2], axis=-1)
    both = ref.contacts[1:] & ref.contacts[:-1]
    assert both.any()
    cl = clearance(ref)
    if ref.robot == "go2":  # a Go2-W wheel in contact may roll, its axle moving: see
        assert step[both].max() < 0.01  # test_wheels_on_the_ground_roll_without_slipping
        # Feet flat on the ground (not just within the 1.5 cm contact band) do not move at all.
        down = (cl[1:] <= 0.002) & (cl[:-1] <= 0.002)
        assert step[down].max() < 1e-3
    if ref.robot == "go2w":  # legged skills walk on their wheels, rolling only to cancel the
        assert ref.meta["wheel_velocity_source"].startswith("derived")  # calves' tilt
        assert np.all(ref.wheel_vel[cl > 0.015] == 0.0)  # wheels in the air are still


GO2W = [r for r in RECORDS if r.robot == "go2w"]


def calf_spin_about_axle(ref) -> np.ndarray:
    """(T, 4) angular velocity of each calf about its wheel axle between keyframes, rad/s
    (MuJoCo kinematics): the wheel joint turns relative to it."""
    spec = load_robot(ref.robot)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    ids = [model.body(b).id for b in spec.calf_bodies]
    quats = np.empty((ref.num_frames, 4, 4))
    for t in range(ref.num_frames):
        data.qpos[:] = spec.home_qpos
        data.qpos[:3], data.qpos[3:7] = ref.base_pos[t], ref.base_quat[t]
        data.qpos[spec.leg_qpos_adr] = ref.joint_pos[t]
        mujoco.mj_kinematics(model, data)
        quats[t] = data.xquat[ids]
    step = rotations.quat_mul(rotations.quat_conj(quats[:-1]), quats[1:])
    return rotations.quat_to_rotvec(step)[..., 1] / ref.dt  # calf frame y: the wheel axle


# Programs that drive their wheels themselves; the others leave the wheel speeds to the
# executor (test_wheels_on_the_ground_roll_without_slipping checks both).
DRIVEN = [r for r in GO2W if r.skill in ROLLING and "def wheel_velocities" in r.path.read_text()]


@pytest.mark.parametrize("record", DRIVEN, ids=[r.skill for r in DRIVEN])
def test_wheels_on_the_ground_spin_at_ground_speed(record, shipped):
    """A wheel touching the ground spins (wheel joint rate + its calf's rate about the axle)
    at (contact-point speed along its rolling direction) / radius; positive wheel velocity
    rolls forward (checked in MuJoCo, see the programs)."""
    ref = ref_of(shipped, record.robot, record.skill)
    q = np.repeat(ref.base_quat[:, None, :], 4, axis=1)
    axle = rotations.quat_rotate(q, np.array([0.0, 1.0, 0.0]))  # wheel axles: base y
    side = np.array([1.0, -1.0, 1.0, -1.0])[None, :, None]
    patch = ref.foot_pos + side * WHEEL_OFFSET * axle
    rolling_dir = np.cross(axle, np.array([0.0, 0.0, 1.0]))
    rolling_dir /= np.linalg.norm(rolling_dir, axis=-1, keepdims=True)
    v = np.diff(patch, axis=0) / ref.dt
    v_roll = np.sum(v * 0.5 * (rolling_dir[1:] + rolling_dir[:-1]), axis=-1)
    spin = 0.5 * (ref.wheel_vel[1:] + ref.wheel_vel[:-1]) + calf_spin_about_axle(ref)
    cl = clearance(ref)
    down = (cl[1:] <= 0.002) & (cl[:-1] <= 0.002)
    assert down.any()
    assert np.abs(v_roll - spin * WHEEL_RADIUS)[down].max() < 0.03


@pytest.mark.parametrize("record", GO2W, ids=[r.skill for r in GO2W])
def test_wheels_on_the_ground_roll_without_slipping(record, shipped, wheel_slip_mujoco):
    """A wheel near the ground rolls: its lowest point does not slide along the rolling
    direction by more than 5 mm per frame (MuJoCo's point Jacobian at the simulated tyre, 5.08 cm
    outboard of the axle site; calf tilt and wheel spin included)."""
    ref = ref_of(shipped, record.robot, record.skill)
    along, cl = wheel_slip_mujoco(ref)
    low = cl <= 0.015
    assert low.any()
    assert (np.abs(along) * ref.dt)[low].max() < 0.005


# --------------------------------------------------------------------------- defining motions


def _diagonal_gait(ref):
    c = ref.contacts
    fl, fr, rl, rr = c.T
    assert np.array_equal(fl, rr) and np.array_equal(fr, rl)  # diagonal pairs move together
    both_pairs = np.mean(fl & fr)  # the two pairs overlap only at the exchanges
    assert both_pairs < 0.15
    assert np.all(fl | fr)  # one pair always down
    duty = c.mean(axis=0)
    assert np.all(np.abs(duty - 0.5) < 0.1), duty
    return duty


@defines_property("go2", "Trot")
def test_go2_trot_alternates_diagonal_pairs_at_half_duty(shipped):
    ref = ref_of(shipped, "go2", "Trot")
    _diagonal_gait(ref)
    assert ref.cyclic
    assert forward_speed(ref) == pytest.approx(0.6, abs=0.02)
    assert abs(ref.base_pos[-1, 1] - ref.base_pos[0, 1]) < 1e-6


@defines_property("go2w", "Trot")
def test_go2w_trot_walks_on_locked_wheels(shipped):
    ref = ref_of(shipped, "go2w", "Trot")
    _diagonal_gait(ref)
    assert forward_speed(ref) == pytest.approx(0.5, abs=0.02)
    assert np.all(ref.wheel_vel[~ref.contacts] == 0.0)  # swing wheels still; stance ones roll


@defines_property("go2", "Bound")
def test_go2_bound_front_then_rear_then_flight(shipped):
    ref = ref_of(shipped, "go2", "Bound")
    fl, fr, rl, rr = ref.contacts.T
    assert np.array_equal(fl, fr) and np.array_equal(rl, rr)  # pairs in phase
    front_only = np.mean(fl & ~rl)
    rear_only = np.mean(rl & ~fl)
    assert front_only > 0.2 and rear_only > 0.2 and np.mean(fl & rl) < 0.1  # out of phase
    # The front pair lands first: after the flight, the first contact is a front one.
    air = longest_flight(ref)
    after = (air[-1] + 1) % (ref.num_frames - 1)
    assert fl[after] and not rl[after]
    assert np.mean(~ref.contacts.any(axis=1)) > 0.15  # aerial frames in every cycle
    z = ref.base_pos[:, 2]
    assert z.max() - z.min() > 0.04  # pronounced vertical oscillation
    assert fitted_gravity(ref) == pytest.approx(9.81, rel=0.03)  # free fall
    assert forward_speed(ref) == pytest.approx(1.0, abs=0.02)


def _flip(ref, axis: int):
    spec = load_robot(ref.robot)
    total = body_rotation(ref)
    assert total[axis] == pytest.approx(2.0 * math.pi, rel=0.05)
    others = np.delete(total, axis)
    assert np.abs(others).max() < 0.05
    step = rotations.quat_angle(ref.base_quat[:-1], ref.base_quat[1:])
    assert step.max() < 0.3  # consecutive keyframes: the slerp goes the right way
    assert_upright_at_rest(ref, spec)
    run = longest_flight(ref)
    flight_time = len(run) * ref.dt
    assert flight_time > 0.4
    # Free fall: the centre of mass height is a parabola with g, and the flight time matches
    # the apex height.
    assert fitted_gravity(ref) == pytest.approx(9.81, rel=0.05)
    com = com_trajectory(ref)[run, 2]
    g = 9.81
    expected = math.sqrt(2 * (com.max() - com[0]) / g) + math.sqrt(2 * (com.max() - com[-1]) / g)
    assert flight_time == pytest.approx(expected, rel=0.1)
    assert ref.base_pos[:, 2].max() <= 2 * spec.standing_height
    return run


@defines_property("go2w", "FrontFlip")
def test_front_flip_turns_a_full_forward_pitch_and_lands_upright(shipped):
    ref = ref_of(shipped, "go2w", "FrontFlip")
    run = _flip(ref, axis=1)
    # forward = nose down first: positive pitch rate about the body's y axis
    q = ref.base_quat[run]
    rate = rotations.quat_to_rotvec(rotations.quat_mul(rotations.quat_conj(q[:-1]), q[1:]))
    assert np.all(rate[:, 1] > 0)
    assert ref.base_pos[-1, 0] - ref.base_pos[0, 0] > 0.3  # travels forward


@defines_property("go2w", "SideFlip")
def test_side_flip_turns_a_full_roll_and_lands_upright(shipped):
    ref = ref_of(shipped, "go2w", "SideFlip")
    _flip(ref, axis=0)


@defines_property("go2w", "CrabDiagonalScuttle")
def test_crab_travels_perpendicular_to_its_body_axis(shipped):
    ref = ref_of(shipped, "go2w", "CrabDiagonalScuttle")
    travel = (ref.base_pos[-1] - ref.base_pos[0])[:2]
    body_x = rotations.quat_rotate(ref.base_quat, np.array([1.0, 0.0, 0.0]))[:, :2]
    cos = np.abs(body_x @ travel) / np.linalg.norm(body_x, axis=1) / np.linalg.norm(travel)
    angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    assert np.all(np.abs(angle - 90.0) < 20.0), angle.min()
    # ... diagonally in the world, with the heading held
    assert abs(math.degrees(math.atan2(travel[1], travel[0])) - 45.0) < 10.0
    assert np.ptp(yaw_unwrapped(ref)) < 1e-6
    assert forward_speed(ref) > 0.2
    # front and rear legs sweep in opposition: on each side they are never both in swing
    feet = feet_in_base(ref)
    for front, rear in ((0, 2), (1, 3)):
        assert np.all(ref.contacts[:, front] | ref.contacts[:, rear])
        vy = np.diff(feet[:, [front, rear], 1], axis=0)
        assert np.mean(np.sign(vy[:, 0]) != np.sign(vy[:, 1])) > 0.6


@defines_property("go2w", "ReverberatingYawPulse")
def test_yaw_pulse_rings_down_in_place(shipped):
    ref = ref_of(shipped, "go2w", "ReverberatingYawPulse")
    yaw = yaw_unwrapped(ref)
    ext = [i for i in range(1, len(yaw) - 1) if (yaw[i] - yaw[i - 1]) * (yaw[i + 1] - yaw[i]) < 0]
    amps = np.abs(yaw[ext])
    assert len(amps) >= 6
    assert np.all(np.diff(amps) < 0), amps  # every swing smaller than the one before
    assert amps[0] > 0.3 and amps[-1] < 0.1 * amps[0]
    assert np.all(np.sign(yaw[ext][1:]) != np.sign(yaw[ext][:-1]))  # back and forth
    assert np.linalg.norm(ref.base_pos[:, :2], axis=1).max() < 1e-6  # on the spot
    assert ref.contacts.all()  # on all four wheels
    assert np.abs(ref.wheel_vel).max() > 3.0  # the wheels drive it


@defines_property("go2w", "HandstandWalk")
def test_handstand_walk_steps_on_the_front_legs_at_0_4(shipped):
    ref = ref_of(shipped, "go2w", "HandstandWalk")
    assert not ref.contacts[:, 2:].any()  # rear feet never down
    pitch = rotations.quat_to_euler(ref.base_quat)[:, 1]
    assert pitch.min() > 0.8  # nose down
    assert forward_speed(ref) == pytest.approx(0.4, abs=0.02)
    fl, fr = ref.contacts[:, 0], ref.contacts[:, 1]
    assert (~fl).any() and (~fr).any() and np.all(fl | fr)  # alternate steps, one foot down
    assert np.all(ref.wheel_vel[:, 2:] == 0.0)  # the raised rear wheels are still


def _front_wheel_roll(ref, speed: float):
    assert not ref.contacts[:, 2:].any()
    assert ref.contacts[:, :2].all()
    assert forward_speed(ref) == pytest.approx(speed, abs=0.02)
    assert ref.wheel_vel[:, :2] == pytest.approx(speed / WHEEL_RADIUS, rel=0.02)
    assert np.all(ref.wheel_vel[:, 2:] == 0.0)


@defines_property("go2w", "HandstandSkate")
def test_handstand_skate_rolls_on_the_front_wheels(shipped):
    ref = ref_of(shipped, "go2w", "HandstandSkate")
    _front_wheel_roll(ref, 0.4)
    assert rotations.quat_to_euler(ref.base_quat)[:, 1].min() > 0.8


@defines_property("go2w", "WheelieRoll")
def test_wheelie_rolls_level_on_the_front_wheels_at_0_5(shipped):
    ref = ref_of(shipped, "go2w", "WheelieRoll")
    _front_wheel_roll(ref, 0.5)
    rpy = rotations.quat_to_euler(ref.base_quat)
    assert np.abs(rpy[:, :2]).max() < 0.05  # torso parallel to the ground
    assert clearance(ref)[:, 2:].min() > 0.1  # rear legs raised


@defines_property("go2w", "SpinTransition")
def test_spin_transition_spins_on_four_then_on_the_front_wheels(shipped):
    """The paper: "spins in place on all 4 legs and slowly transitions to spinning on its 2
    front legs"."""
    ref = ref_of(shipped, "go2w", "SpinTransition")
    yaw = yaw_unwrapped(ref)
    assert yaw[-1] - yaw[0] >= 2.0 * math.pi  # at least one full turn ...
    assert np.all(np.diff(yaw) >= -1e-9)  # ... one way round
    assert np.linalg.norm(ref.base_pos[:, :2] - ref.base_pos[0, :2], axis=1).max() < 0.1
    turned = np.diff(yaw)
    four = ref.contacts[1:].all(axis=1) & ref.contacts[:-1].all(axis=1)
    assert turned[four].sum() > math.pi  # half a turn and more on four wheels
    # The last quarter: on the front wheels only, rear end effectors >= 5 cm up, still turning
    last = np.arange(ref.num_frames) >= 0.75 * (ref.num_frames - 1)
    assert ref.contacts[last, :2].all() and not ref.contacts[last, 2:].any()
    assert clearance(ref)[last, 2:].min() >= 0.05
    assert turned[last[1:]].sum() > 2.0
    left, right = ref.wheel_vel[last, 0], ref.wheel_vel[last, 1]
    assert np.all(left < -4.0) and np.all(right > 4.0)  # skid steering to the left
    # ... balanced: the centre of mass over the front wheels' contact line
    com = com_trajectory(ref)[last]
    q = np.repeat(ref.base_quat[last][:, None, :], 2, axis=1)
    front = ref.foot_pos[last, :2]
    com_b = rotations.quat_rotate_inverse(ref.base_quat[last], com - ref.base_pos[last])
    front_b = rotations.quat_rotate_inverse(q, front - ref.base_pos[last][:, None, :])
    assert np.abs(com_b[:, 0] - front_b[:, :, 0].mean(axis=1)).max() < 0.01
    # The transition happens while spinning: the rear legs leave the ground at speed.
    lift = int(np.flatnonzero(~ref.contacts[:, 2])[0])
    assert turned[lift - 1] / ref.dt > 2.0


@defines_property("go2w", "AerialCrossover")
def test_aerial_crossover_rolls_and_crosses_diagonal_pairs(shipped):
    ref = ref_of(shipped, "go2w", "AerialCrossover")
    assert np.all(ref.wheel_vel[ref.contacts] > 5.0)  # rolling forward
    assert forward_speed(ref) > 0.8
    c = ref.contacts
    assert np.all(c.sum(axis=1) >= 2)
    feet_y = feet_in_base(ref)[:, :, 1]
    side = np.array([1.0, -1.0, 1.0, -1.0])
    for pair in ((0, 3), (1, 2)):
        lifted = ~c[:, pair[0]] & ~c[:, pair[1]]
        assert lifted.any()
        others = [k for k in range(4) if k not in pair]
        assert c[lifted][:, others].all()  # the other diagonal pair rolls on
        for k in pair:  # each lifted foot crosses the body's midline
            assert np.any(side[k] * feet_y[lifted, k] < -0.02)
    yaw = yaw_unwrapped(ref)
    assert np.ptp(yaw) > 0.3  # carving


def test_every_skill_has_a_defining_property_test():
    catalogued = {(r.robot, r.skill) for r in RECORDS}
    assert catalogued - PROPERTY_TESTS.keys() == set(), "skills without a property test"
    assert PROPERTY_TESTS.keys() - catalogued == set(), "property tests of unknown skills"


def test_meta_is_json_serialisable_and_stable(shipped, tmp_path):
    """Every shipped meta survives a JSON round trip unchanged, and a fresh compile writes the
    same meta again (no clock, path or machine in it: the build stays reproducible)."""
    for ref in shipped.values():
        text = json.dumps(ref.meta, sort_keys=True)
        assert "mimicagent builtin library" in text
        assert json.loads(text) == ref.meta
    fresh = build.compile_library(tmp_path, ["Bound", "FrontFlip"])
    for result in fresh:
        again = references.load_file(result.path)
        assert again.meta == ref_of(shipped, result.record.robot, result.record.skill).meta


# The generic helpers the programs repeat (each program is self-contained), with the number of
# deliberately different versions of each; skill-specific functions that happen to share a name
# (``foothold_x`` of a trot and of a bound) are not listed and may differ.
SHARED_HELPERS = {
    "rotation": 1,
    "hermite": 1,
    "smooth": 2,  # cosine ease (gaits) and quintic ease (flips, spins)
    "world_to_base": 2,  # by phase, and by time in the flips
}


def _helper_versions(name: str) -> dict[str, list[str]]:
    """A helper's code (without its docstring) -> the programs that define it that way."""
    found: dict[str, list[str]] = {}
    for r in RECORDS:
        for node in ast.parse(library.load_program(r.robot, r.skill)).body:
            if isinstance(node, ast.FunctionDef) and node.name == name:
                body = node.body[1:] if ast.get_docstring(node) is not None else node.body
                code = ast.dump(node.args) + ast.dump(ast.Module(body=body, type_ignores=[]))
                found.setdefault(code, []).append(f"{r.robot}/{r.skill}")
    return found


@pytest.mark.parametrize("name", sorted(SHARED_HELPERS))
def test_repeated_program_helpers_stay_identical(name):
    versions = _helper_versions(name)
    assert sum(len(v) for v in versions.values()) >= 2, f"{name} is no longer shared"
    assert len(versions) == SHARED_HELPERS[name], (
        f"copies of {name} drifted apart: {list(versions.values())}"
    )
