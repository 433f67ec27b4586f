"""Resources of an evaluation and of its video: the env closed when the policy raises, the
frames streamed to the writer instead of held, no GL context or temporary file left behind
by a failed write."""

from __future__ import annotations

import time
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs import evaluation, video
from mimic_envs.envs import rendering
from mimic_envs.envs.config import RenderConfig
from mimic_envs.evaluation import ZeroPolicy, evaluate_policy

SHORT = {"termination__episode_length_s": 0.2}  # 10 control steps at 50 Hz


class _FailsAtStep6:
    obs_mode = "teacher"

    def __init__(self) -> None:
        self.steps = 0

    def act(self, obs):
        self.steps += 1
        if self.steps == 6:
            raise RuntimeError("policy blew up")
        return np.zeros(12, np.float32)


def _spy_on_make(monkeypatch) -> list:
    made = []
    real = gym.make

    def make(*args, **kwargs):
        env = real(*args, **kwargs)
        made.append(env)
        return env

    monkeypatch.setattr(evaluation.gym, "make", make)
    return made


@pytest.mark.parametrize("with_video", [False, True])
def test_a_policy_that_raises_leaves_the_nominal_env_closed(monkeypatch, tmp_path, with_video):
    made = _spy_on_make(monkeypatch)
    out = tmp_path / "eval.mp4" if with_video else None
    with pytest.raises(RuntimeError, match="policy blew up"):
        evaluate_policy("MimicGo2-Trot-v0", _FailsAtStep6(), episodes=1, robustness_episodes=0,
                        env_kwargs={"render__width": 64, "render__height": 48}, video=out)  # fmt: skip
    assert len(made) == 1
    assert made[0].unwrapped.core.closed
    assert not with_video or not any(tmp_path.iterdir())


class _FakeRenderer:
    """A GhostRenderer stand-in that needs no GL and records its life."""

    live: ClassVar[list] = []
    drawn: ClassVar[int] = 0

    def __init__(self, model, cfg, base_body) -> None:
        self.cfg = cfg
        _FakeRenderer.live.append(self)

    @property
    def fovy(self) -> float:
        return 45.0

    def render(self, data, ghost, *, lookat=None, distance=None) -> np.ndarray:
        _FakeRenderer.drawn += 1
        return np.zeros((self.cfg.height, self.cfg.width, 3), np.uint8)

    def close(self) -> None:
        _FakeRenderer.live.remove(self)


@pytest.fixture
def fake_renderer(monkeypatch):
    _FakeRenderer.live, _FakeRenderer.drawn = [], 0
    monkeypatch.setattr(rendering, "GhostRenderer", _FakeRenderer)
    return _FakeRenderer


def _go2_states(n: int = 5):
    from mimic_envs.robots import load

    spec = load("go2")
    model = spec.compile_model()
    qpos = np.tile(np.asarray(spec.home_qpos), (n, 1))
    return model, model.body(spec.base_body).id, qpos


def test_render_states_frees_its_renderer_when_framing_fails(monkeypatch, fake_renderer):
    def broken(*args, **kwargs):
        raise FloatingPointError("cannot frame")

    monkeypatch.setattr(rendering, "frame_motion", broken)
    model, base, qpos = _go2_states()
    with pytest.raises(FloatingPointError):
        video.render_states(model, base, qpos, 0.02, RenderConfig(width=32, height=24))
    assert fake_renderer.live == []


def test_draw_states_frees_its_renderer_when_closed_unfinished(fake_renderer):
    model, base, qpos = _go2_states()
    frames = video.draw_states(model, base, qpos, 0.02, RenderConfig(width=32, height=24))
    assert next(frames).shape == (24, 32, 3)
    assert len(fake_renderer.live) == 1
    frames.close()
    assert fake_renderer.live == []


def test_a_failed_write_rollout_frees_its_renderer(monkeypatch, tmp_path, fake_renderer):
    import imageio.v2 as imageio

    class Broken:
        def __init__(self, *args, **kwargs) -> None:
            self.appended = 0

        def append_data(self, frame) -> None:
            self.appended += 1
            if self.appended == 2:
                raise OSError("disk full")

        def close(self) -> None: ...

    monkeypatch.setattr(imageio, "get_writer", Broken)
    model, base, qpos = _go2_states()
    rollout = video.Rollout(qpos, qpos.copy(), 0.02, None)
    with pytest.raises(OSError, match="disk full"):
        video.write_rollout(rollout, model, base, tmp_path / "r.mp4", RenderConfig(32, 24))
    assert fake_renderer.live == []
    assert fake_renderer.drawn == 2  # stopped at the failure, not drawn to the end
    assert not any(tmp_path.iterdir())


