"""A script that starts a search without ``if __name__ == "__main__":`` is stopped in one line
(each candidate's spawned process would run its top level again): in the script's process when
the statement surely runs again, in the spawned child when its re-import reaches the trainer;
guarded scripts run, whatever their guard looks like."""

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


@pytest.mark.parametrize(
    "body, line",
    [
        (f"trainer = {MAKE}\nprint('made')\n", 3),
        (f"with open(__file__) as f:\n    trainer = {MAKE}\nprint('made')\n", 4),
        (f"try:\n    trainer = {MAKE}\nfinally:\n    pass\nprint('made')\n", 4),
    ],
    ids=["top_level", "with", "try"],
)
def test_an_unguarded_script_fails_naming_its_line(tmp_path, body, line):
    out = run_script(tmp_path, body)
    assert out.returncode != 0 and "made" not in out.stdout
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"RuntimeError: {tmp_path / 'search.py'}, line {line}: each candidate")
    assert 'put the script\'s code under `if __name__ == "__main__":`' in last


def test_a_guard_that_holds_in_the_child_too_is_stopped_there(tmp_path):
    body = (
        "import sys\n\nfrom reference_gen.eureka.training import TrainingBudget\n\n"
        "if len(sys.argv) >= 1:  # true in the spawned child as well: not a guard\n"
        f"    trainer = {MAKE}\n    print('made')\n"
        "    trainer('def compute_reward(s):\\n    return 0, {}\\n', TrainingBudget(64))\n"
        "    print('trained')\n"
    )
    out = run_script(tmp_path, body)
    assert out.returncode != 0
    assert out.stdout.split() == ["made"]  # the child stopped before printing
    lines = [x for x in out.stderr.splitlines() if x.startswith("RuntimeError: ")]
    child, parent = lines
    assert child == (
        f"RuntimeError: {tmp_path / 'search.py'}, line 8: this line ran again in a candidate's "
        "spawned process, which imports the script again first; put the script's code under "
        '`if __name__ == "__main__":`'
    )
    assert parent.startswith("RuntimeError: the candidate's training process died (")
    assert parent.endswith(
        "if the error printed above comes from that script's top level, put its code under "
        '`if __name__ == "__main__":`'
    )


@pytest.mark.parametrize(
    "body",
    [
        f'if __name__ == "__main__":\n    trainer = {MAKE}\n    print("made")\n',
        f'def main():\n    return {MAKE}\n\n\nif "__main__" == __name__:\n    main()\n'
        '    print("made")\n',
        "trainer = PPOCandidateTrainer('go2', 'Trot', in_process=True)\nprint('made')\n",
        "import sys\n\n"
        f'if __name__ == "__main__" and len(sys.argv) >= 1:\n    trainer = {MAKE}\n'
        '    print("made")\n',
        "import multiprocessing as mp\n\n"
        f'if mp.current_process().name == "MainProcess":\n    trainer = {MAKE}\n'
        '    print("made")\n',
        f'try:\n    import no_such_module_5c1e\nexcept ImportError:\n    if __name__ == "__main__":\n'
        f'        trainer = {MAKE}\n        print("made")\n',
    ],
    ids=["guard", "reversed", "in_process", "and", "process_name", "in_except"],
)
def test_a_guarded_or_in_process_script_runs(tmp_path, body):
    out = run_script(tmp_path, textwrap.dedent(body))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "made"
