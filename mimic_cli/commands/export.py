"""``mimic export RUN_DIR --format onnx -o policy.onnx``: a deployable policy file."""

from __future__ import annotations

import argparse
import shlex
import sys
import warnings

from mimic_cli.arguments import user_path

NAME = "export"
HELP = "export a trained policy (student or teacher) to ONNX with a policy.json description"
ORDER = 55


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "run_dir", type=user_path, help="run folder of mimic train / distill (or policy/)"
    )
    p.add_argument("--format", default="onnx", choices=["onnx"], help="file format (onnx)")
    p.add_argument(
        "-o",
        "--out",
        "--output",
        dest="out",
        type=user_path,
        help="output file (default: RUN_DIR/export/policy.onnx)",
    )
    p.add_argument(
        "--description",
        type=user_path,
        help="description file (default: policy.json beside -o)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


def run(args: argparse.Namespace) -> int:
    try:
        from mimic_envs.export import export_policy
    except ModuleNotFoundError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            f"mimic export needs {exc.name}; run `pip install 'mimicagent[export]'`"
        ) from None
    from mimic_envs.output_paths import check_output_file

    out = args.out or args.run_dir / "export" / "policy.onnx"
    check_output_file(out, "-o", make_parents=True)  # before the export: one line naming -o
    if args.description is not None:
        check_output_file(args.description, "--description", make_parents=True)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            result = export_policy(
                args.run_dir, out, fmt=args.format, description=args.description,
                overwrite=args.overwrite,
            )  # fmt: skip
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in {"onnx", "onnxruntime"}:
            raise ImportError(
                f"mimic export needs {exc.name}; run `pip install 'mimicagent[export]'`"
            ) from None
        raise
    for warning in caught:
        if issubclass(warning.category, UserWarning):
            print(f"warning: {warning.message}", file=sys.stderr)
    # the recorded file lost the training motion: the env's reference was written (warned above)
    which = (
        "the reference it was trained on"
        if result.reference_is_training
        else "the env's reference (NOT the one it was trained on)"
    )
    print(
        f"wrote {result.model_path} ({result.trainer} policy, obs_mode {result.obs_mode}, "
        f"{result.obs_dim} -> {result.act_dim}), {result.description_path} and {which}, "
        f"{result.reference_path}"
    )
    model, desc = result.model_path.resolve(), result.description_path.resolve()
    hint = f"python -m mimic_envs.onnx_run {shlex.quote(str(model))}"
    if desc not in (model.with_name("policy.json"), model.with_suffix(".json")):
        hint += f" --description {shlex.quote(str(desc))}"  # not where the runner looks
    print(f"run it: {hint}")
    return 0
