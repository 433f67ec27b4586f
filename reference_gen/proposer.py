"""Automatic skill generation: propose many diverse skills, then generate each one.

Paper, "Automatic Skill Generation": a skill-proposal agent is asked for behaviours that
differ in contact patterns, base motion (translation, rotation, vertical motion), limb
coordination and style / agility; every earlier proposal is appended to the next request so
it does not repeat itself, until the target number of unique skills is reached. Each
proposal carries its motion regime (``tag``; Go2-W: "Active wheel-driven", "Passive
limb-driven" or "Hybrid"), one of six taxonomy categories (our reading of the paper's six:
the diversity axes, :mod:`reference_gen.library.taxonomy`) and an aerial flag. MimicAgent then
runs the harness on each prompt independently (:func:`generate_proposals`, a bounded thread
pool): one :class:`~reference_gen.generation_request.GenerationOptions` for the batch, one
:class:`~reference_gen.generation_request.GenerationRequest` per proposal (its prompt, name and
aerial flag, which the planner sees).

With the offline backend the proposer can only propose the built-in library's skills (and
only those not already in the registry).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import sys
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mimic_envs.ground.files import write_json_atomic
from mimic_envs.references import list_references, mimic_home
from mimic_envs.robots import load as load_robot
from reference_gen.agents import requests as agents
from reference_gen.agents.calls import LLMCallFailed, RunState
from reference_gen.agents.llm import (
    OfflineClient,
    TokenBudget,
    TokenBudgetExceeded,
    check_backend,
    make_client,
    resolve_model,
)
from reference_gen.agents.requests import Proposal
from reference_gen.harness import (
    DEFAULT_TOKEN_BUDGET,
    GenerationOptions,
    GenerationRequest,
    GenerationResult,
    run_generation,
)
from reference_gen.library.taxonomy import UNCATEGORISED, format_taxonomy, taxonomy_counts
from reference_gen.text_table import text_table

DEFAULT_BATCH = 10
"""Skills asked for per proposer call."""


@dataclass
class ProposalBatch:
    """The outcome of :func:`propose_skills`."""

    robot: str
    requested: int
    proposals: list[Proposal] = field(default_factory=list)
    calls: int = 0
    tokens: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    """Why fewer than ``requested`` came back, malformed replies, skipped duplicates..."""
    error: str | None = None
    """The LLM failure that stopped the proposing early (the proposals before it are kept)."""
    model: str = ""

    def taxonomy(self) -> dict[str, dict[str, int]]:
        """Proposals per regime, per category and per (regime, category) cell."""
        return taxonomy_counts(((p.tag, p.category) for p in self.proposals), self.robot)

    def taxonomy_table(self) -> str:
        """The per-category x per-regime count table (the paper's taxonomy figure as text)."""
        return format_taxonomy(((p.tag, p.category) for p in self.proposals), self.robot)

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "requested": self.requested,
            "proposals": [p.to_dict() for p in self.proposals],
            "taxonomy": self.taxonomy(),
            "calls": self.calls,
            "tokens": self.tokens,
            "notes": self.notes,
            "error": self.error,
            "model": self.model,
        }


@dataclass
class SkillOutcome:
    """One proposed skill after generation: its result, or the error that stopped it."""

    proposal: Proposal
    result: GenerationResult | None = None
    error: str | None = None

    @property
    def passed(self) -> bool:
        return self.result is not None and self.result.passed

    def to_dict(self) -> dict[str, Any]:
        r = self.result
        return {
            **self.proposal.to_dict(),
            "passed": self.passed,
            "loops_used": r.loops_used if r else None,
            "passed_at_loop": r.passed_at_loop if r else None,
            "tokens": r.tokens.get("total", 0) if r else 0,
            "stop_reason": r.stop_reason if r else None,
            "env_id": r.env_id if r else None,
            "path": str(r.path) if r and r.path else None,
            "transcript_path": str(r.transcript_path) if r and r.transcript_path else None,
            "error": self.error,
        }


def _client_for(client: Any, backend: str | None, model: str | None) -> tuple[Any, str, str]:
    """(client, model, backend); a client passed in is ``"custom"`` unless ``backend`` names it."""
    if client is None:
        backend = check_backend(backend or "anthropic")
        client = make_client(backend, model)
    elif backend is None:
        backend = "custom"
    if isinstance(client, OfflineClient):
        backend = "offline"
    return client, resolve_model(backend, model), backend


