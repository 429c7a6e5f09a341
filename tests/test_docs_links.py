"""The front page and its pages (issue 28, part 3): README.md is a front page of at most 300
lines, and every relative link in README.md and docs/*.md resolves: the file exists, and a
``#anchor`` names a heading of that file (GitHub's heading ids). Code blocks are not text: a
``# comment`` in a YAML block is no heading and a ``[x](y)`` in code no link."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: the front page's budget (issue 28: "README.md at most 300 lines")
MAX_README_LINES = 300

_FENCE = re.compile(r"^\s*(```|~~~)")
#: inline links and images ``[text](target)`` / ``![alt](target "title")``; the text may hold
#: one level of brackets and backticks
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_INLINE_CODE = re.compile(r"`[^`]*`")


def _prose(text: str) -> list[str]:
    """The lines outside fenced code blocks (a fenced line itself is dropped too)."""
    lines, fenced = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        lines.append("" if fenced else line)
    return lines


def slug(heading: str) -> str:
    """GitHub's id of a heading: lower case, punctuation other than ``-`` and ``_`` dropped
    (backticks and inline markup included), each space a ``-``."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip())  # a link: its text
    text = text.lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading id of ``path``; a repeated heading gets GitHub's ``-1``, ``-2``, ..."""
    seen: dict[str, int] = {}
    ids = set()
    for line in _prose(path.read_text(encoding="utf-8")):
        m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        base = slug(m.group(2))
        k = seen.get(base, 0)
        seen[base] = k + 1
        ids.add(base if k == 0 else f"{base}-{k}")
    return ids


def links(path: Path) -> list[tuple[int, str]]:
    """``(line, target)`` of every link outside code (fenced blocks and inline code spans)."""
    found = []
    for i, line in enumerate(_prose(path.read_text(encoding="utf-8")), start=1):
        for m in _LINK.finditer(_INLINE_CODE.sub("", line)):
            found.append((i, m.group(1)))
    return found


def broken(path: Path) -> list[str]:
    """One line per relative link of ``path`` that does not resolve."""
    problems = []
    for line, target in links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # https:, mailto: ...
            continue
        file_part, _, anchor = target.partition("#")
        dest = path if not file_part else (path.parent / file_part).resolve()
        where = f"{path.relative_to(ROOT)}:{line}: {target}"
        if not dest.exists():
            problems.append(f"{where}: no file {file_part}")
        elif ROOT not in dest.parents and dest != ROOT:
            problems.append(f"{where}: points outside the repository")
        elif anchor:
            if dest.suffix != ".md" or dest.is_dir():
                problems.append(f"{where}: an anchor into a file that is not Markdown")
            elif anchor not in anchors(dest):
                problems.append(f"{where}: no heading #{anchor} in {file_part or path.name}")
    return problems


def test_readme_is_a_front_page() -> None:
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines (at most {MAX_README_LINES})"


def test_readme_links_every_page_of_docs() -> None:
    targets = {t.partition("#")[0] for _, t in links(ROOT / "README.md")}
    pages = {f"docs/{p.name}" for p in PAGES[1:]}
    assert not pages - targets, f"pages under docs/ the README does not link: {pages - targets}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path) -> None:
    problems = broken(page)
    assert problems == [], "\n".join(problems)


def test_the_checker_sees_broken_links(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the checker itself: a missing file, a missing heading, a link in code (ignored), a
    # repeated heading's "-1" id, a heading with code and punctuation
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "b.md").write_text("# B\n\n## `mftg gap`: suboptimality against N\n\n## B\n")
    page = tmp_path / "a.md"
    page.write_text(
        "[ok](b.md#mftg-gap-suboptimality-against-n) [ok](b.md#b-1) [ok](#a) [web](https://x.y)\n"
        "[gone](c.md) [no heading](b.md#nowhere) `[code](c.md)`\n"
        "```yaml\n# a: comment, no heading\n[code](d.md)\n```\n# A\n"
    )
    assert broken(page) == [
        "a.md:2: c.md: no file c.md",
        "a.md:2: b.md#nowhere: no heading #nowhere in b.md",
    ]
    assert "a-comment-no-heading" not in anchors(page)