def _settled_listing(folder, seconds: float = 1.5) -> list[str]:
    """The folder's names once a stray ffmpeg has had time to (re)create its file."""
    time.sleep(seconds)
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("good_frames", [1, 3])
def test_a_failed_mp4_write_leaves_no_temporary_file(tmp_path, good_frames):
    frames = [np.zeros((48, 64, 3), np.uint8)] * good_frames + [np.zeros((10, 10, 3), np.uint8)]
    with pytest.raises(ValueError):
        video.write_video(frames, tmp_path / "bad.mp4", fps=10)
    assert _settled_listing(tmp_path) == []


def test_an_interrupted_mp4_write_leaves_no_temporary_file(monkeypatch, tmp_path):
    """Ctrl-C while ffmpeg encodes: the encoder is stopped before its file is removed."""
    import imageio.v2 as imageio

    real_get_writer = imageio.get_writer

    def get_writer(*args, **kwargs):
        writer = real_get_writer(*args, **kwargs)
        append, calls = writer.append_data, []

        def append_data(frame, *a, **k):
            calls.append(1)
            if len(calls) == 3:
                raise KeyboardInterrupt
            return append(frame, *a, **k)

        writer.append_data = append_data
        return writer

    monkeypatch.setattr(imageio, "get_writer", get_writer)
    frames = (np.zeros((48, 64, 3), np.uint8) for _ in range(5))  # streamed, not listed
    with pytest.raises(KeyboardInterrupt):
        video.write_video(frames, tmp_path / "cut.mp4", fps=10)
    assert _settled_listing(tmp_path) == []


def test_evaluation_video_streams_one_frame_per_step_to_the_writer(monkeypatch, tmp_path):
    """Each frame reaches the writer as it is drawn: never the whole episode in memory."""
    import imageio.v2 as imageio

    events: list[str] = []
    real_render, real_get_writer = rendering.GhostRenderer.render, imageio.get_writer

    def render(self, *args, **kwargs):
        events.append("draw")
        return real_render(self, *args, **kwargs)

    def get_writer(*args, **kwargs):
        writer = real_get_writer(*args, **kwargs)
        append = writer.append_data

        def append_data(frame, *a, **k):
            events.append("write")
            return append(frame, *a, **k)

        writer.append_data = append_data
        return writer

    monkeypatch.setattr(rendering.GhostRenderer, "render", render)
    monkeypatch.setattr(imageio, "get_writer", get_writer)
    out = tmp_path / "eval.mp4"
    kwargs = {**SHORT, "render__width": 96, "render__height": 64}
    figures = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1,
                              robustness_episodes=0, env_kwargs=kwargs, video=out)  # fmt: skip
    assert figures["video"] == str(out)
    steps = round(figures["episode_length_s"] / 0.02)
    assert events == ["draw", "write"] * steps
    reader = imageio.get_reader(out)
    try:
        assert reader.get_meta_data()["fps"] == pytest.approx(50.0)
        shapes = {frame.shape for frame in reader}
    finally:
        reader.close()
    assert shapes == {(64, 96, 3)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval.mp4"]


@pytest.mark.parametrize(
    ("name", "error", "match"),
    [("clip.avi", ValueError, r"must end in \.mp4 or \.gif"),
     ("afile/clip.mp4", NotADirectoryError, r"afile is a file, not a folder")],
)  # fmt: skip
def test_a_video_path_that_cannot_be_written_fails_before_any_episode(
    tmp_path, monkeypatch, name, error, match
):
    (tmp_path / "afile").write_text("")
    made = _spy_on_make(monkeypatch)
    with pytest.raises(error, match=match):
        evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, video=tmp_path / name)
    assert made == []


def test_render_rollout_streams_its_frames_and_keeps_the_still(tmp_path, monkeypatch):
    """``mimic eval --video`` and the demo: the frames go to the writer one by one (an
    iterator, never a list of all of them), and ``still_at`` returns the frame drawn then."""
    import dataclasses

    from mimic_envs import robots

    rollout = video.record_rollout("MimicGo2-Trot-v0", ZeroPolicy(12), max_seconds=1.0)
    given = []
    write = video.write_video

    def spy(frames, path, fps=30.0):
        given.append(type(frames))
        return write(frames, path, fps)

    monkeypatch.setattr(video, "write_video", spy)
    still = video.render_rollout(rollout, "go2", tmp_path / "r.mp4", width=96, height=72,
                                 still_at=0.4)  # fmt: skip
    assert given and not issubclass(given[0], list | tuple)
    spec = robots.load("go2")
    model = spec.compile_model()
    cfg = dataclasses.replace(RenderConfig(), width=96, height=72)
    frames = video.render_states(model, model.body(spec.base_body).id, rollout.qpos[::2], 0.04,
                                 cfg, ghost_qpos=rollout.ghost_qpos[::2])  # fmt: skip
    np.testing.assert_array_equal(still, frames[10])  # 0.4 s at 25 fps
    assert video.render_rollout(rollout, "go2", tmp_path / "s.mp4", width=96, height=72) is None
