"""Analysis of signals and of the linearised closed loop: frequencies, damping and settling of
signals (``signals``), the loop's linearisation, transfers and step response
(``linearization``), and its stability, gain maps and margins (``stability``)."""

from .signals import *  # noqa: F403 (the package's API is the signals module's __all__)
from .signals import __all__ as __all__
