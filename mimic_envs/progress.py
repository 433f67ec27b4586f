"""Progress bars paced for where they are written: as tqdm's default on a terminal, about once
a minute into a log file.

tqdm redraws a bar up to ten times a second, and at every ``set_postfix``; each redraw is a
carriage return and a new line of figures. On a terminal that is one line that changes; where
stderr goes to a file (``mimic train ... 2> train.log``) or a pipe, every redraw stays in it
(890 KB in 12 minutes of training). :func:`paced_tqdm` gives the bars of every command
(training, rendering, proposing, the Eureka search) the same pacing, so that a log keeps a
readable trace: one line a minute, and the last state when the bar closes.
"""

from __future__ import annotations

import functools
import sys
from typing import Any, TextIO

__all__ = ["LOG_INTERVAL_S", "paced_tqdm", "tqdm_options"]

LOG_INTERVAL_S = 60.0
"""Seconds between two redraws of a bar whose stream is not a terminal."""


def _is_terminal(stream: TextIO | None) -> bool:
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def tqdm_options(stream: TextIO | None = None) -> dict[str, Any]:
    """Keyword arguments for ``tqdm(...)`` that pace its redraws for ``stream`` (default:
    ``sys.stderr``, where tqdm writes): none on a terminal (tqdm's own pacing), else
    ``mininterval`` and ``maxinterval`` of :data:`LOG_INTERVAL_S` (both: tqdm's monitor thread
    would otherwise redraw a bar every ``maxinterval``, 10 s). In a Jupyter kernel a bar is a
    widget that redraws in place: none there either."""
    if "ipykernel" in sys.modules or _is_terminal(sys.stderr if stream is None else stream):
        return {}
    return {"mininterval": LOG_INTERVAL_S, "maxinterval": LOG_INTERVAL_S}


@functools.cache
def _paced_class(tqdm_class: type) -> type:
    """``tqdm_class`` whose postfix and description changes wait for the next paced redraw
    (tqdm redraws at each of them by default, whatever ``mininterval`` says)."""

    class Paced(tqdm_class):  # type: ignore[misc, valid-type]
        def set_postfix(self, ordered_dict: Any = None, refresh: bool = True, **kw: Any) -> None:
            super().set_postfix(ordered_dict, refresh=False, **kw)

        def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
            super().set_postfix_str(s, refresh=False)

        def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
            super().set_description(desc, refresh=False)

        def set_description_str(self, desc: str | None = None, refresh: bool = True) -> None:
            super().set_description_str(desc, refresh=False)

    Paced.__name__ = Paced.__qualname__ = f"Paced{tqdm_class.__name__}"
    return Paced


def paced_tqdm(tqdm_class: type | None = None, **kwargs: Any) -> Any:
    """``tqdm_class(**kwargs)`` (default: ``tqdm.auto.tqdm``), paced for the stream it writes
    to (``kwargs["file"]``, else stderr): unchanged on a terminal; elsewhere redrawn at most
    every :data:`LOG_INTERVAL_S` (:func:`tqdm_options`), postfix and description changes
    included, and once more when it closes.

    Raises:
        ImportError: ``tqdm_class`` is None and tqdm is not installed.
    """
    if tqdm_class is None:
        from tqdm.auto import tqdm as tqdm_class
    options = tqdm_options(kwargs.get("file"))
    if not options:
        return tqdm_class(**kwargs)
    return _paced_class(tqdm_class)(**{**kwargs, **options})
