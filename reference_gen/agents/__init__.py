"""The LLM agents: prompt templates and request builders, reply parsers, clients (incl. offline).

:mod:`.requests` builds each role's system prompt and user message from ``prompts/*.md``;
:mod:`.replies` parses what comes back; :mod:`.llm` makes clients (Anthropic, or the offline
client of :mod:`.offline_client`); :mod:`.calls` runs one call with token accounting and the
transcript.
"""
