"""Parameter sweeps: the engine (plans, local worker processes or Dask, resumable CSV tables;
``engine``) and the scenarios it runs (``scenarios``: case -> metrics)."""

from .engine import *  # noqa: F403 (the package's API is the engine's __all__)
from .engine import __all__ as __all__
