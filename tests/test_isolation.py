"""A C library that crashes (gmsh segfaults on some sliver surfaces) must not take the
command with it: the call runs in a forked child and the crash becomes an exit-2 error."""

from __future__ import annotations

import os
import signal

import pytest

from cardiomesh_cli.kernels.parallel import ChildCrashed, run_isolated


def _crash():
    os.kill(os.getpid(), signal.SIGSEGV)


def _fail():
    raise ValueError("bad value 3")


def _big(n):
    import numpy as np

    return np.arange(n, dtype=np.int64), {"k": "v"}


def test_run_isolated_returns_raises_and_reports_a_crash():
    a, d = run_isolated(_big, 3_000_000)       # 24 MB through the pipe
    assert a.sum() == 3_000_000 * 2_999_999 // 2 and d == {"k": "v"}
    with pytest.raises(ValueError, match="bad value 3"):
        run_isolated(_fail)
    with pytest.raises(ChildCrashed) as exc:
        run_isolated(_crash)
    assert exc.value.signal_name == "SIGSEGV"


def test_tetmesh_on_a_surface_gmsh_crashes_on_exits_2_not_139(cli, tmp_path):
    """seg-lv-cavity at 1.5 mm voxels, not remeshed: slivers of quality 0.008 on which
    gmsh 4.x segfaults.  The conforming engine now says so (exit 2, one error line naming
    the file); should gmsh one day mesh it, exit 0 with a valid mesh is right too.  auto
    remeshes it first and meshes it."""
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.validate import failures

    src, out = tmp_path / "c.vtp", tmp_path / "c.vtu"
    write_mesh(generate("seg-lv-cavity", voxel=1.5), src)
    r = cli("tetmesh", src, "-o", out, "--size", "2", "--engine", "conforming")
    assert r.code in (0, 2), (r.code, r.err[-500:])
    if r.code == 2:
        errors = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
        # gmsh crashes on it, or (with the size grown from the surface) meshes it with the
        # flat tetrahedra its slivers need, which the conforming engine refuses by name
        assert len(errors) == 1 and "c.vtp" in errors[0]
        assert "gmsh crashed" in errors[0] or "flat tetrahedra" in errors[0]
        assert not out.exists()
    else:
        assert failures(read_mesh(out), ["no_inverted", "conforming"]) == []
    r = cli("tetmesh", src, "-o", out, "--size", "2")
    assert r.code == 0 and "remeshed first" in r.err, r.err[-500:]
    assert failures(read_mesh(out), ["no_inverted", "conforming"]) == []
