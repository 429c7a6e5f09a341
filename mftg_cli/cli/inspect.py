"""``mftg inspect RESULT.h5``: a results file's provenance and tables."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import JsonFlag, ResultArg, app, fail, out


def _read_text(path: Path, option: str) -> str:
    """A game file's text exactly as ``load_game`` reads it (UTF-8, newlines untouched, at most
    the game-file size limit, so ``--game /dev/zero`` is refused rather than read forever)."""
    from ..errors import GameError
    from ..game.yamlload import read_text

    try:
        return read_text(path, "game file")
    except GameError as e:
        fail([f"{option}: {p}" for p in e.problems])
    raise AssertionError("unreachable")


def _kind(info: dict[str, object]) -> str:
    """``T = 2``, ``T = 50, gamma = 0.9`` or ``infinite horizon, gamma = 0.9``."""
    g = info.get("discount", 1.0)
    gamma = f"gamma = {g:g}" if isinstance(g, int | float) else ""
    if info["horizon"] == "infinite":
        return f"infinite horizon, {gamma}"
    return f"T = {info['horizon']}" + (f", {gamma}" if g != 1.0 else "")


def _size(n: object) -> str:
    b = float(n)  # type: ignore[arg-type]
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if b < 1024 or unit == "GiB":
            return f"{int(b)} bytes" if unit == "bytes" else f"{b:.1f} {unit}"
        b /= 1024
    raise AssertionError("unreachable")


def _mapping(v: object, unit: str = "") -> str:
    if isinstance(v, dict):
        return ", ".join(f"{k}={x}{unit}" for k, x in v.items()) or "(none)"
    return "-" if v is None else str(v)


def _policies_line(info: dict[str, object]) -> str:
    """What the file holds of the coordination policies, and what it lacks."""
    kept = info.get("policies", "full")
    if kept == "none":
        return ("none: value tables only (solved with --policies none); evaluate and gap work, "
                "the policy tables are not in the file")  # fmt: skip
    if kept == "targets":
        return ("targets only (solved with --policies targets): no /policies/*/local tables; "
                "evaluate and gap work")  # fmt: skip
    return "full: targets and local policies"


@app.command("inspect")
def inspect_result(
    result: ResultArg,
    game: Annotated[
        Path | None,
        typer.Option(
            "--game",
            help="Check that this game file is the one the results were solved from (exit 2 "
            "when its text differs from the embedded game).",
        ),
    ] = None,
    as_json: JsonFlag = False,
) -> None:
    """Show a results file's provenance and tables; exit 2 if it is damaged.

    Provenance: format, mftg version, game and its sha256, creation time, resolutions, options
    and timings. Tables: every dataset's path, shape, dtype, compression and stored size.
    --json includes the embedded game text.
    """
    import json

    from ..runtime.results_file import check_same_game, describe
    from .linear_quadratic import is_lq_results_file, lq_inspect

    if is_lq_results_file(result):
        lq_inspect(result, game, as_json)
        return
    info = describe(result)
    if game is not None:
        text = _read_text(game, "--game")
        check_same_game(str(info["game_yaml"]), text, str(game), result)
        info["game_file"] = {"path": str(game), "same_text": True}
    if as_json:
        out.print_json(json.dumps(info))
        return
    res, pts = info["resolution"], info["grid_points"]
    assert isinstance(res, dict) and isinstance(pts, dict)
    rows = [
        ("results file", f"{info['path']} ({_size(info['file_bytes'])})"),
        ("format", f"{info['format']}, format_version {info['format_version']}"),
        ("mftg_version", str(info["mftg_version"])),
        ("game", f"{info['game_name']} ({_kind(info)})"),
        ("game_sha256", str(info["game_sha256"])),
    ]
    if game is not None:
        rows.append(("game file", f"{game}: same text as the embedded game"))
    rows += [
        ("created", str(info["created"])),
        (
            "resolution",
            f"blue {res['blue']}, red {res['red']} ({pts['blue']} x {pts['red']} grid points)",
        ),
    ]
    pops = info.get("populations")
    for side, subs in (pops.items() if isinstance(pops, dict) else ()):
        # a team of several kinds of agents: its grid is the product of theirs
        parts = [f"{p['name']} (share {p['share']:g}, {len(p['states'])} states "
                 f"{', '.join(p['states'])}, resolution {p['resolution']}, {p['grid_points']} "
                 "points)" for p in subs]  # fmt: skip
        rows.append((f"{side} populations", "; ".join(parts)))
    rows += [
        ("solve_seconds", str(info["solve_seconds"])),
        ("options", _mapping(info["options"])),
        ("timings", _mapping(info["timings"], " s")),
        ("policies", _policies_line(info)),
    ]
    conv = info.get("convergence")
    if isinstance(conv, dict):
        rows.append((
            "convergence",
            f"{conv['iterations']} iterations ({conv['evaluations']} evaluation sweeps), residual "
            f"{conv['residual']:.3g}, error bound {conv['error_bound']:.3g} (tolerance "
            f"{conv['tolerance']:g}, at most {conv['max_iterations']} iterations)",
        ))  # fmt: skip
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        out.print(f"{key:<{width}}  {value}", markup=False, highlight=False)
    datasets = info["datasets"]
    assert isinstance(datasets, list)
    table = [("dataset", "shape", "dtype", "compression", "stored")]
    for d in datasets:
        comp = d["compression"] or "none"
        if d["compression_opts"] is not None:
            comp += f" {d['compression_opts']}"
        if d["shuffle"]:
            comp += " + shuffle"
        shape = "(" + ", ".join(map(str, d["shape"])) + ")"
        table.append((d["path"], shape, d["dtype"], comp, _size(d["stored_bytes"])))
    widths = [max(len(r[i]) for r in table) for i in range(5)]
    out.print("tables:", highlight=False)
    for r in table:  # plain aligned text: never truncated to the terminal width
        cells = [f"{c:<{w}}" for c, w in zip(r[:4], widths[:4], strict=True)]
        out.print("  " + "  ".join([*cells, f"{r[4]:>{widths[4]}}"]), markup=False,
                  highlight=False)  # fmt: skip
