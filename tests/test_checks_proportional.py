"""Checks proportional to what an operation can break (issue 16).

The tag commands that keep every point (simple-array, constant, connectivity; extend,
size, thickness and curvature only add point arrays) do not test their output for
self-intersections: the output's triangles are the input's, at the same coordinates, so
their intersections are the input's.  clip-array inserts points, but only on input
edges, and splits each triangle inside its own plane, so it cannot create a crossing
either.  These properties are checked here on random surfaces (hypothesis, derandomized
by the conftest profile), with the real self-intersection test as the judge.

Facts computed for an input (edge table, components, orientation) are reused for an
output with the same triangles (and points); the last tests check that the reused
facts always give the answers a fresh computation gives, also after in-place changes.
"""

from __future__ import annotations

import numpy as np
from conftest import icosphere
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cardiomesh_cli.algorithms import surface_tagger as tagging
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.validate import SurfaceFacts, failures, self_intersections, surface_failures

CHECKS = ["finite", "no_degenerate", "no_duplicate_cells", "manifold", "oriented", "closed", "outward",
          "no_self_intersections"]


@st.composite
def surfaces(draw):
    """One or two bumpy spheres (radii drawn per vertex), sometimes touching or crossing."""
    sub = draw(st.integers(1, 2))
    p, t = icosphere(1.0, sub)
    parts_p, parts_t = [], []
    n_parts = draw(st.integers(1, 2))
    for k in range(n_parts):
        r = np.array(draw(st.lists(st.floats(0.75, 1.25), min_size=len(p), max_size=len(p))))
        shift = np.array([draw(st.floats(1.2, 3.0)) * k, 0.0, 0.0])
        parts_t.append(t + sum(len(x) for x in parts_p))
        parts_p.append(p * r[:, None] + shift)
    s = Surface(np.vstack(parts_p), np.vstack(parts_t))
    s.tags = np.array(draw(st.lists(st.integers(1, 3), min_size=s.n_cells, max_size=s.n_cells)), np.int32)
    return s


def _field(draw, s):
    d = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    assume(np.linalg.norm(d) > 0.1)
    return s.points @ d + 0.3 * np.sin(3 * s.points[:, 0])


def _triangle_set(s):
    return {tuple(map(tuple, np.round(x, 15))) for x in s.points[np.sort(s.triangles, 1)]}


PROPERTY = settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@PROPERTY
@given(surfaces(), st.data())
def test_point_keeping_tag_operations_cannot_create_self_intersections(s, data):
    assume(len(self_intersections(s.points, s.triangles)) == 0)
    f = _field(data.draw, s)
    sigma = float(np.quantile(f, data.draw(st.floats(0.2, 0.8))))
    outs = [tagging.constant(s, 7, exclude=data.draw(st.sampled_from([(), (1,)]))),
            tagging.connectivity(s)[0]]
    try:
        outs.append(tagging.simple_array(s, f, sigma))
    except Exception as exc:  # an empty tag is refused: nothing was produced
        assert "empty" in str(exc)
    for out in outs:
        # the same coordinates, the same triangles: the intersections are the input's (none)
        assert np.array_equal(out.points, s.points) and np.array_equal(out.triangles, s.triangles)
        assert len(self_intersections(out.points, out.triangles)) == 0


