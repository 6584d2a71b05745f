"""The control desk (issue 20): the simulated rig live in a browser.

``Desk`` (session.py) runs the rig's loop in the C++ core (phrod._core.LiveRig: its own thread
at the sample rate) and checks every command; ``make_app``/``serve`` (server.py) put it behind
FastAPI + uvicorn with a WebSocket of decimated samples and a plain HTML + JS page plotting
them with Plotly (served from the installed plotly wheel: no internet needed).
"""

from .session import Desk, DeskError

__all__ = ["Desk", "DeskError"]
