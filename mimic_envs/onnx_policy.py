"""Run an exported policy with numpy and onnxruntime only (no torch), as a robot would.

A fragment (it needs an exported model and an observation ``obs`` of its env):

>>> policy = OnnxPolicy("policy.onnx")  # doctest: +SKIP
>>> action = policy.act(obs)  # (obs_dim,) or (B, obs_dim) -> [-1, 1]  # doctest: +SKIP

The description beside the model (written by ``mimic export``: ``<model stem>.json`` if
present, else ``policy.json``) gives the env id, env arguments and observation mode the policy
was trained with (:attr:`OnnxPolicy.description`; :attr:`OnnxPolicy.env_kwargs` for
``gym.make(policy.env_id, **policy.env_kwargs)``), so the same object plugs into
:func:`mimic_envs.evaluation.evaluate_policy`. A model without its description takes the env
id and observation mode from its ONNX metadata (``mimic export`` records them there too).

The description also records the reference the policy was trained on (``reference``):
:meth:`OnnxPolicy.reference_change` says, in one line, when an env tracks another motion, and
:func:`~mimic_envs.evaluation.evaluate_policy` warns with it (as ``mimic eval`` does). The
goal inputs a robot must build come from the reference file beside the model
(:mod:`mimic_envs.goal_observation`).

A Mimic student exported before observation version 2 (no ``observation_version`` in the ONNX
file's metadata, or an older one) is refused: its ``goal/ee_error`` input was the world-frame
end-effector error, which the robot cannot measure, and the same-size channel now means
something else (:data:`~mimic_envs.envs.observations.OBSERVATION_VERSION`). Teachers, Eureka
policies and ONNX files of other tools are not checked.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from mimic_envs.trainers.base import corrupt_file_error  # numpy only, no torch


class OnnxPolicy:
    """An exported policy: ``act(obs)`` runs the ONNX model (normalization included).

    Args:
        model_path: the ``.onnx`` file.
        description: its description file (default: ``<model stem>.json`` beside the model
            if it exists, else ``policy.json`` there; optional).
        threads: onnxruntime intra-op threads.

    Attributes:
        env_id, obs_mode: from the description, else the model's ONNX metadata (``""`` and
            ``"student"`` where neither records them).
        observation_version: from the model's metadata (None where it records none).
        env_kwargs: the env keyword arguments recorded at training, as the description
            gives them (``obs_mode`` among them; domain randomization left out).
        reference: the description's record of the reference the policy was trained on
            (``robot``, ``skill``, ``fingerprint``, ``file``; None without one).

    Raises:
        ValueError: the description names another model file (``model_file``), gives an
            observation size other than the model's, the model is a Mimic student of an
            older observation version (or records none), or the model or the description is
            unreadable or corrupt.
    """

    def __init__(
        self, model_path: str | Path, description: str | Path | None = None, threads: int = 1
    ) -> None:
        try:
            import onnxruntime  # noqa: F401  (here, so that its absence names the extra)
        except ModuleNotFoundError:
            raise ImportError(
                "running an exported policy needs onnxruntime; run "
                "`pip install 'mimicagent[export]'`"
            ) from None
        model_path = Path(model_path)
        desc = Path(description) if description else default_description(model_path)
        self.description_path = desc
        self.description: dict[str, Any] = _read_description(desc) if desc.is_file() else {}
        named = self.description.get("model_file")
        # a default description that names another model of the folder is that model's (a
        # renamed or copied model, or an explicit description=, is checked by size only);
        # model_file is relative to the description's folder
        other = desc.parent / named if isinstance(named, str) else None
        if (
            description is None
            and other is not None
            and other.resolve() != model_path.resolve()
            and (other.is_file() and other.read_bytes() != model_path.read_bytes())
        ):
            raise ValueError(
                f"{desc} describes {named}, not {model_path.name}; pass the description "
                f"written with it (OnnxPolicy({str(model_path)!r}, description=...))"
            )
        self.reference: dict[str, Any] | None = self.description.get("reference") or None
        if not model_path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {model_path}")
        # the model's bytes are kept (a small MLP) so that a pickled copy, e.g. in a process
        # pool's worker, runs this model even if the file changes or is not there
        self._model, self._threads = model_path.read_bytes(), threads
        try:
            self._session = _session(self._model, threads)
        except Exception as exc:  # onnxruntime raises its own Fail / InvalidProtobuf types
            raise corrupt_file_error(model_path, exc) from None
        meta = self._session.get_modelmeta()
        metadata = dict(meta.custom_metadata_map)
        self.observation_version: int | None = _version(metadata.get("observation_version"))
        check_onnx_observation_version(model_path, metadata, self.description, meta.description)
        # a model without its description still names what it is in its metadata (and, in
        # exports before the metadata, its doc string)
        sources = (self.description, metadata, _doc_fields(meta.description))
        self.env_id: str = _first(sources, "env_id") or ""
        self.obs_mode: str = _first(sources, "obs_mode") or "student"
        recorded = self.description.get("env_kwargs") or {}
        self.env_kwargs: dict[str, Any] = {"obs_mode": self.obs_mode, **recorded}
        first = self._session.get_inputs()[0]
        self._input = first.name
        self.obs_dim: int | None = first.shape[-1] if isinstance(first.shape[-1], int) else None
        described = self.description.get("input", {}).get("shape", [None, None])[-1]
        if None not in (described, self.obs_dim) and described != self.obs_dim:
            raise ValueError(
                f"{desc} gives observations of size {described}, but {model_path.name} takes "
                f"{self.obs_dim}: they come from different exports"
            )

    def __getstate__(self) -> dict[str, Any]:
        # onnxruntime's session does not pickle: a copy builds its own from the model's bytes
        return {**self.__dict__, "_session": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._session = _session(self._model, self._threads)

    def reference_change(self, env_or_reference: Any) -> str | None:
        """One line saying that an env (``gym.make(...)``) or a
        :class:`~mimic_envs.references.Reference` is another motion than the one the policy
        was trained on (None: the same, or the description records none)."""
        from mimic_envs.envs.reference_record import reference_change

        ref = getattr(getattr(env_or_reference, "unwrapped", None), "reference", None)
        return reference_change(self.reference, ref if ref is not None else env_or_reference)

    def act(self, obs: Any) -> np.ndarray:
        """Action for one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``."""
        x = np.asarray(obs, dtype=np.float32)
        if self.obs_dim is not None and x.shape[-1:] != (self.obs_dim,):
            raise ValueError(
                f"observation of shape {x.shape}: the policy takes ({self.obs_dim},) or "
                f"(B, {self.obs_dim}) (obs_mode {self.obs_mode!r})"
            )
        single = x.ndim == 1
        out = self._session.run(None, {self._input: x[None] if single else x})[0]
        return out[0] if single else out


def _session(model: bytes, threads: int) -> Any:
    """An onnxruntime CPU session of ``model`` on ``threads`` intra-op threads."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    return ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])


