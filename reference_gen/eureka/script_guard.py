"""Whether the running script would start a search again in each candidate's spawned process:
:mod:`mimic_envs.trainers.script_guard` (moved there so that the trainers' subprocess vec
envs refuse an unguarded script too; ``mimic_envs`` imports nothing of ``reference_gen``)."""

from __future__ import annotations

from mimic_envs.trainers.script_guard import reimported_main_line, unguarded_main_line

__all__ = ["reimported_main_line", "unguarded_main_line"]
