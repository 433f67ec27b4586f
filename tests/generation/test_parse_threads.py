"""Programs are parsed one thread at a time: CPython 3.11's ``ast.parse`` is not safe from
several threads at once (a rare ``SystemError: AST constructor recursion depth mismatch``), and
the Eureka reward check parses in a thread pool."""

import ast
import threading
import time
from concurrent.futures import ThreadPoolExecutor

from reference_gen.eureka import reward_program
from reference_gen.sandbox import static

PROGRAM = "def trajectory(t):\n    return t\n"


def most_parsing_at_once(monkeypatch, jobs) -> int:
    """Run ``jobs`` (callables) on 4 threads with a slow ``ast.parse``; the most threads
    that were inside it at the same time."""
    inside, most = 0, 0
    count = threading.Lock()
    real_parse = ast.parse

    def slow_parse(*args, **kwargs):
        nonlocal inside, most
        with count:
            inside += 1
            most = max(most, inside)
        time.sleep(0.01)  # long enough for the other threads to arrive
        try:
            return real_parse(*args, **kwargs)
        finally:
            with count:
                inside -= 1

    monkeypatch.setattr(ast, "parse", slow_parse)
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda job: job(), jobs))
    return most


def test_static_checks_in_threads_never_parse_at_the_same_time(monkeypatch):
    jobs = [lambda: static.check_source(PROGRAM, 100_000)] * 8
    assert most_parsing_at_once(monkeypatch, jobs) == 1


def test_reward_program_checks_and_sandbox_checks_share_the_lock(monkeypatch):
    """The Eureka runner checks a reward program (reward_program.static_problems) in one
    thread while another thread's runner is in the sandbox's static check: a suite run failed
    on exactly that pair."""
    jobs = [lambda: static.check_source(PROGRAM, 100_000),
            lambda: reward_program.static_problems(PROGRAM)] * 4  # fmt: skip
    assert most_parsing_at_once(monkeypatch, jobs) == 1
