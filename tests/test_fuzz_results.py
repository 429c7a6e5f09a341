"""Issue 10, results files read as untrusted input: a file mutated attribute by attribute and
dataset by dataset (with h5py) is either read with exactly the numbers that were written, or
refused with exit 2 and one line per problem starting with the file's path; never exit 1, never
a table of one game used with the kernels of another, never a NaN in what is returned.

The reference for "read with the same numbers" is the Solution that was written (bitwise).
"""

from __future__ import annotations

import hashlib
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from mftg_cli.cli import app
from mftg_cli.coordinator.solution import POLICY_NAMES, Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.errors import ResourceError, UserError
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import (
    DATASETS,
    OPTIONAL_ATTRS,
    REQUIRED_ATTRS,
    describe,
    read_solution,
    write_solution,
)

ROOT = Path(__file__).resolve().parent.parent
GAMES = ROOT / "games"
runner = CliRunner()

Edit = Callable[[h5py.File], object]


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Solution]:
    """Example 1 at R = 6 (fast), written with every attribute the tool writes."""
    game = load_game(GAMES / "example1.yaml")
    sol = solve(game, 6, 6)
    path = tmp_path_factory.mktemp("fuzzres") / "ex1.h5"
    write_solution(sol, game, path, options={"resolution_blue": 6}, timings={"solve": 0.1})
    return path, sol


def variant(src: Path, dst: Path, edit: Edit) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        edit(f)
    return dst


def replace(name: str, data: object, **kw: object) -> Edit:
    def edit(f: h5py.File) -> None:
        del f[name]
        f.create_dataset(name, data=data, **kw)

    return edit


def set_attr(key: str, value: object) -> Edit:
    return lambda f: f.attrs.__setitem__(key, value)


EVALUATE = ["evaluate", "--n", "4", "--episodes", "10"]


def refused_everywhere(path: Path, fragment: str = "", command: list[str] = EVALUATE) -> list[str]:
    """read_solution and describe raise UserError naming the file; the CLI ``command``
    (evaluate by default) exits 2 with one line per problem, each starting with the path, and no
    traceback. Returns the lines."""
    for read in (read_solution, describe):
        with pytest.raises(UserError) as e:
            read(path)
        assert all(p.startswith(str(path)) and "\n" not in p for p in e.value.problems)
        assert any(fragment in p for p in e.value.problems), e.value.problems
    r = runner.invoke(app, [command[0], str(path), *command[1:]])
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 2, (r.exit_code, r.stdout, r.stderr)
    assert "Traceback" not in r.stdout + r.stderr and lines
    assert all(line.startswith(str(path)) for line in lines), r.stderr
    return lines


