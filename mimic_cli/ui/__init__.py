"""Browser tools on viser: the keyframe editor (``mimic keyframe``) and the reference / policy
viewer (``mimic view``). Needs the ``[ui]`` extra (``pip install 'mimicagent[ui]'``)."""

from __future__ import annotations

UI_EXTRA_HINT = "pip install 'mimicagent[ui]'"


def require_viser():
    """Import viser, or raise ImportError saying which extra to install."""
    try:
        import viser
    except ModuleNotFoundError:
        raise ImportError(
            f"the browser tools need viser, which is not installed; run `{UI_EXTRA_HINT}`"
        ) from None
    return viser


def start_server(host: str, port: int):
    """A quiet ``viser.ViserServer`` on ``host:port``; returns it and its URL."""
    viser = require_viser()
    server = viser.ViserServer(host=host, port=port, verbose=False)
    shown = "localhost" if host in ("0.0.0.0", "127.0.0.1", "::") else host
    return server, f"http://{shown}:{server.get_port()}"
