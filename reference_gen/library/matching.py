"""Which built-in skill a free-text prompt asks for: keyword matching over the catalogue.

Used by the offline LLM backend and ``mimic demo``: :func:`match_prompt` returns the
:class:`~reference_gen.library.catalogue.SkillRecord` a prompt describes, or None.
"""

from __future__ import annotations

import re

from reference_gen.library.catalogue import SkillRecord, list_skills, snake_case


def _stem(word: str) -> str:
    """Crude suffix stripping, applied alike to prompts and keywords (flips/flipping -> flip)."""
    for suffix in ("ing", "ed", "es", "s"):
        if word.endswith(suffix) and len(word) - len(suffix) >= 3:
            word = word[: -len(suffix)]
            break
    if len(word) > 3 and word.endswith("e"):
        word = word[:-1]
    if len(word) > 3 and word[-1] == word[-2] and word[-1] not in "aeiouls":
        word = word[:-1]  # spinn -> spin, trott -> trot
    return word


def _tokens(text: str) -> list[str]:
    text = text.lower().replace("°", " deg ").replace("º", " deg ")
    return [_stem(w) for w in re.findall(r"[a-z]+|[0-9]+", text)]


def _phrase(text: str) -> tuple[bool, list[tuple[str, bool]]]:
    """Keyword phrase -> (anywhere, [(stem, is_prefix)])."""
    anywhere = "+" in text
    out = []
    for w in text.lower().replace("+", " ").split():
        prefix = w.endswith("*")
        w = w.rstrip("*")
        out.append((w if prefix else _stem(w), prefix))
    return anywhere, out


def _hit(tok: str, word: str, prefix: bool) -> bool:
    return tok.startswith(word) if prefix else tok == word


def _phrase_matches(phrase: tuple[bool, list[tuple[str, bool]]], tokens: list[str]) -> bool:
    """Set phrase: every word occurs somewhere. Ordered phrase: the words occur in order
    within len(phrase) + 3 consecutive tokens."""
    anywhere, words = phrase
    if anywhere:
        return all(any(_hit(t, *w) for t in tokens) for w in words)
    span = len(words) + 3
    for start, tok in enumerate(tokens):
        if not _hit(tok, *words[0]):
            continue
        i, k = start + 1, 1
        while k < len(words) and i < min(len(tokens), start + span):
            if _hit(tokens[i], *words[k]):
                k += 1
            i += 1
        if k == len(words):
            return True
    return False


def _phrases(record: SkillRecord) -> list[tuple[bool, list[tuple[str, bool]]]]:
    words = re.findall(r"[A-Z][a-z]*", record.skill)
    names = [" ".join(words), "".join(words)] if len(words) > 1 else [words[0]]
    return [_phrase(p) for p in (*names, *record.keywords)]


def match_score(prompt: str, record: SkillRecord) -> int:
    """How strongly ``prompt`` asks for ``record``: the summed length of its matching keyword
    phrases (0: no match or vetoed by an ``exclude`` phrase)."""
    tokens = _tokens(prompt)
    if any(_phrase_matches(_phrase(p), tokens) for p in record.exclude):
        return 0
    return sum(len(p[1]) for p in _phrases(record) if _phrase_matches(p, tokens))


def match_prompt(prompt: str, robot: str) -> SkillRecord | None:
    """The built-in skill of ``robot`` that ``prompt`` describes, or None.

    The canonical prompt or the skill name always match. Otherwise keyword phrases are scored
    (:func:`match_score`); the best-scoring skill wins, and a tie between different skills
    (an ambiguous prompt such as "do a flip") or no match at all gives None. An unknown robot
    gives None.

    >>> match_prompt("the wheeled quadruped performs a full front flip and lands on all four "
    ...              "wheels", "go2w").skill
    'FrontFlip'
    """
    try:
        records = list_skills(robot)
    except ValueError:
        return None
    text = " ".join(str(prompt).split()).strip().lower()
    for r in records:
        if text in (r.prompt.lower(), r.skill.lower(), snake_case(r.skill).replace("_", " ")):
            return r
    scored = sorted(((match_score(text, r), i) for i, r in enumerate(records)), reverse=True)
    if not scored or scored[0][0] == 0:
        return None
    if len(scored) > 1 and scored[1][0] == scored[0][0]:
        return None
    return records[scored[0][1]]
