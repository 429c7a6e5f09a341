"""The package version (one place; the results file and the solve metadata record it)."""

__version__ = "0.1.0"
