"""A run that cannot save loses nothing: an unwritable registry is refused before the first
LLM call, and a save that still fails at the end keeps the run in a folder of its own."""

from __future__ import annotations

import errno
import json
import tempfile
from pathlib import Path

import pytest

from mimic_cli.main import main as mimic_main
from mimic_envs.references import find, load_file, user_reference_dir
from reference_gen import generate, generation_result, harness
from reference_gen.harness import RunNotSavedError
from tests.generation.test_harness import GOOD, PLAN, ScriptedClient, block

PROMPT = "the quadruped trots forward"  # in the offline library for go2


@pytest.fixture
def tmp_root(tmp_path, monkeypatch) -> Path:
    """The temporary folder the unsaved runs go to (kept inside the test's folder)."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


def _unsaved_folders(root: Path) -> list[Path]:
    return sorted(root.glob("mimic-unsaved-*"))


def test_mimic_home_a_file_is_refused_before_any_llm_call(tmp_path, monkeypatch, capsys):
    home = tmp_path / "x"
    home.write_text("x\n")
    monkeypatch.setenv("MIMIC_HOME", str(home))
    client = ScriptedClient([PLAN, block(GOOD)])
    with pytest.raises(NotADirectoryError, match=f"{home} is a file, not a folder"):
        generate("bounce", "go2w", client=client, name="SoftBounce")
    assert client.requests == []
    code = mimic_main(["generate", PROMPT, "--robot", "go2", "--backend", "offline"])
    captured = capsys.readouterr()
    assert code == 2 and "attempt 0" not in captured.out
    err = captured.err.strip()
    assert err == (
        f"error: cannot save references to {home}/references/go2: {home} is a file, not a "
        f"folder; point MIMIC_HOME={home} at a folder you can write to (export "
        "MIMIC_HOME=/path/to/folder), or pass save=False (CLI: --no-save)"
    )
    assert home.read_text() == "x\n"
    result = generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]), save=False)
    assert result.passed  # a run that saves nothing is not refused


def test_a_dangling_references_link_is_refused_before_any_llm_call():
    refs = user_reference_dir()
    refs.parent.mkdir(parents=True, exist_ok=True)
    refs.symlink_to(refs.parent / "gone")
    client = ScriptedClient([PLAN, block(GOOD)])
    with pytest.raises(OSError, match=r"is a symbolic link to .*gone, which does not exist"):
        generate("bounce", "go2w", client=client)
    assert client.requests == []


def test_a_read_only_registry_is_refused_before_any_llm_call(monkeypatch):
    def read_only(*args, **kwargs):  # what a read-only mount answers (root included)
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    client = ScriptedClient([PLAN, block(GOOD)])
    folder = user_reference_dir() / "go2w"
    with pytest.raises(OSError, match=f"cannot save references to {folder}: Read-only file sys"):
        generate("bounce", "go2w", client=client)
    assert client.requests == []


def test_the_write_check_leaves_nothing_behind():
    generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]), name="SoftBounce")
    names = sorted(p.name for p in (user_reference_dir() / "go2w").iterdir())
    assert names == ["SoftBounce.npz", "SoftBounce.transcript.json"]


def _save_fails(*args, **kwargs):
    raise OSError(30, "Read-only file system", str(user_reference_dir()))


def test_a_save_that_fails_at_the_end_keeps_the_run(tmp_root, monkeypatch):
    monkeypatch.setattr(generation_result, "save", _save_fails)
    with pytest.raises(RunNotSavedError) as info:
        generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]), name="SoftBounce")
    exc = info.value
    (folder,) = _unsaved_folders(tmp_root)
    assert exc.folder == folder and folder.name.startswith("mimic-unsaved-SoftBounce-")
    assert sorted(p.name for p in folder.iterdir()) == [
        "SoftBounce.npz",
        "SoftBounce.py",
        "SoftBounce.transcript.json",
    ]
    assert str(exc) == (
        f"[Errno 30] Read-only file system: '{user_reference_dir()}'; nothing is lost: the "
        f"reference, program and transcript are in {folder}"
    )
    assert exc.transcript_path == folder / "SoftBounce.transcript.json"
    assert exc.result.passed and exc.result.path is None
    ref = load_file(folder / "SoftBounce.npz")
    program = exc.result.program
    assert ref.skill == "SoftBounce" and ref.meta["program"] == program and "HEIGHT" in program
    assert (folder / "SoftBounce.py").read_text() == program
    transcript = json.loads(exc.transcript_path.read_text())
    assert transcript["passed"] and transcript["attempts"][0]["program"] == program
    assert find("go2w", "SoftBounce") is None


def test_cli_names_the_kept_run_in_its_one_error_line(tmp_root, monkeypatch, capsys):
    monkeypatch.setattr(generation_result, "save", _save_fails)
    args = ["generate", PROMPT, "--robot", "go2", "--backend", "offline", "--name", "A"]
    assert mimic_main(args) == 2
    captured = capsys.readouterr()
    assert "attempt 0" in captured.out
    (folder,) = _unsaved_folders(tmp_root)
    (line,) = captured.err.strip().splitlines()
    assert line.startswith("error: [Errno 30] Read-only file system")
    assert line.endswith(
        f"the reference, program and transcript are in {folder}; transcript: "
        f"{folder / 'A.transcript.json'}"
    )
    assert (folder / "A.npz").is_file() and (folder / "A.py").is_file()


def test_a_transcript_that_fails_after_the_save_is_kept(tmp_root, monkeypatch):
    def transcript_fails(result):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(harness, "write_transcript", transcript_fails)
    with pytest.raises(RunNotSavedError) as info:
        generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]), name="SoftBounce")
    (folder,) = _unsaved_folders(tmp_root)
    saved = user_reference_dir() / "go2w" / "SoftBounce.npz"
    assert saved.is_file()  # the reference is in the registry
    assert str(info.value) == (
        f"saved {saved}, but not its transcript: [Errno 28] No space left on device; the "
        f"transcript is kept in {folder}"
    )
    assert info.value.transcript_path == folder / "SoftBounce.transcript.json"
    assert info.value.transcript_path.is_file()


def test_an_overwrite_whose_transcript_fails_leaves_no_stale_transcript(tmp_root, monkeypatch):
    generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]), name="SoftBounce")
    saved = user_reference_dir() / "go2w" / "SoftBounce.npz"
    old = saved.with_name("SoftBounce.transcript.json")
    assert old.is_file()

    def transcript_fails(result):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(harness, "write_transcript", transcript_fails)
    with pytest.raises(RunNotSavedError, match=r"the replaced reference's SoftBounce\.transcript"):
        generate("bounce", "go2w", client=ScriptedClient([PLAN, block(GOOD)]),
                 name="SoftBounce", overwrite=True)  # fmt: skip
    assert not old.exists()  # it described the replaced reference; the new one is kept aside
    (folder,) = _unsaved_folders(tmp_root)
    assert (folder / "SoftBounce.transcript.json").is_file()


def test_an_interrupted_run_keeps_its_transcript_when_the_registry_broke(tmp_root, monkeypatch):
    class Interrupted(ScriptedClient):
        def create(self, **kwargs):
            raise KeyboardInterrupt

    def transcript_fails(result):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(harness, "write_transcript", transcript_fails)
    with pytest.raises(KeyboardInterrupt) as info:
        generate("bounce", "go2w", client=Interrupted([]), name="SoftBounce")
    (folder,) = _unsaved_folders(tmp_root)
    assert info.value.transcript_path == folder / "SoftBounce.transcript.json"
    assert json.loads(info.value.transcript_path.read_text())["request"]["prompt"] == "bounce"
