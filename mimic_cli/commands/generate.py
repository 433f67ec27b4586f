"""``mimic generate "PROMPT" --robot go2w``: a reference trajectory from a skill prompt.

Runs the MimicAgent harness (planner -> coder -> sandboxed execution + unit tests ->
diagnosis -> modifier, at most ``--max-loops`` repairs), prints the plan and each attempt's
verdict and tokens, saves a passing reference to the user registry and prints the env id that
now exists. Exit status: 0 passed, 1 never passed, 2 usage error (unknown prompt offline,
missing API key, name taken, ...).
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
from typing import Any, TextIO

NAME = "generate"
HELP = "generate a reference trajectory from a skill prompt with the LLM harness"
DESCRIPTION = (
    "Turn a skill prompt into a reference trajectory: plan, write a trajectory program, execute "
    "it kinematically in a sandbox, unit-test it and repair it. A passing reference is saved to "
    "the user registry ($MIMIC_HOME/references) and becomes the env id Mimic<Robot>-<Skill>-v0."
)
ORDER = 20

# Kept literal so that `mimic --help` imports no LLM or MuJoCo code.
_BACKENDS = ("anthropic", "offline")
_MODES = ("harness", "direct")
_CONFIGS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("prompt", help='the skill, e.g. "do a front flip and land on all four wheels"')
    p.add_argument("--robot", default="go2w", help="go2 or go2w (default go2w)")
    p.add_argument("--name", help="CamelCase skill name (default: proposed by the planner)")
    p.add_argument(
        "--backend",
        choices=_BACKENDS,
        default="anthropic",
        help="anthropic (default; needs ANTHROPIC_API_KEY or ANTHROPIC_AUTH_TOKEN) or offline "
        "(built-in skills only)",
    )
    p.add_argument("--model", help="model id (default $MIMIC_MODEL or the built-in default)")
    p.add_argument("--max-loops", type=int, default=3, help="repair loops (default 3)")
    p.add_argument(
        "--mode",
        choices=_MODES,
        default="harness",
        help="harness (planner + repair loop) or direct (one zero-shot coder call)",
    )
    p.add_argument(
        "--config",
        choices=_CONFIGS,
        default="C4",
        help="unit-test configuration (default C4; C6 adds slip, C7 joint speed and dynamics)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing reference")
    p.add_argument(
        "--token-budget",
        type=int,
        default=400_000,
        help="stop the run after this many tokens (default 400000; 0 = no limit)",
    )
    p.add_argument("--no-save", action="store_true", help="do not save anything")
    p.add_argument(
        "--save-failed", action="store_true", help="save the last reference even if it failed"
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as JSON (progress goes to stderr)"
    )
    p.add_argument(
        "--unsafe-no-isolation",
        action="store_true",
        help="run LLM-written code even where the sandbox cannot use seccomp (not recommended)",
    )


class _Printer:
    """Progress of one run, printed as it happens.

    ``robot``, ``named`` (a --name was given) and ``save`` let the plan's line say why the
    skill got another name than the planner's: that one is taken.
    """

    def __init__(
        self, out: TextIO, robot: str = "go2w", *, named: bool = False, save: bool = True
    ) -> None:
        self.out, self.robot, self.named, self.save = out, robot, named, save

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        from mimic_cli.report_text import format_unit_tests

        w = self.out
        if kind == "started":
            print(f"model: {data['model']}", file=w)
        elif kind == "plan":
            renamed = (
                None
                if self.named
                else renamed_line(self.robot, data["name"], data["plan"], self.save)
            )
            if renamed:
                print(renamed, file=w)
            print(f"plan for {data['name']}:", file=w)
            print(textwrap.indent(data["plan"], "  "), file=w)
        elif kind == "skill_tests":
            if data.get("error"):
                print(f"skill-specific tests not used: {data['error']}", file=w)
            else:
                print(f"skill-specific tests: {', '.join(data['names'])}", file=w)
        elif kind == "call":
            stop = data.get("stop_reason")
            cut = {"max_tokens": "; cut off at max_tokens", "refusal": "; refused"}.get(stop, "")
            print(
                f"  [{data['role']}] {data['input_tokens']:,} in / {data['output_tokens']:,} out "
                f"tokens, {data['seconds']:.1f} s (run total {data['total_tokens']:,}){cut}",
                file=w,
            )
        elif kind == "attempt":
            i = data["index"]
            label = "first attempt" if i == 0 else f"after repair loop {i}"
            print(f"attempt {i} ({label}):", file=w)
            text = format_unit_tests(data["report"]) if "report" in data else data["summary"]
            print(textwrap.indent(text, "  "), file=w)
            if data.get("aerial_note"):
                print(textwrap.indent(data["aerial_note"], "  "), file=w)
        elif kind == "plan_revised":
            print(f"plan revised by the modifier for attempt {data['index']}:", file=w)
            print(textwrap.indent(data["plan"], "  "), file=w)
        w.flush()


def renamed_line(robot: str, name: str, plan: str, save: bool = True) -> str | None:
    """``name X is taken (built-in); saving as X2 (--name to choose)`` when the harness named
    the skill ``name`` because the plan's ``NAME:`` (X) is taken, else None."""
    from mimic_envs import references
    from reference_gen.agents.replies import parse_plan

    proposed = parse_plan(plan).name
    if not proposed or proposed == name or not name.startswith(proposed):
        return None
    where = "yours" if references.find(robot, proposed, source="user") else "built-in"
    verb = "saving as" if save else "naming it"
    return f"name {proposed} is taken ({where}); {verb} {name} (--name to choose)"


def request_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~reference_gen.harness.GenerationRequest` the command line asks for."""
    from reference_gen.harness import GenerationOptions, GenerationRequest

    options = GenerationOptions(
        backend=args.backend,
        model=args.model,
        mode=args.mode,
        config=args.config,
        max_loops=args.max_loops,
        token_budget=args.token_budget or None,
        save=not args.no_save,
        overwrite=args.overwrite,
        save_failed=args.save_failed,
        unsafe_no_isolation=args.unsafe_no_isolation,
    )
    return GenerationRequest(args.prompt, args.robot, name=args.name, options=options)


def run(args: argparse.Namespace) -> int:
    from reference_gen.agents.llm import notify_retries, retry_printer
    from reference_gen.harness import run_generation

    status = sys.stderr if args.json else sys.stdout
    printer = _Printer(status, args.robot, named=args.name is not None, save=not args.no_save)
    request = request_from_args(args)  # bad arguments, a missing key: before the model line
    with notify_retries(retry_printer()):  # one stderr line per retried API call
        result = run_generation(request, on_event=printer)
    if args.json:
        print(json.dumps(result.to_dict(), indent=1))
        return 0 if result.passed else 1
    t = result.tokens
    verdict = "PASSED" if result.passed else "FAILED"
    where = f"at attempt {result.passed_at_loop}" if result.passed else f"({result.stop_reason})"
    print(
        f"{verdict} {where}; {result.loops_used} repair loop(s), {t.get('total', 0):,} tokens "
        f"({t.get('input', 0):,} in / {t.get('output', 0):,} out), {result.seconds:.1f} s"
    )
    if result.path is not None:
        print(f"saved {result.path}")
        print(f"env id: {result.env_id}  (gym.make({result.env_id!r}))")
    if result.transcript_path is not None:
        print(f"transcript: {result.transcript_path}")
    return 0 if result.passed else 1