REFERENCE_WARNING = "the policy was trained on reference"
"""How :meth:`OnnxPolicy.reference_change`'s line starts: a caller that prints it itself (``mimic
eval``, ``python -m mimic_envs.onnx_run``) silences evaluate_policy's warning of it with this."""

DOC_PATTERN = re.compile(r"policy for (?P<env_id>\S+) \(obs_mode (?P<obs_mode>\w+)\)")
"""The env id and obs mode in the ``doc_string`` of every ``mimic export`` file (the only
record of them in a file exported before the metadata, without its description)."""


def check_onnx_observation_version(
    model_path: Path, metadata: dict[str, str], description: dict[str, Any], doc: str = ""
) -> None:
    """Refuse a Mimic student whose ONNX ``metadata`` records no observation version or an
    older one than :data:`~mimic_envs.envs.observations.OBSERVATION_VERSION`.

    What the policy is (env id, obs mode) comes from the metadata, else the ``description``,
    else the model's ``doc`` string; a model none of them names as a Mimic student passes.

    Raises:
        ValueError: one line naming the file and the fix (export again from a student
            distilled with this version).
    """
    from mimic_envs.envs.observations import OBSERVATION_VERSION

    sources = (metadata, description, _doc_fields(doc))

    def field(key: str) -> str:
        return str(_first(sources, key) or "")

    env = field("env_id").split(":")[-1]
    if field("obs_mode") != "student" or not env.startswith("Mimic"):
        return
    version = _version(metadata.get("observation_version"))
    if version is not None and version >= OBSERVATION_VERSION:
        return
    seen = "records no observation version" if version is None else f"is of version {version}"
    raise ValueError(
        f"{model_path} is a Mimic student whose ONNX metadata {seen} (exported before version "
        f"{OBSERVATION_VERSION}: its goal/ee_error input was the world-frame end-effector "
        "error); export it again (mimic export RUN_DIR) from a student distilled with this "
        f"version (mimic distill {env} --teacher TEACHER_RUN)"
    )


def _doc_fields(doc: str | None) -> dict[str, str]:
    """The env id and obs mode in a model's doc string (:data:`DOC_PATTERN`; empty if none)."""
    found = DOC_PATTERN.search(doc or "")
    return found.groupdict() if found else {}


def _first(sources: tuple[dict[str, Any], ...], key: str) -> Any:
    """The first non-empty value of ``key`` in ``sources`` (None where none has one)."""
    return next((src[key] for src in sources if src.get(key)), None)


def _version(value: str | None) -> int | None:
    """An observation version from the metadata's text (None: missing or not an integer)."""
    try:
        return int(value) if value is not None else None
    except ValueError:
        return None


def _read_description(path: Path) -> dict[str, Any]:
    """The description file as a dict (one line naming the file when it does not parse)."""
    try:
        info = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise corrupt_file_error(path, exc) from None
    if not isinstance(info, dict):
        raise ValueError(f"{path} is not a JSON object; re-export it (mimic export)")
    return info


def default_description(model_path: Path) -> Path:
    """The description file of ``model_path`` when none is given: ``<stem>.json`` (or, for a
    model named ``policy.onnx``, ``policy.onnx.json``) beside the model if it describes this
    model (a second export into the same folder), else ``policy.json``."""
    from mimic_envs.export import DESCRIPTION_FILE, described_model  # numpy only, no onnx

    for own in (model_path.with_suffix(".json"), model_path.with_name(model_path.name + ".json")):
        if described_model(own) == model_path.name:
            return own
    return model_path.with_name(DESCRIPTION_FILE)