def propose_skills(
    robot: str,
    n: int,
    *,
    client: Any = None,
    backend: str | None = None,
    model: str | None = None,
    batch_size: int = DEFAULT_BATCH,
    existing: Sequence[str] | None = None,
    max_stalls: int = 2,
    token_budget: int | None = DEFAULT_TOKEN_BUDGET,
    on_batch: Callable[[list[Proposal]], None] | None = None,
    on_start: Callable[[str], None] | None = None,
) -> ProposalBatch:
    """Ask the skill_proposer agent for ``n`` unique skills, in batches.

    Args:
        robot: ``"go2"`` or ``"go2w"``.
        n: number of unique skills wanted.
        client: LLM client; built from ``backend`` when None.
        backend: ``"anthropic"`` (default) or ``"offline"`` (built-in library skills only).
        model: model id.
        batch_size: skills asked for per call.
        existing: names to avoid (default: every skill of ``robot`` in the registry).
        max_stalls: stop after this many consecutive calls that brought nothing new.
        token_budget: tokens the proposal calls may use in all.
        on_batch: called with the new proposals of each call.
        on_start: called with the model id once the client is made (before the first call).

    Returns:
        The :class:`ProposalBatch` (possibly fewer than ``n`` proposals; ``notes`` says why,
        and ``error`` names the LLM failure that stopped it, if one did). A reply cut off at
        ``max_tokens`` halves the number of skills asked for per call from then on; the
        problem with an unusable reply is told to the next call.

    Raises:
        ValueError: ``n`` or ``batch_size`` below 1, unknown robot or backend.
        MissingAPIKeyError: anthropic backend without credentials.
        LLMRequestError: the API refused the first call for good (key, model, request).
    """
    if n < 1 or batch_size < 1:
        raise ValueError(f"n and batch_size must be >= 1, got n={n}, batch_size={batch_size}")
    spec = load_robot(robot)
    client, model, backend = _client_for(client, backend, model)
    if on_start is not None:
        on_start(model)
    if existing is None:
        existing = [e.skill for e in list_references(spec.name)]
    seen: dict[str, str] = {name.lower(): "existing" for name in existing}
    already: list[tuple[str, str]] = [(name, "already in the registry") for name in existing]
    out = ProposalBatch(spec.name, n, model=model)
    run = RunState(client, model, TokenBudget(token_budget), [], None)
    stalls = 0
    ask = batch_size
    problem: str | None = None
    stopped = False
    while len(out.proposals) < n and stalls < max_stalls:
        count = min(ask, n - len(out.proposals))
        tags = Counter(p.tag for p in out.proposals)
        categories = Counter(p.category for p in out.proposals if p.category)
        request = agents.skill_proposer_request(
            spec,
            count,
            already,
            tag_counts=dict(tags),
            category_counts=dict(categories),
            problem=problem,
        )
        try:
            text = run.call(request)
        except TokenBudgetExceeded as exc:
            out.notes.append(str(exc))
            stopped = True
            break
        except LLMCallFailed as exc:  # LLMRequestError (first call) propagates
            out.error = (
                f"call {len(run.calls)} failed: {exc}; kept the {len(out.proposals)} "
                "proposal(s) made before it"
            )
            stopped = True
            break
        finally:
            out.calls = len(run.calls)
        stop = run.last_stop_reason
        problem = None
        try:
            items, problems = agents.parse_proposals(text, spec.name, stop)
        except agents.ReplyFormatError as exc:
            out.notes.append(f"call {out.calls}: malformed reply ({exc})")
            problem = str(exc)
            if stop == "max_tokens" and ask > 1:
                ask = max(1, count // 2)
                out.notes.append(
                    f"call {out.calls}: the reply was cut off at the max_tokens limit; asking "
                    f"for {ask} skill(s) per call from now on"
                )
            else:
                stalls += 1
            continue
        out.notes.extend(f"call {out.calls}: {p}" for p in problems)
        new = []
        for p in items:
            key = p.name.lower()
            if key in seen:
                out.notes.append(f"call {out.calls}: duplicate {p.name} skipped")
                continue
            seen[key] = p.tag
            already.append((p.name, f"{p.tag}; {p.category or 'no category'}"))
            new.append(p)
            if len(out.proposals) + len(new) >= n:
                break
        out.proposals.extend(new)
        if on_batch is not None and new:
            on_batch(new)
        stalls = 0 if new else stalls + 1
    t = run.tokens()
    out.tokens = {"input": t["input"], "output": t["output"], "total": t["total"]}
    if len(out.proposals) < n and not stopped:
        if backend == "offline":
            from reference_gen.agents.llm import library_records

            lib = [r.skill for r in library_records(spec.name)]
            taken = sum(
                1 for skill in lib if skill.lower() in seen and seen[skill.lower()] == "existing"
            )
            out.notes.append(
                f"the offline backend can only propose the built-in library's {len(lib)} "
                f"{spec.name} skills, and {taken} of them are already registered; set "
                "ANTHROPIC_API_KEY and use --backend anthropic to propose new skills"
            )
        else:
            out.notes.append(
                f"only {len(out.proposals)} unique skills after {out.calls} call(s) "
                f"({max_stalls} call(s) in a row brought nothing new)"
            )
    return out


class _Progress:
    """tqdm when installed, else one line per finished skill on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.done = 0
        self.enabled = enabled
        self.bar = None
        self._lock = threading.Lock()
        if enabled:
            try:
                from tqdm import tqdm

                from mimic_envs.progress import paced_tqdm

                self.bar = paced_tqdm(tqdm, total=total, desc="generating skills", unit="skill")
            except ImportError:
                self.bar = None

    def update(self, outcome: SkillOutcome) -> None:
        with self._lock:
            self.done += 1
            if not self.enabled:
                return
            verdict = "pass" if outcome.passed else ("error" if outcome.error else "fail")
            if self.bar is not None:
                self.bar.set_postfix_str(f"{outcome.proposal.name}: {verdict}")
                self.bar.update(1)
            else:
                print(
                    f"[{self.done}/{self.total}] {outcome.proposal.name}: {verdict}",
                    file=sys.stderr,
                )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def generate_proposals(
    proposals: Sequence[Proposal],
    robot: str,
    options: GenerationOptions | None = None,
    *,
    client: Any = None,
    concurrency: int = 4,
    progress: bool = True,
) -> list[SkillOutcome]:
    """Run :func:`reference_gen.harness.run_generation` on every proposal, ``concurrency`` at
    a time: one :class:`GenerationRequest` per proposal (its prompt, name and aerial flag) with
    the batch's ``options`` (default :class:`GenerationOptions`).

    A skill that raises (name taken, prompt unknown offline, API refusal) becomes an outcome
    with ``error`` set; the others go on. Outcomes come back in the proposals' order. The
    client is built once from ``options.backend`` when none is passed.

    Raises:
        ValueError: ``concurrency`` below 1.
        IsolationUnavailableError: no seccomp here and not ``options.unsafe_no_isolation``.
    """
    if concurrency < 1:
        raise ValueError(f"concurrency must be >= 1, got {concurrency}")
    from reference_gen.sandbox import require_isolation

    options = options or GenerationOptions()
    require_isolation(options.unsafe_no_isolation)
    client, model, backend = _client_for(client, options.backend, options.model)
    options = dataclasses.replace(options, backend=backend, model=model)  # one client for all
    bar = _Progress(len(proposals), progress)

    def one(p: Proposal) -> SkillOutcome:
        try:
            request = GenerationRequest(
                p.prompt, robot, name=p.name, aerial=p.aerial, options=options
            )
            return SkillOutcome(p, run_generation(request, client=client))
        except Exception as exc:
            return SkillOutcome(p, error=f"{type(exc).__name__}: {exc}")

    outcomes: dict[int, SkillOutcome] = {}
    try:
        with ThreadPoolExecutor(max_workers=concurrency) as pool:
            futures = {pool.submit(one, p): i for i, p in enumerate(proposals)}
            for fut in as_completed(futures):
                outcome = fut.result()
                outcomes[futures[fut]] = outcome
                bar.update(outcome)
    finally:
        bar.close()
    return [outcomes[i] for i in range(len(proposals))]


def summarize(
    outcomes: Sequence[SkillOutcome], max_loops: int, robot: str = "go2w"
) -> dict[str, Any]:
    """Aggregate figures: pass rate, cumulative pass rate per loop, tokens, regimes (``tags``),
    categories and the regime x category ``taxonomy`` counts."""
    n = len(outcomes)
    by_loop = []
    for i in range(max_loops + 1):
        k = sum(
            1
            for o in outcomes
            if o.result is not None
            and o.result.passed_at_loop is not None
            and o.result.passed_at_loop <= i
        )
        by_loop.append(k / n if n else 0.0)
    return {
        "skills": n,
        "passed": sum(o.passed for o in outcomes),
        "pass_rate": (sum(o.passed for o in outcomes) / n) if n else 0.0,
        "pass_rate_by_loop": by_loop,
        "errors": sum(o.error is not None for o in outcomes),
        "tokens": sum(o.result.tokens.get("total", 0) for o in outcomes if o.result),
        "tags": dict(Counter(o.proposal.tag for o in outcomes)),
        "categories": dict(Counter(o.proposal.category or UNCATEGORISED for o in outcomes)),
        "taxonomy": taxonomy_counts(
            ((o.proposal.tag, o.proposal.category) for o in outcomes), robot
        ),
    }


def format_table(outcomes: Sequence[SkillOutcome]) -> str:
    """The plain-text summary table: name, regime, category, aerial, passed, loops, tokens,
    env id."""
    rows = [("name", "regime", "category", "aerial", "passed", "loops", "tokens", "env id / note")]
    for o in outcomes:
        r = o.result
        if r is None:
            rows.append(
                (
                    o.proposal.name,
                    o.proposal.tag,
                    o.proposal.category or "-",
                    str(o.proposal.aerial),
                    "error",
                    "-",
                    "0",
                    (o.error or "")[:70],
                )
            )
            continue
        loops = str(r.passed_at_loop) if r.passed else f"{r.loops_used} (no pass)"
        note = r.env_id or r.stop_reason[:70]
        rows.append(
            (
                o.proposal.name,
                o.proposal.tag,
                o.proposal.category or "-",
                str(o.proposal.aerial),
                "yes" if r.passed else "no",
                loops,
                f"{r.tokens.get('total', 0):,}",
                note,
            )
        )
    return text_table(rows)


def default_summary_path(robot: str) -> Path:
    """``<MIMIC_HOME>/proposals/<robot>-<UTC timestamp>.json``."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    return mimic_home() / "proposals" / f"{robot}-{stamp}.json"


def write_summary(data: dict[str, Any], path: Path) -> Path:
    """Write the JSON summary atomically."""
    return write_json_atomic(Path(path), data, indent=1)
