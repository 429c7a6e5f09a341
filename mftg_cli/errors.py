"""Errors the user can fix (exit code 2) versus internal errors (exit code 1).

A :class:`UserError` carries one or more *problems*; each problem is one complete line that names
the place (``FILE:LINE: key.path: message``, or ``--option: message``). The CLI prints each on its
own line to stderr and exits with code 2. Anything else escaping a command is an internal error.
"""

from __future__ import annotations

from collections.abc import Iterable


class UserError(Exception):
    """Invalid input: a game file, an option or a results file. Exit code 2.

    ``problems``: the one-line messages, each naming its place.
    """

    exit_code = 2

    def __init__(self, problems: str | Iterable[str]) -> None:
        self.problems: list[str] = [problems] if isinstance(problems, str) else list(problems)
        if not self.problems:
            self.problems = ["invalid input"]
        super().__init__("\n".join(self.problems))


class GameError(UserError):
    """A game file (or a game built in Python) violates the format."""


class KernelError(GameError):
    """A transition row is not a probability vector at some t and mean fields."""


class ResourceError(UserError):
    """A requested computation would need more memory (or states) than allowed."""


def echo_number(v: object) -> str:
    """A number as the user wrote it, near enough, for messages: the shortest text that reads
    back as it, without a float's ``.0`` (``0`` for ``0.0``, ``1e-30``, ``0.1234567``, ``nan``,
    ``10``); ``repr`` for what is not a number."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        text = repr(v)
        return text[:-2] if text.endswith(".0") else text
    return repr(v)
