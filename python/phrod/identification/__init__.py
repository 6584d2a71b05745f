"""Identification from measurements: the tube (eqs. 36-41) from a voltage step and the fibre's
damping from a free decay, with standard errors and identifiability verdicts (``fits``), and
their figures (``plots``)."""

from .fits import *  # noqa: F403 (the package's API is the fits module's __all__)
from .fits import __all__ as __all__
