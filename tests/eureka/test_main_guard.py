"""A script that starts a search without ``if __name__ == "__main__":`` is stopped in one line
(each candidate's spawned process would run its top level again)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

MAKE = 'PPOCandidateTrainer("go2", "Trot", num_envs=4)'


def run_script(tmp_path, body: str) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "search.py"
    script.write_text("from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer\n\n" + body)
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )


def test_an_unguarded_script_fails_naming_its_line(tmp_path):
    out = run_script(tmp_path, f"trainer = {MAKE}\nprint('made')\n")
    assert out.returncode != 0 and "made" not in out.stdout
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"RuntimeError: {tmp_path / 'search.py'}, line 3: each candidate")
    assert 'put the script\'s code under `if __name__ == "__main__":`' in last


@pytest.mark.parametrize(
    "body",
    [
        f'if __name__ == "__main__":\n    trainer = {MAKE}\n    print("made")\n',
        f'def main():\n    return {MAKE}\n\n\nif "__main__" == __name__:\n    main()\n'
        '    print("made")\n',
        "trainer = PPOCandidateTrainer('go2', 'Trot', in_process=True)\nprint('made')\n",
    ],
)
def test_a_guarded_or_in_process_script_runs(tmp_path, body):
    out = run_script(tmp_path, textwrap.dedent(body))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "made"
