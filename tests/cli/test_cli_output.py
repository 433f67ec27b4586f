"""Where the CLI's output goes: a reader that closed the pipe costs no work, progress bars
write a readable trace into logs, warnings go to stderr."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mimic_cli import main as cli
from mimic_cli.main import DroppingStream, main
from mimic_envs.progress import LOG_INTERVAL_S, paced_tqdm, tqdm_options


class _ClosedPipe(io.StringIO):
    """A stream whose reader goes away after ``keep`` writes."""

    def __init__(self, keep: int) -> None:
        super().__init__()
        self.keep = keep

    def write(self, text: str) -> int:
        if self.keep <= 0:
            raise BrokenPipeError(32, "Broken pipe")
        self.keep -= 1
        return super().write(text)

    def flush(self) -> None:
        if self.keep <= 0:
            raise BrokenPipeError(32, "Broken pipe")


def test_a_dropping_stream_drops_what_follows_a_broken_pipe():
    stream = DroppingStream(_ClosedPipe(keep=1))
    assert stream.write("kept\n") == 5
    assert stream.write("lost\n") == 5 and stream.reader_gone
    stream.write("also lost\n")
    stream.flush()
    assert stream.stream.getvalue() == "kept\n"


def test_a_command_runs_to_completion_after_its_reader_left(monkeypatch, capsys):
    done = []

    def run(args):
        for i in range(3):
            print(f"line {i}")
        done.append(True)
        return 1  # the command's own exit status

    monkeypatch.setattr(sys, "stdout", _ClosedPipe(keep=1))
    monkeypatch.setattr("mimic_cli.commands.info.run", run)
    assert main(["info", "go2"]) == 1
    assert done == [True] and "Traceback" not in capsys.readouterr().err


def test_a_broken_pipe_past_sys_stdout_is_one_line_and_no_success(monkeypatch, capsys):
    def run(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr("mimic_cli.commands.info.run", run)
    assert main(["info", "go2"]) == cli.EXIT_FAILED
    assert capsys.readouterr().err == "error: the output was closed before the command finished\n"


def _closed_stdout(args: list[str], home: Path) -> subprocess.CompletedProcess:
    """``mimic ARGS`` with stdout a pipe whose reader has already gone."""
    read, write = os.pipe()
    os.close(read)
    try:
        env = {**os.environ, "MIMIC_HOME": str(home)}
        mimic = [sys.executable, "-m", "mimic_cli.main"]
        return subprocess.run([*mimic, *args], stdout=write, stderr=subprocess.PIPE,
                              text=True, env=env, timeout=300)  # fmt: skip
    finally:
        os.close(write)


def test_generate_into_a_closed_pipe_still_saves_its_reference(isolated_mimic_home):
    args = ["generate", "trot", "--robot", "go2", "--backend", "offline", "--name", "PipeTrot"]
    done = _closed_stdout(args, isolated_mimic_home)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr
    assert (isolated_mimic_home / "references" / "go2" / "PipeTrot.npz").is_file()
    listed = _closed_stdout(["list", "--robot", "go2"], isolated_mimic_home)
    assert listed.returncode == 0 and listed.stderr == ""


# ------------------------------------------------------------------------ progress bars


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bars_are_paced_only_where_stderr_is_not_a_terminal(monkeypatch):
    assert tqdm_options(_Terminal()) == {}
    assert tqdm_options(io.StringIO()) == {"mininterval": LOG_INTERVAL_S,
                                           "maxinterval": LOG_INTERVAL_S}  # fmt: skip
    monkeypatch.setattr(sys, "stderr", _Terminal())
    assert tqdm_options() == {}


def test_a_paced_bar_writes_a_few_lines_into_a_log_however_often_it_changes():
    pytest.importorskip("tqdm")
    log = io.StringIO()
    bar = paced_tqdm(total=1000, desc="training", file=log, mininterval=0.0)
    for i in range(1000):
        bar.update(1)
        bar.set_postfix(step=i)
        bar.set_postfix_str(f"step {i}")
    bar.close()
    frames = [f for f in log.getvalue().replace("\n", "\r").split("\r") if f.strip()]
    assert 1 <= len(frames) <= 3, frames  # the first draw and the last; no per-update frame
    assert "1000/1000" in frames[-1]


def test_a_bar_on_a_terminal_is_tqdms_own():
    tqdm = pytest.importorskip("tqdm")
    bar = paced_tqdm(tqdm.tqdm, total=3, file=_Terminal())
    assert type(bar) is tqdm.tqdm
    bar.close()


def test_every_bar_of_the_commands_is_paced(monkeypatch):
    """Training, rendering and proposing bars (the Eureka search's: mimic_cli/commands/eureka)."""
    pytest.importorskip("tqdm")
    from mimic_envs import video
    from mimic_envs.trainers.rollout_stats import make_progress
    from reference_gen import proposer

    monkeypatch.setattr(sys, "stderr", io.StringIO())
    bars = [make_progress(10, "train"), video.progress_bar(10, "render"),
            proposer._Progress(10, True).bar]  # fmt: skip
    for bar in bars:
        assert bar.mininterval == LOG_INTERVAL_S and type(bar).__name__.startswith("Paced")
        bar.close()


# --------------------------------------------------------------------- warnings: stderr


def test_list_names_unreadable_files_on_stderr(isolated_mimic_home, capsys):
    folder = isolated_mimic_home / "references" / "go2"
    folder.mkdir(parents=True)
    (folder / "Broken.npz").write_bytes(b"not a reference")
    assert main(["list", "--robot", "go2"]) == 0
    out, err = capsys.readouterr()
    assert "unreadable" not in out and "Broken.npz" not in out
    assert err.startswith("unreadable: ") and "Broken.npz" in err


def test_propose_prints_its_model_line_on_stderr(tmp_path, capsys):
    args = ["propose", "--backend", "offline", "--robot", "go2", "--n", "1", "--dry-run"]
    main([*args, "--out", str(tmp_path / "p.json")])
    out, err = capsys.readouterr()
    assert "model: " not in out and "model: offline" in err