def same_numbers(a: Solution, b: Solution) -> None:
    for name in ("grid_blue", "grid_red", "lower", "upper"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert set(a.policies) == set(b.policies)
    for name in a.policies:
        np.testing.assert_array_equal(a.policies[name].target, b.policies[name].target)
        np.testing.assert_array_equal(a.policies[name].local, b.policies[name].local)


def test_the_unmutated_file_reads_back_bit_for_bit(written: tuple[Path, Solution]) -> None:
    path, sol = written
    back, _ = read_solution(path)
    same_numbers(back, sol)
    assert describe(path)["game_sha256"] == hashlib.sha256(sol.game_yaml.encode()).hexdigest()


# --------------------------------------------------------------------------- attributes
@pytest.mark.parametrize("key", sorted(REQUIRED_ATTRS))
def test_each_required_attribute_removed_is_refused(
    written: tuple[Path, Solution], tmp_path: Path, key: str
) -> None:
    path = variant(written[0], tmp_path / "r.h5", lambda f: f.attrs.__delitem__(key))
    refused_everywhere(path, key)


@pytest.mark.parametrize("key", sorted(set(OPTIONAL_ATTRS) - {"policies"}))
def test_each_optional_attribute_removed_still_reads(
    written: tuple[Path, Solution], tmp_path: Path, key: str
) -> None:
    path = variant(written[0], tmp_path / "o.h5", lambda f: f.attrs.__delitem__(key))
    same_numbers(read_solution(path)[0], written[1])
    describe(path)


#: Values of every type an attribute may be given: each attribute accepts only its own type.
WRONG = {
    "bool": np.bool_(True),
    "int": 7,
    "float": 2.5,
    "text": "7",
    "array": np.array([1, 2]),
}


def _accepts(key: str, kind: str) -> bool:
    typ = {**REQUIRED_ATTRS, **OPTIONAL_ATTRS}[key]
    return (
        (typ is str and kind == "text")
        or (typ is int and kind == "int")
        or (typ is float and kind in ("int", "float"))
    )


#: (attribute, wrong kind) pairs: every kind the attribute does not accept
WRONG_PAIRS = [
    (key, kind)
    for key in sorted(set(REQUIRED_ATTRS) | set(OPTIONAL_ATTRS) - {"policies"})
    for kind in sorted(WRONG)
    if not _accepts(key, kind)
]


@pytest.mark.parametrize(("key", "kind"), WRONG_PAIRS)
def test_attributes_of_the_wrong_type_are_refused(
    written: tuple[Path, Solution], tmp_path: Path, key: str, kind: str
) -> None:
    path = variant(written[0], tmp_path / "t.h5", set_attr(key, WRONG[kind]))
    refused_everywhere(path, key)


def test_format_version_as_text_or_bool_is_refused(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    for i, v in enumerate(["1", np.bool_(True), 1.0]):
        path = variant(written[0], tmp_path / f"v{i}.h5", set_attr("format_version", v))
        refused_everywhere(path, "format_version")


def test_edited_game_without_its_hash_is_refused(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    """The issue's first case: another game's text, hash removed. Used, it would pair the tables
    of example 1 with the kernels of example 2."""
    other = (GAMES / "example2.yaml").read_text()

    def edit(f: h5py.File) -> None:
        f.attrs["game_yaml"] = other
        del f.attrs["game_sha256"]

    refused_everywhere(variant(written[0], tmp_path / "g.h5", edit), "game_sha256")
    edited = variant(written[0], tmp_path / "h.h5", set_attr("game_yaml", other))
    refused_everywhere(edited, "does not match its game_sha256")


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("resolution_blue", 0),
        ("resolution_blue", -3),
        ("resolution_red", 2**62),
        ("solve_seconds", float("nan")),
        ("solve_seconds", float("inf")),
        ("options", "{not json"),
        ("options", "[1, 2]"),
        ("options", '{"resolution_blue": NaN}'),  # inspect --json would print it
        ("timings", '{"solve": Infinity}'),
        ("timings", "3"),
        ("policies", "some"),
    ],
)
def test_attributes_out_of_range_are_refused(
    written: tuple[Path, Solution], tmp_path: Path, key: str, value: object
) -> None:
    refused_everywhere(variant(written[0], tmp_path / "a.h5", set_attr(key, value)), key)


def test_an_oversized_attribute_is_refused_before_it_is_read(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    # 17 MiB of text (dense attribute storage): above the 16 MiB game-file limit
    path = variant(written[0], tmp_path / "big.h5", set_attr("game_name", "x" * (17 * 2**20)))
    refused_everywhere(path, "game_name")


# --------------------------------------------------------------------------- datasets
@pytest.mark.parametrize("name", DATASETS)
def test_each_dataset_removed_is_refused(
    written: tuple[Path, Solution], tmp_path: Path, name: str
) -> None:
    path = variant(written[0], tmp_path / "d.h5", lambda f: f.__delitem__(name))
    refused_everywhere(path, f"/{name}")


@pytest.mark.parametrize("name", DATASETS)
@pytest.mark.parametrize("how", ["int64", "float32", "text", "scalar", "one more row", "group"])
def test_each_dataset_of_the_wrong_type_or_shape_is_refused(
    written: tuple[Path, Solution], tmp_path: Path, name: str, how: str
) -> None:
    with h5py.File(written[0]) as f:
        data = f[name][()]
    mutated: dict[str, Edit] = {
        "int64": replace(name, np.round(data).astype(np.int64)),
        "float32": replace(name, data.astype(np.float32)),
        "text": replace(name, "abc"),
        "scalar": replace(name, 0.5),
        "one more row": replace(name, np.concatenate([data, data[:1]])),
        "group": lambda f: (f.__delitem__(name), f.create_group(name)),
    }
    refused_everywhere(variant(written[0], tmp_path / "w.h5", mutated[how]), f"/{name}")


@pytest.mark.parametrize("name", DATASETS)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_entries_are_refused_anywhere(
    written: tuple[Path, Solution], tmp_path: Path, name: str, value: float
) -> None:
    """One entry at a seeded random place in each table; the message names the entry."""
    with h5py.File(written[0]) as f:
        data = f[name][()]
    rng = np.random.default_rng(abs(hash((name, str(value)))) % 2**32)
    where = tuple(int(rng.integers(n)) for n in data.shape)
    data[where] = value
    path = variant(written[0], tmp_path / "n.h5", replace(name, data))
    lines = refused_everywhere(path, command=_reader_of(name))
    assert any(f"/{name}" in line for line in lines), lines
    if name.startswith("policies/"):
        # evaluate reads only the value tables (their contents checked); of the policy tables it
        # checks presence, dtype and shape: this damage does not touch what it computes with.
        r = runner.invoke(app, [EVALUATE[0], str(path), *EVALUATE[1:]])
        assert r.exit_code == 0, r.stderr


def _reader_of(name: str) -> list[str]:
    """A command that reads the contents of table ``name``: evaluate reads the grids and value
    tables, inspect (describe) every table."""
    return ["inspect"] if name.startswith("policies/") else EVALUATE


def test_grids_that_are_not_the_resolutions_grid_are_refused(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    with h5py.File(written[0]) as f:
        grid = f["grid/blue"][()]
    for i, bad in enumerate([grid[::-1], grid + 1e-6, np.roll(grid, 1, axis=1)]):
        path = variant(written[0], tmp_path / f"g{i}.h5", replace("grid/blue", bad))
        refused_everywhere(path, "not the grid of resolution 6")


def test_probabilities_out_of_range_and_huge_values_are_refused(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    with h5py.File(written[0]) as f:
        local = f["policies/blue_maxmin/local"][()]
        lower = f["values/lower"][()]
    local[0, 0, 0, 0, 0] = 1.5
    lower[1, 2, 3] = 1e308  # above (T + 1) * 1e300: no game's values can be that large
    path = variant(written[0], tmp_path / "p.h5", replace("policies/blue_maxmin/local", local))
    refused_everywhere(path, "/policies/blue_maxmin/local[0, 0, 0, 0, 0] is 1.5", ["inspect"])
    path = variant(written[0], tmp_path / "v.h5", replace("values/lower", lower))
    refused_everywhere(path, "/values/lower[1, 2, 3]")


def test_a_dataset_far_larger_than_the_file_is_refused_before_reading(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    """Chunked datasets are allocated lazily: a file of a few KB can declare terabytes. With
    resolutions to match, the shapes agree, so only the size check stands before the read."""
    R = 10**6

    def huge(f: h5py.File) -> None:
        f.attrs["resolution_blue"] = f.attrs["resolution_red"] = R
        f.attrs["options"] = f'{{"resolution_blue": {R}}}'  # as a solve at R would write it
        f.attrs["policies"] = "none"  # so that every table present agrees with R
        del f["policies"]
        for name in ("grid/blue", "grid/red"):
            del f[name]
            f.create_dataset(name, shape=(R + 1, 2), dtype="f8", chunks=(1024, 2))
        for name in ("values/lower", "values/upper"):
            del f[name]
            f.create_dataset(name, shape=(3, R + 1, R + 1), dtype="f8", chunks=(1, 64, 64))

    path = variant(written[0], tmp_path / "huge.h5", huge)
    assert path.stat().st_size < 10**6
    start = time.perf_counter()
    with pytest.raises(ResourceError, match="of memory, over the limit"):
        read_solution(path)
    with pytest.raises(ResourceError, match="of memory, over the limit"):
        describe(path)
    assert time.perf_counter() - start < 10  # nothing was read or allocated


# --------------------------------------------------------------------------- policies option
def test_policy_tables_absent_by_design(written: tuple[Path, Solution], tmp_path: Path) -> None:
    """Issue 13's ``policies`` option: "targets" drops the local tables, "none" the group."""

    def targets(f: h5py.File) -> None:
        f.attrs["policies"] = "targets"
        for name in POLICY_NAMES:
            del f[f"policies/{name}/local"]

    def none(f: h5py.File) -> None:
        f.attrs["options"] = '{"policies": "none"}'
        del f["policies"]

    sol = written[1]
    for edit in (targets, none):
        path = variant(written[0], tmp_path / "t.h5", edit)
        back, _ = read_solution(path)
        np.testing.assert_array_equal(back.lower, sol.lower)
        if edit is none:
            assert back.policies == {}
        else:  # the targets are kept, the local policies are absent
            assert set(back.policies) == set(POLICY_NAMES)
            for name, table in back.policies.items():
                assert table.local is None
                np.testing.assert_array_equal(table.target, sol.policies[name].target)
        describe(path)
    # without the option the same file is incomplete
    no_local = variant(
        written[0], tmp_path / "nl.h5", lambda f: f.__delitem__("policies/red_minmax/local")
    )
    refused_everywhere(no_local, "/policies/red_minmax/local is missing")
    # "targets" still requires the targets
    path = variant(
        written[0],
        tmp_path / "nt.h5",
        lambda f: (targets(f), f.__delitem__("policies/red_minmax/target")),
    )
    refused_everywhere(path, "/policies/red_minmax/target is missing")


# --------------------------------------------------------------------------- random mutations
def test_random_mutations_are_read_exactly_or_refused(
    written: tuple[Path, Solution], tmp_path: Path
) -> None:
    """Seeded random edits: an entry of a table set to a random float (finite or not), or an
    attribute replaced. Each file either reads back with exactly the stored numbers (the edit
    was harmless: a value within range) or is refused with exit 2; never anything else."""
    rng = np.random.default_rng(10)
    sol = written[1]
    keys = sorted(set(REQUIRED_ATTRS) | set(OPTIONAL_ATTRS))
    specials = [np.nan, np.inf, -np.inf, 1e308, -1e308, -1.0, 2.0, 0.25, 1e-300]
    for i in range(40):
        path = tmp_path / f"m{i}.h5"
        shutil.copy(written[0], path)
        with h5py.File(path, "a") as f:
            if i % 2:
                name = DATASETS[int(rng.integers(len(DATASETS)))]
                data = f[name][()]
                where = tuple(int(rng.integers(n)) for n in data.shape)
                data[where] = specials[int(rng.integers(len(specials)))]
                del f[name]
                f.create_dataset(name, data=data)
                expect = data
            else:
                key = keys[int(rng.integers(len(keys)))]
                f.attrs[key] = [np.bool_(False), 0, -1, 3.5, "", "x"][int(rng.integers(6))]
                expect = None
        try:
            back, _ = read_solution(path)
        except UserError as e:
            assert all(p.startswith(str(path)) and "\n" not in p for p in e.problems)
            continue
        if expect is not None:  # a harmless value: read back exactly as stored, all finite
            stored = {"values/lower": back.lower, "values/upper": back.upper}
            got = stored.get(name)
            if got is not None:
                np.testing.assert_array_equal(got, expect)
        for arr in (back.lower, back.upper, back.grid_blue, back.grid_red):
            assert np.all(np.isfinite(arr))
        np.testing.assert_array_equal(back.grid_blue, sol.grid_blue)
