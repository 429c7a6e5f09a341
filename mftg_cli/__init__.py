"""mftg: zero-sum mean-field team games, solved by dynamic programming over reachable sets."""

__version__ = "0.1.0"
