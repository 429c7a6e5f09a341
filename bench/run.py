"""`make bench`: every speed target of the issues, measured on this machine.

Prints a Markdown table (benchmark, target, measured, ok) and writes it into docs/benchmarks.md
between the markers ``<!-- bench:start -->`` and ``<!-- bench:end -->`` (README.md quotes its
headline rows by hand). Numba kernels are compiled (and
cached) by a warm-up before anything is timed; the command-line timing is wall time of a fresh
process, imports included.

Run: ``.venv/bin/python bench/run.py [--no-readme]``.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from mftg_cli.coordinator.solver import solve  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402

GAMES = ROOT / "games"
BGAMES = ROOT / "bench" / "games"


def _solve_seconds(path: Path, r: int, repeat: int = 2) -> float:
    game = load_game(path)
    solve(game, 2, 2)  # compile / load the kernels for this game's shapes
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        solve(game, r, r)
        best = min(best, time.perf_counter() - t0)
    return best


def _command_seconds(args: list[str], repeat: int = 2) -> float:
    mftg = str(Path(sys.executable).parent / "mftg")
    subprocess.run([mftg, *args], check=True, capture_output=True)  # warm the numba cache
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([mftg, *args], check=True, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return best


def _reference_loop_seconds() -> float:
    """Seconds of a fixed pure-Python loop (best of 3): how fast this machine was while the
    benchmarks ran (a shared virtual machine's speed varies; compare this number across runs)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        sum(i * i for i in range(10**7))
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    rows: list[tuple[str, str, str, bool]] = []
    speed_before = _reference_loop_seconds()

    def add(name: str, target: float | None, value: float, unit: str = "s") -> None:
        ok = True if target is None else value <= target
        tgt = "" if target is None else f"<= {target:g} {unit}"
        rows.append((name, tgt, f"{value:.2f} {unit}", ok))
        print(f"{name}: {value:.3f} {unit} (target {tgt or '-'})", file=sys.stderr)

    add("solve Example 1, R=500, both tables, all t (in-process)", 3,
        _solve_seconds(GAMES / "example1.yaml", 500))  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "ex1.h5")
        add("`mftg solve games/example1.yaml` (R=500, policies, gzip file, wall)", 8,
            _command_seconds(["solve", str(GAMES / "example1.yaml"), "-o", out, "-q"]))  # fmt: skip
    add("solve 3 states x 3 actions, kernels ignore the opponent, R=40", 5,
        _solve_seconds(BGAMES / "three_state_independent.yaml", 40))  # fmt: skip
    add("solve 3 states x 3 actions, mean-field-coupled kernels, R=20", 10,
        _solve_seconds(BGAMES / "three_state_coupled.yaml", 20))  # fmt: skip
    add("solve 4 states x 3 actions, kernels ignore the opponent, R=12", 60,
        _solve_seconds(BGAMES / "four_state_independent.yaml", 12, repeat=1))  # fmt: skip

    import bench_evaluate
    import bench_gap

    ev = bench_evaluate.bench()
    add("evaluate Example 1, N=10^4, 10^5 episodes, maxmin vs minmax", 10,
        ev["evaluate_example1_s"])  # fmt: skip
    add("evaluate, uniform strategies, 10^5 episodes, N=10^2", None, ev["evaluate_uniform_n1e2_s"])
    add("evaluate, uniform strategies, 10^5 episodes, N=10^6", None, ev["evaluate_uniform_n1e6_s"])
    gp = bench_gap.bench()
    add("gap Example 2, 7-point sweep to N=800 (best response at each N)", 60,
        gp["gap_example2_sweep_s"])  # fmt: skip
    add("best response, Example 1, N=40 (Red vs maxmin)", 60, gp["best_response_example1_n40_s"])
    add("best response, Example 1, N=40 (Blue vs minmax)", 60,
        gp["best_response_example1_blue_n40_s"])  # fmt: skip
    # issue 12: the finite game's own value
    import bench_finite

    fn = bench_finite.bench()
    add("finite value, Example 1, N=40 (24 Blue, 16 Red agents)", 10,
        fn["finite_example1_n40_s"])  # fmt: skip
    add("gap --reference finite, Example 2, N=8,16,40,80", 60,
        fn["gap_finite_example2_s"])  # fmt: skip
    # issue 17: the finite game of the discounted infinite horizon, certified to 1e-9
    disc = str(GAMES / "example1_discounted.yaml")
    add("`mftg finite games/example1_discounted.yaml --n 20` (gamma=0.9, wall)", 10,
        _command_seconds(["finite", disc, "--n", "20"]))  # fmt: skip
    add("  its three values in-process (117 joint count states)", None,
        fn["finite_example1_discounted_n20_s"])  # fmt: skip
    add("best response, Example 1 discounted, N=20 (Red vs uniform, in-process)", None,
        fn["best_response_example1_discounted_n20_s"])  # fmt: skip

    # issue 14: mftg sweep
    import bench_sweep

    sw = bench_sweep.bench()
    add("`mftg sweep` Example 1, 7 values of rho, R=200, --jobs 1 (wall)", None,
        sw["sweep_example1_jobs1_s"])  # fmt: skip
    add("`mftg sweep` Example 1, 7 values of rho, R=200, --jobs 2 (wall)", None,
        sw["sweep_example1_jobs2_s"])  # fmt: skip
    add("`mftg sweep` rerun of that study, every variant current (wall)", None,
        sw["sweep_example1_resume_s"])  # fmt: skip

    # issue 11: figures
    import bench_plot

    pl = bench_plot.bench()
    for what in bench_plot.WHATS:
        add(f"`mftg plot` Example 1 R=500 {what} (wall)", 3, pl[f"plot_{what}_s"])

    # issue 10: reading a results file as untrusted input (every check) must cost little
    import bench_results

    rd = bench_results.bench()
    add("read results file, Example 1 R=500, every table and check (read_solution)", None,
        rd["read_example1_r500_s"])  # fmt: skip
    add("  its value tables only (the read of evaluate, gap, finite, plot)", None,
        rd["read_values_example1_r500_s"])  # fmt: skip
    add("  content checks of every table (grids, finite tables) in the full read", None,
        rd["read_checks_example1_r500_s"])  # fmt: skip
    add("describe (`mftg inspect`), Example 1 R=500, every table checked", None,
        rd["describe_example1_r500_s"])  # fmt: skip

    # issue 13: 4- and 5-state games, the coupled 3-state game at R = 40, --policies targets
    import bench_scale

    sc = bench_scale.bench()
    add("solve 4 states x 3 actions, mean-field-coupled kernels, R=8", 4,
        sc["four_state_coupled_r8_s"])  # fmt: skip
    add("solve 4 states x 3 actions, mean-field-coupled kernels, R=12", 60,
        sc["four_state_coupled_r12_s"])  # fmt: skip
    add("solve 3 states x 3 actions, mean-field-coupled kernels, R=40", 10,
        sc["three_state_coupled_r40_s"])  # fmt: skip
    add("peak memory, 5 states x 2 actions, independent, R=12, --policies targets", 2,
        sc["five_state_independent_r12_targets_gb"], "GB")  # fmt: skip

    # issue 17: discounted infinite-horizon games (stationary solves, certified to 1e-9)
    import bench_stationary

    st = bench_stationary.bench()
    for key, label, target in (
        ("example1_discounted_r200", "Example 1 dynamics discounted, gamma=0.9, R=200", 10),
        ("example1_discounted_r500_g095", "Example 1 dynamics discounted, gamma=0.95, R=500", 60),
        ("three_state_coupled_discounted_r20", "3 states x 3 actions coupled, gamma=0.9, R=20",
         60),
    ):  # fmt: skip
        its, evs = st[key + "_iterations"], st[key + "_evaluations"]
        add(f"stationary solve, {label}, bound 1e-9 ({its:.0f} iterations, {evs:.0f} "
            "evaluation sweeps)", target, st[key + "_s"])  # fmt: skip
        ratio = st[key + "_first_over_later"]
        first, later = st[key + "_first_s"], st[key + "_later_s"]
        rows.append((f"  first iteration / slowest later one ({first:.2f} s / {later:.2f} s)",
                     ">= 5", f"{ratio:.1f}", ratio >= 5))  # fmt: skip
        print(f"{key} first/later: {ratio:.2f}", file=sys.stderr)

    # issue 18: teams of several sub-populations (product grids)
    import bench_subpop

    sp = bench_subpop.bench()
    add("solve 2 sub-populations x 2 states x 3 actions per team, coupled kernels, R=20 "
        "(441 x 441 pairs)", 10, sp["two_by_two_coupled_r20_s"])  # fmt: skip

    # issue 30: linear-quadratic teams (closed form); alone: .venv/bin/python bench/bench_lq.py
    import bench_lq

    lq = bench_lq.bench()
    add("LQ solve, 10-dimensional states (d = 20), T = 100 (Riccati, in-process)", 1,
        lq["lq_solve_10d_t100_s"])  # fmt: skip
    add("LQ exact evaluate, games/lq_pursuit.yaml, N = 10^6", 1, lq["lq_exact_n1e6_s"])
    add("LQ Monte Carlo, games/lq_pursuit.yaml, N = 1000, 1000 episodes", 10,
        lq["lq_monte_carlo_n1000_s"])  # fmt: skip

    # issue 29: learned strategies, certified; alone: .venv/bin/python bench/bench_learn.py
    import bench_learn

    ln = bench_learn.bench()
    add("`mftg learn games/example1.yaml` (train, both exact certificates, wall)", None,
        ln["learn_example1_s"])  # fmt: skip
    for side, word, target, ok in (
        ("blue", "Blue secures", ">= 0.5279", ln["learn_example1_blue"] >= 0.5279),
        ("red", "Red concedes", "<= 0.5395", ln["learn_example1_red"] <= 0.5395),
    ):  # fmt: skip
        rows.append((f"  {word} (exact certificate; grid R=500: 0.529925, 0.538529)", target,
                     f"{ln[f'learn_example1_{side}']:.6f}", ok))  # fmt: skip
    add(f"`mftg learn games/battlefield.yaml` (8 states per team, "
        f"{ln['learn_battlefield_iterations']:.0f} iterations, search certificates, wall)", 1200,
        ln["learn_battlefield_s"])  # fmt: skip
    share = ln["learn_battlefield_exploitability"] / ln["battlefield_reward_range"]
    rows.append(("  search exploitability / the return's range "
                 f"({ln['learn_battlefield_exploitability']:.4f} / "
                 f"{ln['battlefield_reward_range']:.2f})", "<= 2%", f"{100 * share:.2f}%",
                 share <= 0.02))  # fmt: skip
    both = ln["learn_battlefield_attack_exploitability"] / ln["battlefield_reward_range"]
    rows.append(("  the same, the strongest of the certificates and a second search (128 starts "
                 f"of 300 steps, seed 2) per team "
                 f"({ln['learn_battlefield_attack_exploitability']:.4f})",
                 "<= 2%", f"{100 * both:.2f}%", both <= 0.02))  # fmt: skip
    n = ln["battlefield_finite_n"]
    add(f"  exact finite-game best response to learned Blue, N1 = N2 = {n:.0f} (the largest "
        "equal sizes the counts allow)", None, ln["battlefield_finite_br_s"])  # fmt: skip

    speed_after = _reference_loop_seconds()
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    lines = [
        f"Measured by `make bench` on {time.strftime('%Y-%m-%d')} ({machine}); best of 2 runs "
        "(of 3 for the stationary solves, each sweep's seconds included; of 5 for `mftg plot`) "
        "after a warm-up that compiles the numba kernels. The paper's "
        "published code takes about 450 s for Example 1's tables at R = 500 on this machine "
        "(issue 3). Machine speed while measuring: a fixed pure-Python loop took "
        f"{speed_before:.2f} s before and {speed_after:.2f} s after (0.65 to 0.8 s on an idle "
        "host; it has taken 1.5 s on a busy one, and every number here scales with it).",
        "",
        "| benchmark | target | measured | ok |",
        "|---|---|---|---|",
        *[f"| {n} | {t} | {v} | {'yes' if ok else '**no**'} |" for n, t, v, ok in rows],
    ]
    table = "\n".join(lines)
    print(table)
    if "--no-readme" not in sys.argv:
        readme = ROOT / "docs" / "benchmarks.md"  # the full table; README.md has its headline
        text = readme.read_text()
        start, end = "<!-- bench:start -->", "<!-- bench:end -->"
        if start in text and end in text:
            head, rest = text.split(start, 1)
            _, tail = rest.split(end, 1)
            readme.write_text(f"{head}{start}\n{table}\n{end}{tail}")
            print("docs/benchmarks.md updated", file=sys.stderr)


if __name__ == "__main__":
    main()
