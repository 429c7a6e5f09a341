"""``mftg inspect RESULT.h5``: a results file's provenance and tables."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import JsonFlag, ResultArg, app, out
from .provenance import check_game_or_print_json, header_rows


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

    from ..runtime.results_file import describe, is_learned_results
    from .linear_quadratic import is_lq_results_file, lq_inspect

    if is_lq_results_file(result):
        lq_inspect(result, game, as_json)
        return
    if is_learned_results(result):
        _learned_inspect(result, game, as_json)
        return
    info = describe(result)
    if check_game_or_print_json(info, game, result, as_json):
        return
    res, pts = info["resolution"], info["grid_points"]
    assert isinstance(res, dict) and isinstance(pts, dict)
    rows = header_rows(info, game, _size(info["file_bytes"]), _kind(info), with_kind=False)
    rows.append(("resolution", f"blue {res['blue']}, red {res['red']} ({pts['blue']} x "
                 f"{pts['red']} grid points)"))  # fmt: skip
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


def _certificate_line(c: object, side: str) -> str:
    """One team's stored certificate: its guaranteed value, how it reads (exact, or a search
    bound from the other side), and how it was found."""
    from ..certificates.core import guarantee_words

    if not isinstance(c, dict):
        return "not certified"
    g = c.get("guaranteed")
    value = f"{g:.6f}" if isinstance(g, int | float) and not isinstance(g, bool) else str(g)
    exact = "exact" if c.get("exact") else "not exact"
    line = (f"guaranteed {value} ({guarantee_words(side, bool(c.get('exact')))}), {exact}, "
            f"{c.get('method', '?')}")  # fmt: skip
    err_ = c.get("interpolation_error")
    if isinstance(err_, int | float) and not isinstance(err_, bool):
        line += f", interpolation error {err_:.2g}"
    return line


def _learned_inspect(result: Path, game: Path | None, as_json: bool) -> None:
    """``mftg inspect`` of a learned results file (``mftg learn``, issue 29)."""

    from ..runtime.results_file import describe_learned

    info = describe_learned(result)
    if check_game_or_print_json(info, game, result, as_json):
        return
    rows = header_rows(info, game, _size(info["file_bytes"]), _kind(info))
    rows.append(("seed", str(info["seed"])))
    arch = info["architecture"]
    assert isinstance(arch, dict)
    for side in ("blue", "red"):
        a = arch.get(side)
        if isinstance(a, dict):
            sets = "1 weight set (stationary)" if a["sets"] == 1 and info["horizon"] == \
                "infinite" else f"{a['sets']} weight sets (one per t)"  # fmt: skip
            rows.append((f"{side} network", f"{a.get('network', '?')}: {a['inputs']} inputs, "
                         f"{a['hidden']} hidden, {a['states']} x {a['actions']} outputs, "
                         f"{sets}"))  # fmt: skip
    training = info["training"]
    assert isinstance(training, dict)
    opts = info["options"]
    assert isinstance(opts, dict)
    secs = info["learn_seconds"]
    line = f"{training['iterations']} iterations in {secs:.1f} s" if isinstance(
        secs, int | float) else f"{training['iterations']} iterations"  # fmt: skip
    if opts.get("stopped"):
        line += f" ({opts['stopped']})"
    rows.append(("training", line))
    last = training.get("last")
    if isinstance(last, dict) and last:
        rows.append(("last bounds", f"blue {last['blue_bound']:.6f} (at least Blue's "
                     f"guarantee), red {last['red_bound']:.6f} (at most Red's), at iteration "
                     f"{int(last['iteration'])}"))  # fmt: skip
    rows.append(("options", _mapping({k: v for k, v in opts.items() if k != "stopped"})))
    certs = info["certificates"]
    assert isinstance(certs, dict)
    if not certs:
        rows.append(("certificates", "none (learned without certifying; `mftg certify` "
                     "certifies the file)"))  # fmt: skip
    else:
        where = ""
        if "mu0" in certs and "nu0" in certs:
            where = f" at mu0 = {certs['mu0']}, nu0 = {certs['nu0']}"
        rows.append(("certificates", f"from the initial pair{where}"))
        for side in ("blue", "red"):
            rows.append((f"  {side}", _certificate_line(certs.get(side), side)))
        ex = certs.get("exploitability")
        if isinstance(ex, int | float) and not isinstance(ex, bool):
            both = all(isinstance(certs.get(k), dict) and certs[k].get("exact")
                       for k in ("blue", "red"))  # fmt: skip
            rows.append(("  exploitability", f"{ex:.6f} (red guaranteed - blue guaranteed"
                         f"{'' if both else '; at least this: search bounds'})"))  # fmt: skip
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        out.print(f"{key:<{width}}  {value}", markup=False, highlight=False)
    datasets = info["datasets"]
    assert isinstance(datasets, list)
    out.print("tables:", highlight=False)
    table = [(d["path"], "(" + ", ".join(map(str, d["shape"])) + ")", d["dtype"],
              _size(d["stored_bytes"])) for d in datasets]  # fmt: skip
    widths = [max([len(r[i]) for r in table], default=0) for i in range(4)]
    for r in table:
        out.print("  " + "  ".join(f"{c:<{w}}" for c, w in zip(r, widths, strict=True)).rstrip(),
                  markup=False, highlight=False)  # fmt: skip
