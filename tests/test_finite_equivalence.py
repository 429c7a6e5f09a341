"""The count-space engine reproduces the finite-population numbers of the code it replaced.

``tests/data/finite_equivalence.npz`` holds, for every case of :data:`tests.finite_cases.CASES`,
what the pre-engine code computed (commit 49b2e55: exact evaluation by forward law propagation,
the best response's Fourier-domain DP, the finite value's backward induction): exact values,
best-response and finite-value tables at every reachable joint count state (NaN elsewhere), the
optimal allocations and first allocations. Tolerance 1e-12 absolute on values (the engine sums
the same expectations in another order, backward instead of forward for evaluation, so they agree
to rounding, about 1e-15 on these O(1) values; the LPs of the mixed value see stage matrices equal
to rounding and HiGHS returns the same vertex); reachable sets and allocations exactly (the tie
rule is unchanged and these games have no ties up to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.finite_cases import CASES, FIXTURE, compute_case

#: Values agree to rounding (see the module docstring).
TOL = 1e-12
#: Arrays compared exactly: integers (allocations, counts, reachable sets, LP counts).
EXACT = ("allocations", "blue_first", "red_first", "reachable", "support", "lps")


@pytest.fixture(scope="module")
def fixture() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", list(CASES))
def test_engine_matches_pinned_numbers(name: str, fixture: dict[str, np.ndarray]) -> None:
    got = compute_case(name)
    want = {k.split("/", 1)[1]: v for k, v in fixture.items() if k.startswith(name + "/")}
    assert sorted(got) == sorted(want)
    for key, ref in want.items():
        new = got[key]
        assert new.shape == ref.shape, (key, new.shape, ref.shape)
        if key in EXACT:
            assert np.array_equal(new, ref), key
        else:
            assert np.array_equal(np.isnan(new), np.isnan(ref)), f"{key}: reachable states differ"
            np.testing.assert_allclose(new, ref, rtol=0, atol=TOL, err_msg=key)
