"""A script that trains with ``vec_env="subproc"`` outside ``if __name__ == "__main__":`` is
refused in one line before any worker starts (``sb3-ppo``'s workers start with forkserver or
spawn, ``torchrl-ppo``'s with spawn: each imports the script again); guarded scripts, and
workers started with fork, are not refused."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("torch")

CONFIGS = {
    "sb3-ppo": "vec_env='subproc', num_envs=2, num_steps=64, minibatch_size=64",
    "torchrl-ppo": "vec_env='subproc', num_envs=2, num_workers=2, num_steps=64, "
    "minibatch_size=64, obs_norm_steps=64",
}


def run_script(tmp_path, body: str) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "train.py"
    script.write_text(textwrap.dedent(body))
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=240
    )


@pytest.mark.slow
@pytest.mark.parametrize("trainer", list(CONFIGS))
def test_an_unguarded_subproc_run_is_refused_in_one_line(tmp_path, trainer):
    out_dir = tmp_path / "run"
    body = f"""\
        from mimic_envs.trainers import get_trainer
        t = get_trainer({trainer!r})
        cfg = t.config_class({CONFIGS[trainer]})
        t.train("MimicGo2-Trot-v0", cfg, {str(out_dir)!r}, steps=128, progress=False)
        print("trained")
        """
    out = run_script(tmp_path, body)
    assert out.returncode != 0 and "trained" not in out.stdout
    forkserver = "forkserver" in multiprocessing.get_all_start_methods()
    start = "forkserver" if trainer == "sb3-ppo" and forkserver else "spawn"
    assert out.stderr.strip().splitlines()[-1] == (
        f'RuntimeError: {tmp_path / "train.py"}, line 4: vec_env="subproc" starts worker '
        f"processes ({start}), which run this script's top level again; put the script's "
        'code under `if __name__ == "__main__":` (or use vec_env="batched")'
    )
    # refused before any worker started or the run folder was made
    assert "Process " not in out.stderr and "bootstrapping" not in out.stderr
    assert not out_dir.exists()


def test_the_guard_refuses_only_an_unguarded_line_of_workers_that_import_again(tmp_path):
    body = """\
        from mimic_envs.trainers.script_guard import refuse_unguarded_workers

        refuse_unguarded_workers("X", "fork", "Y")  # forked workers import nothing again
        print("fork")


        def main():
            refuse_unguarded_workers("X", "spawn", "Y")
            print("guarded")


        if __name__ == "__main__":
            main()
        refuse_unguarded_workers("X", "forkserver", "Y")
        print("unguarded")
        """
    out = run_script(tmp_path, body)
    assert out.stdout.split() == ["fork", "guarded"]
    assert out.stderr.strip().splitlines()[-1] == (
        f"RuntimeError: {tmp_path / 'train.py'}, line 14: X starts worker processes "
        "(forkserver), which run this script's top level again; put the script's code under "
        '`if __name__ == "__main__":` (or use Y)'
    )
