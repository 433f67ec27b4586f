"""`mimic view RUN_DIR`: a policy's rollout is simulated, recorded and shown with its ghost."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ui.conftest import free_port

pytest.importorskip("stable_baselines3")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from mimic_envs.envs.synthetic import trot_reference
    from mimic_envs.references import write_npz_atomic
    from mimic_envs.trainers import get_trainer

    root = tmp_path_factory.mktemp("view_run")
    ref_file = write_npz_atomic(trot_reference("go2"), root / "trot.npz")
    trainer = get_trainer("sb3-ppo")
    cfg = trainer.make_config(
        "MimicGo2-Custom-v0",
        {"num_envs": 1, "vec_env": "serial", "num_steps": 64, "minibatch_size": 64,
         "update_epochs": 1, "hidden_sizes": [16]},
    )  # fmt: skip
    trainer.train(
        "MimicGo2-Custom-v0", cfg, root / "run", seed=0, steps=64,
        env_kwargs={"reference": str(ref_file)}, progress=False,
    )  # fmt: skip
    return root / "run"


@pytest.mark.slow
def test_rollout_is_recorded_and_shown_with_the_ghost(tiny_run):
    pytest.importorskip("viser")
    from mimic_cli.ui import start_server
    from mimic_cli.ui.viewer import Viewer, record_rollout

    rollout = record_rollout(tiny_run)
    n = len(rollout.qpos)
    assert n >= 1 and len(rollout.errors) == n == len(rollout.ghost)
    assert {"E_RP", "E_JR"} <= set(rollout.errors[0])
    # the ghost of each step is the reference row the step was scored on
    steps = zip(rollout.qpos, rollout.ghost, rollout.errors, strict=True)
    for qpos, (ghost_pos, _, _), errors in steps:
        assert np.linalg.norm(qpos[:3] - ghost_pos) == pytest.approx(errors["E_RP"], abs=1e-9)
    server, _ = start_server("127.0.0.1", free_port())
    try:
        viewer = Viewer(server, rollout.reference, rollout)
        assert viewer.ghost.visible
        viewer.phase.value = 1.0
        assert f"step {n - 1} / {n - 1}" in viewer.info.content
        assert "E_JR" in viewer.info.content
        viewer.close()
    finally:
        server.stop()
