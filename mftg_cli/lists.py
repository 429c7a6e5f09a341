"""The comma-list grammar of every list option (issue 28: one parser, not two).

``gap --n``, ``plot --n`` and the items of ``sweep``'s lists are comma lists; this module is
their one grammar, at the top of the package (like :mod:`mftg_cli.errors`) so that the core
(:func:`mftg_cli.finite.gap.parse_ns`) and the command line
(:func:`mftg_cli.cli.app.parse_int_list`) share it without the core importing ``cli``:

- the items are split at commas and stripped; no item at all (only blanks) or an empty item
  (``8,,16``, a trailing comma) is refused;
- an integer item is ASCII digits with an optional sign (``int()`` would also take ``1_000``,
  ``٣`` and refuse ``²`` that ``str.isdigit`` lets through) of at most :data:`MAX_DIGITS`
  digits, within ``[minimum, maximum]`` and not repeated.

Every refusal is a :class:`~mftg_cli.errors.UserError` naming the option and the text typed.
"""

from __future__ import annotations

import re

from .errors import UserError

#: an integer item: ASCII digits, optionally signed
_INTEGER = re.compile(r"[+-]?[0-9]+")
#: the largest integer item: int64 (the count arrays' type)
INT_MAX = 2**63 - 1
#: longer items are refused before ``int()`` is asked (it refuses above 4,300 digits anyway)
MAX_DIGITS = 19


def split_items(text: str, where: str, example: str = "0.2,0.4") -> list[str]:
    """The items of a comma list, stripped; no list (only blanks) or an empty item (``5,,10``,
    a trailing comma) is a UserError naming ``where`` and the text typed. The one splitting
    rule of every list option (``sweep``'s ``--set`` and ``--resolution`` through
    :mod:`mftg_cli.runtime.variants`, ``gap --n`` through :func:`parse_int_list`)."""
    t = text.strip()
    if not t:
        raise UserError(f"{where}: no values (give a comma list like {example})")
    items = [s.strip() for s in t.split(",")]
    if any(not s for s in items):
        raise UserError(f"{where}: an empty item in {t!r}")
    return items


def parse_int_list(
    text: str,
    option: str,
    minimum: int = 1,
    what: str = "whole number",
    example: str = "8,16,40",
    maximum: int = INT_MAX,
) -> list[int]:
    """A comma list of integers, strictly: ``"8,16,40"`` -> ``[8, 16, 40]`` (module docstring);
    an item that is not an integer, one outside ``[minimum, maximum]`` or a repeated one is a
    :class:`UserError` naming ``option`` and the text typed."""
    out: list[int] = []
    for item in split_items(text, option, example):
        if not _INTEGER.fullmatch(item):
            raise UserError(f"{option}: {item!r} is not a {what} (e.g. {option} {example})")
        if len(item.lstrip("+-").lstrip("0")) > MAX_DIGITS:
            raise UserError(f"{option}: {item[:24]}... ({len(item)} characters) is too large "
                            f"(at most {maximum:,})")  # fmt: skip
        v = int(item)
        if v < minimum:
            raise UserError(f"{option}: {item!r} is below {minimum}")
        if v > maximum:
            raise UserError(f"{option}: {item!r} is above {maximum:,}")
        if v in out:
            raise UserError(f"{option}: {item!r} is repeated in {text!r}")
        out.append(v)
    return out
