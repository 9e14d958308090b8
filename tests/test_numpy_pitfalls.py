"""numpy 2.4's ``np.unique`` inserts every element into a hash table when asked for the
values alone (3M vertex ids: 1.29 s against 0.036 s by a sort), and the set routines that
call it (``setdiff1d``, ``setxor1d``, ``union1d``, ``intersect1d`` without
``assume_unique``) with it: ``thickness`` at 1M triangles spent 5.6 s of 15.5 s there.  The
package uses ``kernels.topology.unique_sorted`` instead; this test keeps it that way."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SET_ROUTINES = {"setdiff1d", "setxor1d", "union1d", "intersect1d"}


def _calls(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "np":
            yield node


def _offending(path: Path) -> list[str]:
    out = []
    for call in _calls(ast.parse(path.read_text(), str(path))):
        kw = {k.arg: k.value for k in call.keywords}
        name = call.func.attr
        if name == "unique" and not any(k in kw for k in ("return_index", "return_inverse", "return_counts", "axis")):
            out.append(f"{path.relative_to(ROOT)}:{call.lineno}: np.unique of the values alone")
        elif name in SET_ROUTINES and not (isinstance(kw.get("assume_unique"), ast.Constant)
                                           and kw["assume_unique"].value is True):
            out.append(f"{path.relative_to(ROOT)}:{call.lineno}: np.{name} without assume_unique=True")
    return out


def test_no_hash_based_unique_in_the_package():
    files = sorted((ROOT / "cardiomesh_cli").rglob("*.py")) + sorted((ROOT / "plugins").rglob("*.py"))
    assert files
    bad = [line for f in files for line in _offending(f)]
    assert not bad, "use kernels.topology.unique_sorted (numpy's hash unique is slow):\n" + "\n".join(bad)


@pytest.mark.parametrize("values", [
    np.array([5, 3, 5, 1, 3, 0], np.int64),
    np.array([[2, 1], [1, 7]], np.int32),
    np.array([True, False, True]),
    np.array([], np.int64),
    np.array([3.0, np.nan, 1.0, np.nan]),      # floats: np.unique's own rule (one NaN)
    np.random.default_rng(0).integers(0, 1000, 5000).astype(np.uint16),
])
def test_unique_sorted_is_np_unique(values):
    from cardiomesh_cli.kernels.topology import unique_sorted

    got, want = unique_sorted(values), np.unique(values)
    assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True)
    u, inv, cnt = unique_sorted(values, return_inverse=True, return_counts=True)
    wu, winv, wcnt = np.unique(values.ravel(), return_inverse=True, return_counts=True)
    assert np.array_equal(u, wu, equal_nan=True) and np.array_equal(inv, winv) and np.array_equal(cnt, wcnt)
