"""A built-in trainer's policy as ONNX operators, written one by one with ``onnx.helper``.

:func:`policy_ops` reads a loaded policy (``sb3-ppo``, ``torchrl-ppo``, ``dagger``) into a list
of :class:`Op` (observation normalization, the MLP's layers, the deterministic action head);
:func:`build_onnx` writes them as a graph from ``obs`` (B, obs_dim) float32 to ``action``
(B, act_dim) float32, which ends as the env applies actions: a NaN becomes 0, then a clip to
[-1, 1]. :mod:`mimic_envs.export` writes the graph beside its ``policy.json``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "INPUT_NAME",
    "IR_VERSION",
    "OPSET",
    "OUTPUT_NAME",
    "Op",
    "build_onnx",
    "input_size",
    "policy_ops",
]

OPSET = 17
IR_VERSION = 8
"""ONNX IR version of the written file (opset 17 needs >= 8; older runtimes read it)."""
INPUT_NAME, OUTPUT_NAME = "obs", "action"


@dataclass(frozen=True)
class Op:
    """One step of an exported policy: ``kind`` with its constant arrays / numbers."""

    kind: str
    """``normalize`` (x - sub) / div clipped to +-clip, ``linear`` (x W^T + b), ``elu``,
    ``tanh``, ``relu``, ``take`` (first ``n`` outputs), ``affine`` (x * mul + add),
    ``clip`` (to [low, high])."""
    params: dict[str, Any] = dataclasses.field(default_factory=dict)


# ------------------------------------------------------------------- policies -> operators


def _f32(x: Any) -> np.ndarray:
    return np.asarray(x.detach().cpu().numpy() if hasattr(x, "detach") else x, dtype=np.float32)


def _mlp_ops(net: Any) -> list[Op]:
    """A torch ``nn.Sequential`` of Linear and activation layers as operators."""
    from torch import nn

    kinds = {nn.ELU: "elu", nn.Tanh: "tanh", nn.ReLU: "relu"}
    ops = []
    for layer in net:
        if isinstance(layer, nn.Linear):
            ops.append(Op("linear", {"W": _f32(layer.weight), "b": _f32(layer.bias)}))
        elif type(layer) in kinds:
            if isinstance(layer, nn.ELU) and layer.alpha != 1.0:
                raise ValueError(f"cannot export ELU with alpha {layer.alpha}")
            ops.append(Op(kinds[type(layer)]))
        else:
            raise ValueError(f"cannot export network layer {type(layer).__name__}")
    return ops


def policy_ops(trainer: str, policy: Any) -> list[Op]:
    """The operators of a loaded built-in policy, observation normalization first.

    Raises:
        ValueError: a trainer whose policies this exporter does not know.
    """
    if trainer in ("dagger", "torchrl-ppo"):  # TorchMLPPolicy: normalize, MLP, head
        norm = {"sub": _f32(policy.obs_loc), "div": _f32(policy.obs_scale), "clip": policy.obs_clip}
        ops = [Op("normalize", norm), *_mlp_ops(policy.net)]
        if policy.head == "clip":  # dagger: clip to [-1, 1]
            return [*ops, Op("clip", {"low": -1, "high": 1})]
        low, high = _f32(policy.action_low), _f32(policy.action_high)  # loc half, tanh, affine
        return [
            *ops,
            Op("take", {"n": policy.act_dim}),
            Op("tanh"),
            Op("affine", {"mul": (high - low) / 2.0, "add": (high + low) / 2.0}),
        ]
    if trainer == "sb3-ppo":  # VecNormalize, actor MLP, action mean, clip to the action box
        ops = []
        if policy._mean is not None:
            div = np.sqrt(np.asarray(policy._var, dtype=np.float64) + policy._eps)
            ops.append(Op("normalize", {"sub": _f32(policy._mean), "div": _f32(div),
                                        "clip": policy._clip}))  # fmt: skip
        p = policy.model.policy
        ops += _mlp_ops(p.mlp_extractor.policy_net)
        ops += _mlp_ops([p.action_net])
        space = policy.model.action_space
        ops.append(Op("clip", {"low": _f32(space.low), "high": _f32(space.high)}))
        return ops
    raise ValueError(
        f"mimic export knows the built-in trainers (sb3-ppo, torchrl-ppo, dagger), not "
        f"{trainer!r}; export that trainer's network yourself"
    )


def input_size(ops: list[Op]) -> int | None:
    """How many inputs the first sized operator takes (normalization or first layer), or
    None when none is sized."""
    for op in ops:
        if op.kind == "normalize":
            return int(np.asarray(op.params["sub"]).reshape(-1).shape[0])
        if op.kind == "linear":
            return int(np.asarray(op.params["W"]).shape[1])
    return None


# ------------------------------------------------------------------- operators -> ONNX


def build_onnx(
    ops: list[Op],
    obs_dim: int,
    act_dim: int,
    doc: str = "",
    metadata: dict[str, str] | None = None,
) -> Any:
    """An ONNX model (``onnx.ModelProto``) computing ``ops`` from ``obs`` to ``action``, with
    ``metadata`` as its ``metadata_props``."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits = [], []
    x = INPUT_NAME

    def const(name: str, value: Any) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))
        return name

    def node(op_type: str, inputs: list[str], **attrs: Any) -> str:
        out = f"t{len(nodes)}_{op_type.lower()}"
        nodes.append(helper.make_node(op_type, inputs, [out], name=out, **attrs))
        return out

    for i, op in enumerate(ops):
        p = op.params
        if op.kind == "normalize":
            x = node("Sub", [x, const(f"obs_mean_{i}", p["sub"])])
            x = node("Div", [x, const(f"obs_std_{i}", p["div"])])
            c = float(p["clip"])
            x = node("Clip", [x, const(f"clip_lo_{i}", -c), const(f"clip_hi_{i}", c)])
        elif op.kind == "linear":
            x = node("Gemm", [x, const(f"W_{i}", p["W"]), const(f"b_{i}", p["b"])], transB=1)
        elif op.kind == "elu":
            x = node("Elu", [x], alpha=1.0)
        elif op.kind == "tanh":
            x = node("Tanh", [x])
        elif op.kind == "relu":
            x = node("Relu", [x])
        elif op.kind == "take":
            ints = {k: f"{k}_{i}" for k in ("starts", "ends", "axes")}
            for key, value in (("starts", 0), ("ends", int(p["n"])), ("axes", 1)):
                inits.append(numpy_helper.from_array(np.array([value], np.int64), ints[key]))
            x = node("Slice", [x, ints["starts"], ints["ends"], ints["axes"]])
        elif op.kind == "affine":
            x = node("Mul", [x, const(f"mul_{i}", p["mul"])])
            x = node("Add", [x, const(f"add_{i}", p["add"])])
        elif op.kind == "clip":
            lo, hi = np.asarray(p["low"], np.float32), np.asarray(p["high"], np.float32)
            if lo.ndim == 0 and hi.ndim == 0:
                x = node("Clip", [x, const(f"lo_{i}", lo), const(f"hi_{i}", hi)])
            else:  # per-entry bounds
                x = node("Max", [x, const(f"lo_{i}", lo)])
                x = node("Min", [x, const(f"hi_{i}", hi)])
        else:
            raise ValueError(f"unknown export operator {op.kind!r}")
    # a NaN action becomes 0 and every action is clipped to [-1, 1], as the env applies
    # actions (ActionMapper.process): a NaN or infinite observation cannot leave the range
    x = node("Where", [node("IsNaN", [x]), const("nan_action", 0.0), x])
    x = node("Clip", [x, const("action_lo", -1.0), const("action_hi", 1.0)])
    nodes.append(helper.make_node("Identity", [x], [OUTPUT_NAME], name="output"))
    graph = helper.make_graph(
        nodes,
        "mimic_policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", act_dim])],
        inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="mimicagent",
        doc_string=doc,
    )
    model.ir_version = IR_VERSION
    if metadata:
        helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    return model
