"""The sweep figure (``mftg sweep --plot``): values against the swept parameter, or the
discretization error against the resolution with its fitted order (paper, "Numerical Example
1", footnote: the discretized value converges to the optimal one; the order says how fast).

The order ``p`` of ``|value(R) - value(R_max)| ~ C R^-p`` is a fitted rate like the gap study's
(:mod:`mftg_cli.fits`): from fewer than three resolutions below ``R_max``, or with a standard
error above half its size, it is labelled unreliable with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..fits import Rate, fit_rate
from .common import STATE_COLOURS, lower_tex, new_figure, save, upper_tex

_RES_AXES = ("resolution", "blue_resolution", "red_resolution")


def fitted_rate(r: Sequence[float], err: Sequence[float]) -> Rate:
    """The fit of ``log err`` on ``log R`` (points with ``err > 0``), with its reliability; the
    order is ``-slope``."""
    return fit_rate(r, err, what="resolutions")


def fitted_order(r: Sequence[float], err: Sequence[float]) -> float | None:
    """``p`` of ``err ~ C R^-p``: minus the least-squares slope of ``log err`` on ``log R``
    (points with ``err > 0``; None with fewer than two); :func:`fitted_rate` says whether it is
    reliable."""
    slope = fitted_rate(r, err).slope
    return None if slope is None else -slope


def _r_of(row: dict[str, Any], axes: Sequence[str]) -> int:
    side = "red" if "red_resolution" in axes and "blue_resolution" not in axes else "blue"
    return int(row["resolution"][side])


def _key(row: dict[str, Any], names: Sequence[str]) -> tuple[Any, ...]:
    out = []
    for n in names:
        if n == "blue_resolution":
            out.append(row["resolution"]["blue"])
        elif n == "red_resolution":
            out.append(row["resolution"]["red"])
        elif n == "resolution":
            out.append(row["resolution"]["blue"])
        else:
            out.append(row["values"][n])
    return tuple(out)


_SHORT = {"resolution": "R", "blue_resolution": "R1", "red_resolution": "R2"}


def _label(names: Sequence[str], key: tuple[Any, ...]) -> str:
    return ", ".join(f"{_SHORT.get(n, n)}={v}" for n, v in zip(names, key, strict=True))


def stationary_rows(rows: Sequence[dict[str, Any]]) -> bool:
    """Whether the sweep's variants are discounted infinite-horizon games (their game files say
    ``horizon: infinite``): their values are stationary, with no ``t``."""
    import yaml

    for r in rows:
        try:
            doc = yaml.safe_load(Path(str(r.get("game", ""))).read_text())
        except (OSError, yaml.YAMLError):
            continue
        if isinstance(doc, dict):
            return str(doc.get("horizon")).strip().lower() == "infinite"
    return False


def write_plot(rows: Sequence[dict[str, Any]], axes: Sequence[str], path: Path) -> Path:
    """The figure (.png, .svg or .pdf) of a sweep's solved rows (``ok`` or ``skipped``), written
    atomically.

    With a swept resolution (two or more values): ``|value(R) - value(R_max)|`` against ``R``
    on log-log axes, lower and upper, one pair of lines per value of the other swept keys, each
    labelled with its fitted order (:func:`fitted_order`). Otherwise lower (solid) and upper
    (dashed) against the first swept key, one colour per value of the others.
    """
    if any("blue_guaranteed" in r for r in rows):
        return _write_learned_plot(rows, axes, path)
    solved = [r for r in rows if r["lower_value"] is not None and r["upper_value"] is not None]
    # a stationary value has no t: J_cor at (mu, nu), not J_cor,0 at (mu_0, nu_0)
    st = stationary_rows(rows) or "discount" in axes
    t0: int | str = "" if st else 0
    pair = r"$(\mu, \nu)$" if st else r"$(\mu_0, \nu_0)$"
    sub = r"\mathrm{cor}" if st else r"\mathrm{cor},0"
    res_axes = [a for a in axes if a in _RES_AXES]
    res_swept = any(len({_key(r, [a]) for r in solved}) > 1 for a in res_axes)
    fig = new_figure(figsize=(10.5, 4.8), layout="constrained")
    ax = fig.subplots()
    colors = STATE_COLOURS
    if res_swept:
        r_axis = next(a for a in res_axes if len({_key(r, [a]) for r in solved}) > 1)
        others = [a for a in axes if a != r_axis]
        groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
        for r in solved:
            groups.setdefault(_key(r, others), []).append(r)
        for g, (key, rs) in enumerate(sorted(groups.items())):
            rs = sorted(rs, key=lambda r: _r_of(r, [r_axis]))
            rmax = rs[-1]
            res = [_r_of(r, [r_axis]) for r in rs[:-1]]
            for kind, style in (("lower", "o-"), ("upper", "s--")):
                ref = rmax[f"{kind}_value"]
                err = [abs(r[f"{kind}_value"] - ref) for r in rs[:-1]]
                keep = [(x, e) for x, e in zip(res, err, strict=True) if e > 0]
                rate = fitted_rate(res, err)
                label = f"{kind}{', ' + _label(others, key) if others else ''}"
                label += f": order p = {rate.describe(sign=-1.0, short=True)}"
                if keep:
                    ax.plot([k[0] for k in keep], [k[1] for k in keep], style,
                            color=colors[g % len(colors)], label=label,
                            mfc="none" if kind == "upper" else None)  # fmt: skip
                else:
                    ax.plot([], [], style, color=colors[g % len(colors)], label=label + " (0)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ticks = sorted({_r_of(r, [r_axis]) for r in solved})[:-1]
        if ticks:
            ax.set_xticks(ticks, [str(t) for t in ticks])
            ax.minorticks_off()
        name = {"resolution": "$R$", "blue_resolution": "$R_1$ (Blue)",
                "red_resolution": "$R_2$ (Red)"}  # fmt: skip
        ax.set_xlabel(f"resolution {name[r_axis]}")
        err_tex = rf"$|J^{{R}}_{{{sub}}} - J^{{R_{{\max}}}}_{{{sub}}}|$"
        ax.set_ylabel(f"{err_tex} at {pair}")
        fig.suptitle(
            f"discretization error, lower ${lower_tex(t0)}$ solid, upper ${upper_tex(t0)}$ dashed: "
            "order $p$ of $R^{-p}$\n(unreliable: fewer than 3 resolutions, or a standard error "
            "above half of p)", fontsize=10,
        )  # fmt: skip
    else:
        x_axis = axes[0] if axes else None
        for g, suffix, xs, rs in _series(solved, axes):
            c = colors[g % len(colors)]
            ax.plot(xs, [r["lower_value"] for r in rs], "o-", color=c, label=f"lower{suffix}")
            ax.plot(xs, [r["upper_value"] for r in rs], "s--", color=c, mfc="none",
                    label=f"upper{suffix}")  # fmt: skip
        symbols = {"rho": r"$\rho = N_1 / N$", "discount": r"discount $\gamma$"}
        ax.set_xlabel(symbols.get(x_axis or "", x_axis or "variant"))
        ax.set_ylabel(("stationary value" if st else "value") + f" at {pair}")
        fig.suptitle(f"lower ${lower_tex(t0)}$ (max-min, solid) and upper ${upper_tex(t0)}$ "
                     "(min-max, dashed)", fontsize=10)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save(fig, Path(path))


def _series(
    rows: Sequence[dict[str, Any]], axes: Sequence[str]
) -> list[tuple[int, str, list[Any], list[dict[str, Any]]]]:
    """The lines of a value-against-parameter figure: the rows grouped by every swept key but
    the first (``axes[0]``, the x axis), in sorted order; per group its index, its legend
    suffix, the x values and the rows, sorted by x."""
    x_axis = axes[0] if axes else None
    others = [a for a in axes if a != x_axis]
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_key(r, others), []).append(r)
    out = []
    for g, (key, rs) in enumerate(sorted(groups.items())):
        rs = sorted(rs, key=lambda r: _key(r, [x_axis]) if x_axis else 0)
        xs = [_key(r, [x_axis])[0] if x_axis else 0 for r in rs]
        out.append((g, f" ({_label(others, key)})" if others else "", xs, rs))
    return out


def learned_plot_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows ``mftg sweep --learn --plot`` draws: learned and certified (both guarantees)."""
    return [r for r in rows if r.get("blue_guaranteed") is not None
            and r.get("red_guaranteed") is not None]  # fmt: skip


