"""Shared fixtures: the sample data (made by cardiomesh itself at the start of the
session, see ``samplefiles.py``) and an in-process CLI runner."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings as _hsettings

# property tests explore the same examples on every run: CI results are reproducible
_hsettings.register_profile("cardiomesh", derandomize=True, deadline=None)
_hsettings.load_profile("cardiomesh")

ROOT = Path(__file__).resolve().parents[1]
#: the session's sample data: written by ``cardiomesh sample`` when the session starts.
#: Processes the tests start (multiprocessing children importing a test module) inherit the
#: folder through the environment instead of making, and leaking, an empty one of their own.
_DATA_ENV = "CARDIOMESH_TEST_DATA_DIR"
if os.environ.get(_DATA_ENV) and Path(os.environ[_DATA_ENV]).is_dir():
    DATA, _OWN_DATA = Path(os.environ[_DATA_ENV]), False
else:
    DATA, _OWN_DATA = Path(tempfile.mkdtemp(prefix="cardiomesh-test-data-")), True
    os.environ[_DATA_ENV] = str(DATA)
#: malformed inputs, written by ``badfiles.make_bad_files`` into DATA/bad
BAD = DATA / "bad"


def pytest_sessionstart(session):
    from samplefiles import make_sample_files

    t0 = time.perf_counter()
    make_sample_files(DATA)
    try:
        from badfiles import make_bad_files
    except ImportError:  # pragma: no cover - while the fixture module is being written
        make_bad_files = None
    if make_bad_files is not None:
        make_bad_files(BAD)
    session.config._cardiomesh_data_seconds = time.perf_counter() - t0


def pytest_report_header(config):
    return f"cardiomesh test data: generated into {DATA}"


def pytest_sessionfinish(session, exitstatus):
    if _OWN_DATA:
        shutil.rmtree(DATA, ignore_errors=True)


# -- meta-check: every built-in command is really run by some test (tests/commandrecord.py)
def pytest_configure(config):
    from commandrecord import CommandRecord

    config.pluginmanager.register(CommandRecord(config, Path(__file__).parent), "cardiomesh-command-record")
# -- end of the meta-check


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


class CliResult:
    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err

    def json(self):
        return json.loads(self.out)


@pytest.fixture
def cli(capsys):
    """Run ``cardiomesh ARGS`` in-process; returns exit code, stdout and stderr."""
    from cardiomesh_cli.cli import main

    def run(*args) -> CliResult:
        capsys.readouterr()
        code = main([str(a) for a in args])
        cap = capsys.readouterr()
        return CliResult(code, cap.out, cap.err)

    return run


def icosphere(radius: float = 1.0, subdivisions: int = 2, center=(0.0, 0.0, 0.0)):
    """A small closed, outward-oriented triangle sphere (points, triangles)."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], np.int64)
    for _ in range(subdivisions):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        ue, inv = np.unique(e, axis=0, return_inverse=True)
        mid = (v[ue[:, 0]] + v[ue[:, 1]]) / 2
        m = inv.reshape(3, -1).T + len(v)
        v = np.vstack([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.vstack([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                       np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    v = v / np.linalg.norm(v, axis=1, keepdims=True) * radius + np.asarray(center, float)
    return v, f


def watertight_by_edges(T) -> bool:
    """The watertight rule from the edge table (the oracle of ``is_watertight`` and
    ``SurfaceFacts.watertight``): triangles, every edge in two, once each way."""
    from cardiomesh_cli.kernels import topology

    e = topology.edge_info(T)
    return bool(len(T) > 0 and (e.counts == 2).all() and not e.inconsistent.any())


def assert_near_changed_is_boxes_asked(P, T, groups) -> None:
    """``intersect._near_changed`` (the grouped test's subset by vertex flags) = the
    triangles ``_boxes_asked`` keeps by their boxes, or None only when that subset is
    three quarters of the triangles or more."""
    from cardiomesh_cli.kernels import intersect as K

    lo, hi = K._boxes(P, T)
    cell = K._cell_size(P, T)
    want = np.flatnonzero(K._boxes_asked(lo, hi, groups, cell))
    got = K._near_changed(P, T, groups, cell)
    if got is not None:
        assert np.array_equal(got, want)
    else:
        assert len(want) >= 0.75 * len(T)


def tube(r: float = 5.0, length: float = 30.0, nu: int = 40, nv: int = 61):
    """An open structured cylinder along z (rings at z = 0 and z = length), outward normals."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    z = np.linspace(0, length, nv)
    U, Z = np.meshgrid(u, z)
    P = np.stack([r * np.cos(U).ravel(), r * np.sin(U).ravel(), Z.ravel()], 1)
    i, j = np.meshgrid(np.arange(nv - 1), np.arange(nu), indexing="ij")
    a = (i * nu + j).ravel()
    b = (i * nu + (j + 1) % nu).ravel()
    F = np.vstack([np.stack([a, b, b + nu], 1), np.stack([a, b + nu, a + nu], 1)])
    return P, F


@pytest.fixture
def sphere_surface():
    from cardiomesh_cli.mesh import Surface

    p, f = icosphere(10.0, 2)
    return Surface(p, f, np.where(p[f].mean(1)[:, 2] > 0, 1, 2).astype(np.int32))
