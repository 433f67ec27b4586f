"""``mimic propose --robot go2w --n 65``: propose many diverse skills and generate each one.

The skill-proposal agent proposes skills that differ in contact patterns, base translation,
base rotation, vertical motion, limb coordination and style / agility (in batches, each call
seeing every earlier proposal), each tagged with its motion regime and one of those six
categories; the command prints the proposals and their counts per regime and per category
(the paper's taxonomy figure, as a table). Then the harness generates each one,
``--concurrency`` at a time, with a progress bar. Prints a summary table and writes a JSON
summary (``--out``: checked before the first LLM call; an existing file is replaced only
with ``--overwrite``). ``--dry-run`` only proposes. With ``--backend offline`` only the
built-in library's skills can be proposed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mimic_cli.arguments import user_path

NAME = "propose"
HELP = "propose N diverse skills with the LLM and generate a reference for each"
ORDER = 21

_BACKENDS = ("anthropic", "offline")
_MODES = ("harness", "direct")
_CONFIGS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7")  # as mimic generate


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="go2w", help="go2 or go2w (default go2w)")
    p.add_argument("--n", type=int, default=65, help="number of skills (default 65, as the paper)")
    p.add_argument(
        "--backend",
        choices=_BACKENDS,
        default="anthropic",
        help="anthropic (default; needs ANTHROPIC_API_KEY or ANTHROPIC_AUTH_TOKEN) or offline "
        "(built-in skills only)",
    )
    p.add_argument("--model", help="model id (default $MIMIC_MODEL or the built-in default)")
    p.add_argument(
        "--concurrency", type=int, default=4, help="skills generated at once (default: 4)"
    )
    p.add_argument(
        "--batch-size", type=int, default=10, help="skills asked for per call (default: 10)"
    )
    p.add_argument("--dry-run", action="store_true", help="only propose; generate nothing")
    p.add_argument("--max-loops", type=int, default=3, help="repair loops per skill (default: 3)")
    p.add_argument(
        "--mode",
        choices=_MODES,
        default="harness",
        help="harness (default: planner + repair loop) or direct (one zero-shot coder call), "
        "as mimic generate",
    )
    p.add_argument(
        "--config",
        choices=_CONFIGS,
        default="C4",
        help="unit-test configuration (as mimic generate): C0-C5 the paper's, C6 + slip, "
        "C7 + joint speed and dynamics; default C4",
    )
    p.add_argument(
        "--token-budget",
        type=int,
        default=400_000,
        help="tokens per skill (default: 400000; 0 = no limit)",
    )
    p.add_argument(
        "--out",
        type=user_path,
        help="JSON summary path (default: $MIMIC_HOME/proposals/<robot>-<UTC time>.json)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--unsafe-no-isolation",
        action="store_true",
        help="run LLM-written code even where the sandbox cannot use seccomp (not recommended)",
    )


def _proposal_table(proposals: list) -> str:
    rows = [("name", "regime", "category", "aerial", "prompt")]
    rows += [(p.name, p.tag, p.category or "-", str(p.aerial), p.prompt) for p in proposals]
    w = [max(len(r[c]) for r in rows) for c in range(4)]
    return "\n".join("  ".join(f"{r[c]:<{w[c]}}" for c in range(4)) + f"  {r[4]}" for r in rows)


def run(args: argparse.Namespace) -> int:
    from reference_gen.agents.llm import notify_retries, retry_printer

    with notify_retries(retry_printer()):  # one stderr line per retried API call
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from mimic_envs.output_paths import check_output_file
    from reference_gen import proposer
    from reference_gen.harness import GenerationOptions

    if args.n < 1:
        raise ValueError(f"--n must be >= 1, got {args.n}")
    # where the summary goes, checked before any LLM call (it is written at the end)
    out = check_output_file(
        args.out or proposer.default_summary_path(args.robot),
        "--out",
        overwrite=args.overwrite or args.out is None,
        make_parents=True,
    )
    options = GenerationOptions(  # checked before any proposal call
        backend=args.backend,
        model=args.model,
        mode=args.mode,
        config=args.config,
        max_loops=args.max_loops,
        token_budget=args.token_budget or None,
        unsafe_no_isolation=args.unsafe_no_isolation,
    )
    batch = proposer.propose_skills(
        args.robot,
        args.n,
        backend=args.backend,
        model=args.model,
        batch_size=args.batch_size,
        on_start=lambda model: print(f"model: {model}", file=sys.stderr),  # once a key is found
        token_budget=None,  # bounded by the number of calls: about n / batch-size
    )
    pt = batch.tokens
    print(
        f"proposed {len(batch.proposals)} of {args.n} skills in {batch.calls} call(s), "
        f"{pt.get('total', 0):,} tokens ({pt.get('input', 0):,} in / {pt.get('output', 0):,} out)"
    )
    for note in batch.notes:
        print(f"note: {note}", file=sys.stderr)
    if batch.error:
        print(f"error: proposing stopped early: {batch.error}", file=sys.stderr)
    if batch.proposals:
        print(_proposal_table(batch.proposals))
        print(f"\ntaxonomy of the {len(batch.proposals)} proposed skills (regime x category):")
        print(batch.taxonomy_table())
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    summary: dict = {"args": settings, "proposals": batch.to_dict()}
    outcomes = []
    if not args.dry_run and batch.proposals:
        outcomes = proposer.generate_proposals(
            batch.proposals,
            args.robot,
            options,
            concurrency=args.concurrency,
            progress=not args.no_progress,
        )
        print(proposer.format_table(outcomes))
        agg = proposer.summarize(outcomes, args.max_loops, args.robot)
        by_loop = ", ".join(f"loop {i}: {r:.0%}" for i, r in enumerate(agg["pass_rate_by_loop"]))
        total = agg["tokens"] + pt.get("total", 0)
        print(
            f"passed {agg['passed']}/{agg['skills']} ({agg['pass_rate']:.0%}); cumulative "
            f"{by_loop}; {total:,} tokens ({pt.get('total', 0):,} proposing, "
            f"{agg['tokens']:,} generating); tags {json.dumps(agg['tags'])}"
        )
        summary["summary"] = agg
        summary["skills"] = [o.to_dict() for o in outcomes]
    path = proposer.write_summary(summary, out)
    print(f"summary: {path}")
    if batch.error:
        return 1
    if args.dry_run:
        return 0 if batch.proposals else 1
    return 0 if any(o.passed for o in outcomes) else 1
