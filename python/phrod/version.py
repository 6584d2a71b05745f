"""phrod's version (one place: the package, the records' provenance)."""

VERSION = "0.1.0"
