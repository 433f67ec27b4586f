"""Up-front checks that the modules of an optional extra are installed.

A command that needs an extra (``[train]``'s torch and stable-baselines3, ``[render]``'s
imageio) checks for its modules before it starts any work, so that a missing one is one line
naming the extra to install, not a ``No module named ...`` after minutes of work. The check
looks the modules up (:func:`importlib.util.find_spec`) without importing them.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterable

TRAIN_INSTALL = "pip install torch==2.13.0 && pip install 'mimicagent[train]'"
"""Installs the ``[train]`` extra (torch's CPU build first: the extra would pull a CUDA one)."""
RENDER_INSTALL = "pip install 'mimicagent[render]'"
"""Installs the ``[render]`` extra (imageio, imageio-ffmpeg)."""
TRAIN_RENDER_INSTALL = "pip install torch==2.13.0 && pip install 'mimicagent[train,render]'"
"""Installs both the ``[train]`` and the ``[render]`` extra."""
TRAIN_MODULES = ("torch", "stable_baselines3")
"""What ``sb3-ppo`` training and loading need of the ``[train]`` extra."""


def missing_modules(modules: Iterable[str]) -> list[str]:
    """The top-level modules among ``modules`` that are not installed, in order."""
    return [name for name in modules if importlib.util.find_spec(name) is None]


def require_modules(what: str, modules: Iterable[str], install: str = TRAIN_INSTALL) -> None:
    """Raise one ImportError line, ``<what> needs <modules>, which ... not installed; run
    `<install>```, when one of ``modules`` (top-level names) is not installed.

    Raises:
        ImportError: some of ``modules`` are missing (all of them are named).
    """
    missing = missing_modules(modules)
    if not missing:
        return
    names = missing[0] if len(missing) == 1 else ", ".join(missing[:-1]) + " and " + missing[-1]
    verb = "is" if len(missing) == 1 else "are"
    raise ImportError(f"{what} needs {names}, which {verb} not installed; run `{install}`")