def _write_learned_plot(rows: Sequence[dict[str, Any]], axes: Sequence[str], path: Path) -> Path:
    """``mftg sweep --learn``: Blue's certified guarantee (solid) and Red's (dashed) against the
    first swept key, one colour per value of the others; a filled marker is an exact
    certificate, an open one a search bound."""
    done = learned_plot_rows(rows)
    st = stationary_rows(rows) or "discount" in axes
    pair = r"$(\mu, \nu)$" if st else r"$(\mu_0, \nu_0)$"
    fig = new_figure(figsize=(10.5, 4.8), layout="constrained")
    ax = fig.subplots()
    x_axis = axes[0] if axes else None
    for g, suffix, xs, rs in _series(done, axes):
        c = STATE_COLOURS[g % len(STATE_COLOURS)]
        for side, style, who in (("blue", "-", "Blue's learned strategy secures"),
                                 ("red", "--", "Red's learned strategy concedes")):
            ys = [r[f"{side}_guaranteed"] for r in rs]
            ax.plot(xs, ys, style, color=c, label=f"{who}{suffix}")
            for x, y, r in zip(xs, ys, rs, strict=True):
                ax.plot([x], [y], "o" if side == "blue" else "s", color=c,
                        mfc=c if r.get(f"{side}_exact") else "none")  # fmt: skip
    symbols = {"rho": r"$\rho = N_1 / N$", "discount": r"discount $\gamma$"}
    ax.set_xlabel(symbols.get(x_axis or "", x_axis or "variant"))
    ax.set_ylabel(("stationary value" if st else "value") + f" at {pair}")
    fig.suptitle("learned strategies' certified guarantees: Blue's (solid, at least), Red's "
                 "(dashed, at most)\nfilled marker: exact (grid best response); open: a search "
                 "bound (mftg certify)", fontsize=10)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save(fig, Path(path))
