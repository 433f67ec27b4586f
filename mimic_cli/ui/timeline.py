"""Playback at real time and the timeline strip (keyframe markers, failing frames, playhead)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

FPS = 30.0


class Player:
    """Advances a phase slider at real time while playing (a daemon thread).

    Args:
        slider: the viser phase slider (0..1); setting its value redraws the scene.
        duration: returns the motion's duration, s (read every tick: it may change).
    """

    def __init__(self, slider, duration: Callable[[], float]) -> None:
        self.slider = slider
        self.duration = duration
        self.playing = False
        self.loop = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mimic-player", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1.0 / FPS):
            now = time.monotonic()
            dt, last = now - last, now
            if not self.playing:
                continue
            phase = float(self.slider.value) + dt / max(self.duration(), 1e-3)
            if phase > 1.0:
                if self.loop:
                    phase %= 1.0
                else:
                    phase, self.playing = 1.0, False
            try:
                self.slider.value = round(phase, 4)
            except Exception:  # the server is shutting down
                return

    def stop(self) -> None:
        """End the thread."""
        self._stop.set()


def timeline_html(
    phase: float,
    keyframes: Sequence[float],
    selected: int | None,
    failing: np.ndarray,
    num_frames: int,
) -> str:
    """An HTML strip: keyframes (blue ticks, the selected one dark), failing frames (red),
    the playhead (black)."""
    parts = [
        '<div style="position:relative;height:26px;margin:4px 0;background:#e9eef5;'
        'border-radius:4px;overflow:hidden">'
    ]
    last = max(num_frames - 1, 1)
    for t in np.asarray(failing, dtype=int):
        left = 100.0 * t / last
        parts.append(
            f'<div style="position:absolute;left:{left:.2f}%;bottom:0;width:{100.0 / last:.2f}%;'
            'min-width:2px;height:8px;background:#e03131"></div>'
        )
    for i, p in enumerate(keyframes):
        color = "#1c3f94" if i == selected else "#4dabf7"
        parts.append(
            f'<div title="keyframe {i} at phase {p:.3f}" style="position:absolute;'
            f"left:calc({100.0 * p:.2f}% - 3px);top:3px;width:6px;height:14px;"
            f'background:{color};border-radius:2px"></div>'
        )
    parts.append(
        f'<div style="position:absolute;left:{100.0 * phase:.2f}%;top:0;width:2px;height:26px;'
        'background:#111"></div></div>'
    )
    return "".join(parts)