# ----------------------------------------------------------------------------- the manual
#: a long option of no command of its own (the group's)
_GROUP_OPTS = {"--debug", "--version", "--help", "-h"}


def _commands() -> dict[str, list[list[str]]]:
    """Every ``mftg`` command and the spellings of each of its options (``["--output", "-o"]``)."""
    import typer.main

    from mftg_cli.cli import app

    group = typer.main.get_command(app)
    return {
        name: [[*p.opts, *p.secondary_opts] for p in cmd.params if p.opts[0].startswith("-")]
        for name, cmd in group.commands.items()  # type: ignore[attr-defined]
    }


def _manual_sections() -> dict[str, str]:
    """The manual's text per command: its ``## `mftg CMD ...`` section up to the next ``## ``."""
    text = (ROOT / "docs" / "manual.md").read_text(encoding="utf-8")
    out = {}
    for part in re.split(r"(?m)^## ", text)[1:]:
        m = re.match(r"`mftg (\w+)", part)
        if m:
            out[m.group(1)] = part
    return out


def _mentions(text: str, option: str) -> bool:
    return re.search(re.escape(option) + r"(?![\w-])", text) is not None


def test_manual_documents_every_command_and_option() -> None:
    # issue 27 item 5: `--steps` (solve, plot) was in --help and nowhere in the manual
    sections, missing = _manual_sections(), []
    for name, options in _commands().items():
        if name not in sections:
            missing.append(f"mftg {name}: no section '## `mftg {name} ...`' in docs/manual.md")
            continue
        for spellings in options:
            if spellings[0] == "--help" or any(_mentions(sections[name], s) for s in spellings):
                continue
            missing.append(f"mftg {name} {spellings[0]}: not in its section of docs/manual.md")
    assert missing == [], "\n".join(missing)


def test_manual_documents_every_figure() -> None:
    # issue 27 item 5: `mftg plot ... convergence` had no entry
    from mftg_cli.plots.figures import WHATS

    section = _manual_sections()["plot"]
    undocumented = [w for w in WHATS if f"- **`{w}`**" not in section]
    assert undocumented == [], f"figures without a '- **`WHAT`**' entry: {undocumented}"


def _shell_lines(path: Path) -> list[tuple[int, str]]:
    """``(line, text)`` of every line of the ``sh`` code blocks of ``path``."""
    found, lang = [], None
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        m = _FENCE.match(line)
        if m:
            lang = None if lang is not None else (line.strip()[3:].strip() or "")
            continue
        if lang in ("sh", "bash", "console"):
            found.append((i, line))
    return found


def test_documented_command_lines_name_real_commands_options_and_games() -> None:
    """Every ``mftg`` line of a shell block in README.md and docs/*.md names a command, options of
    that command (or the group's), and shipped game files; ``mftg plot`` a figure that exists."""
    import shlex

    from mftg_cli.plots.figures import WHATS

    commands, problems = _commands(), []
    for page in PAGES:
        for line, text in _shell_lines(page):
            where = f"{page.relative_to(ROOT)}:{line}"
            words = shlex.split(text, comments=True)
            at = [k for k, w in enumerate(words) if w == "mftg" or w.endswith("/mftg")]
            if not at:
                continue
            rest = [w for w in words[at[0] + 1 :] if w != "--debug"]
            if not rest or rest[0] not in commands:
                problems.append(f"{where}: {rest[:1]} is not an mftg command")
                continue
            known = {s for spellings in commands[rest[0]] for s in spellings} | _GROUP_OPTS
            for w in rest[1:]:
                opt = w.split("=", 1)[0]
                if w.startswith("-") and not re.match(r"^-\d", w) and opt not in known:
                    problems.append(f"{where}: mftg {rest[0]} has no option {opt}")
                if re.match(r"^(bench/)?games/[\w./-]+\.yaml$", w) and not (ROOT / w).exists():
                    problems.append(f"{where}: no game file {w}")
            if rest[0] == "plot":
                args = [w for w in rest[1:] if not w.startswith("-")]
                if len(args) >= 2 and args[1] not in WHATS:
                    problems.append(f"{where}: {args[1]!r} is not a figure of mftg plot")
    assert problems == [], "\n".join(problems)