@PROPERTY
@given(surfaces(), st.data())
def test_clip_array_inserts_points_on_edges_only_and_creates_no_self_intersection(s, data):
    assume(len(self_intersections(s.points, s.triangles)) == 0)
    if data.draw(st.booleans()):  # open it: the output is then open too, and as manifold
        s = Surface(s.points, s.triangles[data.draw(st.integers(1, 5)):], s.tags[:0] if s.tags is None else None)
        s.tags = np.ones(s.n_cells, np.int32) + (np.arange(s.n_cells) % 3 == 0)
    f = _field(data.draw, s)
    q = sorted(data.draw(st.lists(st.floats(0.2, 0.8), min_size=2, max_size=2)))
    sigma = float(np.quantile(f, q[0]))
    kind = data.draw(st.sampled_from(["value", "range", "exclude"]))
    try:
        if kind == "range":
            out = tagging.clip_array(s, f, value_range=(sigma, float(np.quantile(f, q[1])) + 1e-3))
        else:
            out = tagging.clip_array(s, f, sigma, exclude=(2,) if kind == "exclude" else ())
    except Exception as exc:
        assert "empty" in str(exc) or "not on" in str(exc) or "no triangle" in str(exc)
        return
    # a conforming subdivision: the input's manifoldness, orientation and closedness are
    # the output's (tag clip-array therefore checks only the new triangles' areas)
    topo = ["manifold", "oriented", "closed"]
    assert surface_failures(out, topo, SurfaceFacts(out)) == [] or not surface_failures(s, ["closed"]) == []
    for r in topo:
        assert bool(surface_failures(out, [r], SurfaceFacts(out))) == bool(surface_failures(s, [r], SurfaceFacts(s))), r
    used = out.points[np.unique(out.triangles)]  # (an opened input leaves some points unused)
    if kind != "range":
        # every output vertex is an input vertex or lies on an input edge (in its segment)
        edges = np.unique(np.sort(s.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), 1), axis=0)
        a, b = s.points[edges[:, 0]], s.points[edges[:, 1]]
        ab = b - a
        for q in used:
            tt = np.clip(((q - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
            assert np.min(np.linalg.norm(a + tt[:, None] * ab - q, axis=1)) < 1e-9
    else:  # the second level may cut the diagonal of a quad the first split: on an input triangle
        import igl

        d2 = igl.point_mesh_squared_distance(used, s.points, s.triangles)[0]
        assert np.sqrt(d2.max()) < 1e-9
    assert len(self_intersections(out.points, out.triangles)) == 0


@PROPERTY
@given(surfaces(), st.data())
def test_reused_facts_answer_as_a_fresh_computation(s, data):
    """An output that keeps the input's triangles (and maybe points) reuses its facts;
    the answers are those of a fresh computation, also after changes made in place."""
    base = failures(s, CHECKS)
    assert base == surface_failures(s, CHECKS, SurfaceFacts(s))
    out = Surface(s.points, s.triangles, np.full(s.n_cells, 9, np.int32))  # re-tagged, shares arrays
    assert failures(out, CHECKS) == base
    change = data.draw(st.sampled_from(["flip", "move", "split", "none"]))
    if change == "flip":  # in place: the shared triangles change under the input's facts
        i = data.draw(st.integers(0, s.n_cells - 1))
        s.triangles[i] = s.triangles[i, ::-1]
    elif change == "move":
        i = data.draw(st.integers(0, s.n_points - 1))
        s.points[i] *= data.draw(st.sampled_from([0.0, 1.5, 3.0]))
    elif change == "split":  # a different surface with the same points
        out = Surface(s.points, s.triangles[1:], None)
    assert failures(out, CHECKS) == surface_failures(out, CHECKS, SurfaceFacts(out))


def test_output_check_reuses_the_input_edge_table(monkeypatch):
    """The output of a re-tagging costs no second edge table (the expensive fact)."""
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli import validate

    p, t = icosphere(1.0, 3)
    s = Surface(p, t, np.ones(len(t), np.int32))
    assert failures(s, ["manifold", "oriented", "closed"]) == []
    calls = []
    real = topology.edge_info
    monkeypatch.setattr(validate.topology, "edge_info", lambda tris: (calls.append(1), real(tris))[1])
    out = tagging.constant(s, 5)
    assert out.triangles is not s.triangles  # a copy, equal: found by content
    assert failures(out, ["finite", "manifold", "oriented", "closed", "no_degenerate"]) == []
    assert calls == []
    out.triangles[0] = out.triangles[0, ::-1]  # now it differs: computed afresh
    assert failures(out, ["oriented"]) and calls == [1]


def test_thickening_tests_its_crossings_once(tmp_path, monkeypatch):
    """thicken's crossing guard tests the moved surface for self-intersections; the check
    before saving finds that answer again (same points and triangles) instead of testing
    a second time: one test for a one-pass thickening, command included."""
    import cardiomesh_cli.validate as validate
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.algorithms.surface_thickness import thickness_field

    shell = generate("shell", inner_radius=10, outer_radius=12, offset=1.5, size=1.0)
    shell.point_data["thickness"] = thickness_field(shell.points, shell.triangles, shell.tags, [1], [2]).thickness
    src = tmp_path / "shell.vtp"
    write_mesh(shell, src)
    calls = []
    real = validate.self_intersections
    monkeypatch.setattr(validate, "self_intersections", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    assert main(["thicken", str(src), "--min", "1.5", "-o", str(tmp_path / "t.vtp")]) == 0
    assert len(calls) == 1
    out = read_mesh(tmp_path / "t.vtp")
    assert len(real(out.points, out.triangles)) == 0 and not np.array_equal(out.points, shell.points)
