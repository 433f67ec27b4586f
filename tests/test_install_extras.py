"""A missing module of an optional extra is one line naming the extra, before any work.

The modules are hidden with ``sys.modules[name] = None`` (what an install without them looks
like to ``import`` and ``importlib.util.find_spec``), so one environment tests them all.
"""

from __future__ import annotations

import sys

import pytest

from mimic_cli.main import main
from mimic_envs.extras import TRAIN_INSTALL, require_modules

TRAIN_HINT = f"run `{TRAIN_INSTALL}`"
RENDER_HINT = "run `pip install 'mimicagent[render]'`"


def hide(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ")
    assert captured.out == "", "the check runs before the command prints anything"
    return err


def test_require_modules_names_every_missing_module(monkeypatch):
    hide(monkeypatch, "torch", "stable_baselines3")
    require_modules("x", ["json"])  # installed: nothing happens
    with pytest.raises(ImportError) as one:
        require_modules("trainer 'sb3-ppo'", ["json", "torch"])
    assert str(one.value) == f"trainer 'sb3-ppo' needs torch, which is not installed; {TRAIN_HINT}"
    with pytest.raises(ImportError, match=r"needs torch and stable_baselines3, which are not"):
        require_modules("x", ["torch", "stable_baselines3"])


def test_train_without_torch_names_the_train_extra(monkeypatch, tmp_path, capsys):
    hide(monkeypatch, "torch")
    out = tmp_path / "run"
    assert main(["train", "MimicGo2-Trot-v0", "--steps", "64", "--out", str(out)]) == 2
    assert one_error_line(capsys) == (
        f"error: trainer 'sb3-ppo' needs torch, which is not installed; {TRAIN_HINT}"
    )
    assert not out.exists()


def test_train_without_stable_baselines3_names_the_train_extra(monkeypatch, tmp_path, capsys):
    pytest.importorskip("torch")
    hide(monkeypatch, "stable_baselines3")
    out = tmp_path / "run"
    args = ["train", "MimicGo2-Trot-v0", "--steps", "64", "--out", str(out), "--device", "cpu"]
    assert main(args) == 2
    assert one_error_line(capsys) == (
        f"error: trainer 'sb3-ppo' needs stable_baselines3, which is not installed; {TRAIN_HINT}"
    )
    assert not out.exists()


def test_loading_an_sb3_policy_without_stable_baselines3_names_the_train_extra(
    monkeypatch, tmp_path
):
    from mimic_envs.trainers.sb3_ppo import SB3PPOTrainer

    hide(monkeypatch, "stable_baselines3")
    with pytest.raises(ImportError, match=r"^an sb3-ppo policy needs stable_baselines3, which"):
        SB3PPOTrainer().load_policy(tmp_path)  # before the folder is read


def test_device_problem_without_torch(monkeypatch):
    from mimic_envs.trainers.base import device_problem

    hide(monkeypatch, "torch")
    assert device_problem("auto") is None  # SB3's own choice: no torch needed to accept it
    with pytest.raises(ImportError, match=r"^device 'cuda' needs torch, which is not installed"):
        device_problem("cuda")


@pytest.mark.parametrize(
    "video, hidden, missing",
    [
        ("v.mp4", ("imageio", "imageio_ffmpeg"), "imageio and imageio_ffmpeg, which are"),
        ("v.mp4", ("imageio_ffmpeg",), "imageio_ffmpeg, which is"),
        ("v.gif", ("imageio",), "imageio, which is"),
    ],
)
def test_eval_video_checks_the_writer_before_evaluating(
    video, hidden, missing, monkeypatch, tmp_path, capsys
):
    hide(monkeypatch, *hidden)
    path = tmp_path / video
    policy = tmp_path / "no_such_run"  # the writer is checked first: no policy is loaded
    args = ["eval", "MimicGo2-Trot-v0", "--policy", str(policy), "--video", str(path)]
    assert main(args) == 2
    assert one_error_line(capsys) == (
        f"error: --video {path} needs {missing} not installed; {RENDER_HINT}"
    )


def test_eval_video_of_a_gif_needs_no_ffmpeg(monkeypatch, tmp_path, capsys):
    pytest.importorskip("imageio")
    hide(monkeypatch, "imageio_ffmpeg")
    args = ["eval", "MimicGo2-Trot-v0", "--policy", str(tmp_path / "nope"), "--video", "v.gif"]
    assert main(args) == 2
    assert "policy folder not found" in one_error_line(capsys)


def test_render_checks_the_writer_before_drawing(monkeypatch, tmp_path, capsys):
    hide(monkeypatch, "imageio_ffmpeg")
    path = tmp_path / "t.mp4"
    assert main(["render", "Trot", "--robot", "go2", "-o", str(path), "--no-progress"]) == 2
    assert one_error_line(capsys) == (
        f"error: -o {path} needs imageio_ffmpeg, which is not installed; {RENDER_HINT}"
    )
    assert not path.exists()


def test_eureka_without_tqdm_stops_before_its_banner(monkeypatch, tmp_path, capsys):
    hide(monkeypatch, "tqdm")
    out = tmp_path / "eureka"
    args = ["eureka", "Trot", "--robot", "go2w", "--backend", "offline", "--out", str(out)]
    assert main(args) == 2
    assert one_error_line(capsys) == (
        f"error: mimic eureka needs tqdm, which is not installed; {TRAIN_HINT}"
    )
    assert not out.exists()


def test_eureka_without_progress_bars_needs_no_tqdm(monkeypatch):
    from mimic_cli.commands.eureka import check_extras

    pytest.importorskip("stable_baselines3")
    hide(monkeypatch, "tqdm")
    check_extras(progress=False)


def test_demo_names_both_extras_before_step_1(monkeypatch, tmp_path, capsys, isolated_mimic_home):
    hide(monkeypatch, "stable_baselines3", "imageio")
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--no-progress"]) == 2
    assert one_error_line(capsys) == (
        "error: mimic demo needs stable_baselines3 and imageio, which are not installed; run "
        "`pip install torch==2.13.0 && pip install 'mimicagent[train,render]'`"
    )
    assert not out.exists()
    assert not any(isolated_mimic_home.iterdir()), "no reference saved into the registry"
