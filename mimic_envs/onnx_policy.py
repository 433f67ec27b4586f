"""Run an exported policy with numpy and onnxruntime only (no torch), as a robot would.

>>> policy = OnnxPolicy("policy.onnx")          # doctest: +SKIP
>>> action = policy.act(obs)                     # (obs_dim,) or (B, obs_dim) -> [-1, 1]

``policy.json`` beside the model (written by ``mimic export``) gives the env id, env
arguments and observation mode the policy was trained with (:attr:`OnnxPolicy.description`),
so the same object plugs into :func:`mimic_envs.evaluation.evaluate_policy`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


class OnnxPolicy:
    """An exported policy: ``act(obs)`` runs the ONNX model (normalization included).

    Args:
        model_path: the ``.onnx`` file.
        description: its ``policy.json`` (default: ``policy.json`` beside the model; optional).
        threads: onnxruntime intra-op threads.
    """

    def __init__(
        self, model_path: str | Path, description: str | Path | None = None, threads: int = 1
    ) -> None:
        try:
            import onnxruntime as ort
        except ModuleNotFoundError:
            raise ImportError(
                "running an exported policy needs onnxruntime; run "
                "`pip install 'mimicagent[export]'`"
            ) from None
        model_path = Path(model_path)
        desc = Path(description) if description else model_path.with_name("policy.json")
        self.description: dict[str, Any] = json.loads(desc.read_text()) if desc.is_file() else {}
        self.env_id: str = self.description.get("env_id", "")
        self.obs_mode: str = self.description.get("obs_mode", "student")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self._session = ort.InferenceSession(
            str(model_path), options, providers=["CPUExecutionProvider"]
        )
        self._input = self._session.get_inputs()[0].name

    def act(self, obs: Any) -> np.ndarray:
        """Action for one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        out = self._session.run(None, {self._input: x[None] if single else x})[0]
        return out[0] if single else out
