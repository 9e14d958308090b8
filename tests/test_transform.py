"""cardiomesh transform: scale, rotations, translation and ring alignment; and
cardiomesh cap: flat caps over boundary rings that reuse the ring's vertices."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import icosphere


def _sphere():
    from cardiomesh_cli.mesh import Surface

    p, f = icosphere(5.0, 2)
    s = Surface(p, f, np.where(p[f].mean(1)[:, 0] > 0, 1, 2).astype(np.int32))
    s.point_data["normal"] = p / np.linalg.norm(p, axis=1, keepdims=True)
    return s


def _tube(**kw):
    from cardiomesh_cli import samples

    return samples.generate("tube", **{"radius": 3.0, "length": 12.0, "size": 1.0, **kw})


def _rot(axis, deg):
    from cardiomesh_cli.algorithms.transform import rotation_matrix

    return rotation_matrix(axis, deg)


def test_rotation_matrix_is_right_handed_and_orthogonal():
    R = _rot("z", 90)
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0]) and np.allclose(R @ [0, 1, 0], [-1, 0, 0])
    Q = _rot([1, 2, 3], 37)
    assert np.allclose(Q @ Q.T, np.eye(3)) and np.linalg.det(Q) == pytest.approx(1)
    assert np.allclose(Q @ np.array([1, 2, 3]), [1, 2, 3])  # the axis is fixed


@settings(max_examples=25, deadline=None)
@given(axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: np.linalg.norm(a) > 0.1),
       deg=st.floats(-360, 360), centre=st.tuples(*[st.floats(-20, 20)] * 3),
       shift=st.tuples(*[st.floats(-50, 50)] * 3), scale=st.sampled_from([None, 2.0, 0.5, -1.0, -3.0]))
def test_composed_transform_is_the_affine_map_and_keeps_orientation(axis, deg, centre, shift, scale):
    """Invariant: points map by scale -> rotation about the centre -> translation;
    lengths scale by |s|, the surface stays outward even through a mirror, vector
    arrays turn with the mesh (and keep unit length)."""
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.algorithms.transform import transform_mesh

    s = _sphere()
    out, M = transform_mesh(s, shift, [(axis, deg, centre)], scale)
    k = 1.0 if scale is None else scale
    Q = _rot(axis, deg)
    c = np.asarray(centre)
    expect = (Q @ (k * s.points - c).T).T + c + np.asarray(shift)
    assert np.allclose(out.points, expect, atol=1e-9)
    assert np.allclose(out.points, s.points @ M[:3, :3].T + M[:3, 3], atol=1e-9)
    e0, e1 = (np.sort(np.linalg.norm(m.points[m.triangles] - m.points[np.roll(m.triangles, 1, axis=1)], axis=2), axis=1)
              for m in (s, out))
    assert np.allclose(e1, abs(k) * e0)
    v0 = topology.signed_volume(s.points, s.triangles)
    assert topology.signed_volume(out.points, out.triangles) == pytest.approx(abs(k) ** 3 * v0, rel=1e-9)
    assert (out.tags == s.tags).all()
    n = out.point_data["normal"]
    centre_out = out.points.mean(0)
    radial = (out.points - centre_out) / np.linalg.norm(out.points - centre_out, axis=1, keepdims=True)
    assert np.allclose(np.abs(np.einsum("ij,ij->i", n, radial)), 1.0, atol=1e-9)


def test_align_ring_puts_the_ring_on_the_target_rigidly():
    from cardiomesh_cli.kernels.rings import extract_rings, select_ring
    from cardiomesh_cli.algorithms.transform import transform_mesh

    t = _tube()
    target, normal = np.array([-7.0, 1.0, 5.0]), np.array([-2.0, 0.0, 1.0])
    out, M = transform_mesh(t, align_ring="near:0,0,0", to=(target, normal))
    r = select_ring(extract_rings(out), "near:-7,1,5")
    assert np.allclose(r.centroid, target, atol=1e-9)
    assert np.allclose(r.normal, normal / np.linalg.norm(normal), atol=1e-9)
    # rigid: the other ring is still 12 mm away along the axis, distances kept
    other = [x for x in extract_rings(out) if x.label != r.label][0]
    assert np.allclose(other.centroid, target + 12 * normal / np.linalg.norm(normal), atol=1e-9)
    assert np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3))
    # opposite normals (a 180 degree turn) and a preceding scale
    out, _ = transform_mesh(t, scale=0.5, align_ring="near:0,0,0", to=((1, 2, 3), (0, 0, -1)))
    r = select_ring(extract_rings(out), "near:1,2,3")
    assert np.allclose(r.centroid, [1, 2, 3], atol=1e-9) and np.allclose(r.normal, [0, 0, -1], atol=1e-9)
    assert r.perimeter == pytest.approx(0.5 * extract_rings(t)[0].perimeter)


def test_mirrored_volume_mesh_stays_positive(tmp_path):
    from cardiomesh_cli.validate import failures
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
    from cardiomesh_cli.algorithms.transform import transform_mesh

    m, _, _ = tetmesh(_sphere(), 2.0, None, "conforming", 3)
    out, _ = transform_mesh(m, scale=-1.5)
    assert failures(out, ["no_inverted", "conforming", "tagged"]) == []
    assert np.allclose(out.points, -1.5 * m.points)


def test_cli_transform_and_its_errors(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh, write_mesh

    src = tmp_path / "tube.vtp"
    write_mesh(_tube(), src)
    out = tmp_path / "moved.vtp"
    r = cli("transform", src, "-o", out, "--rotate", "x:90@0,0,6", "--translate", "1,0,0")
    assert r.code == 0, r.err
    a, b = read_mesh(src), read_mesh(out)
    assert np.allclose(b.points, (_rot("x", 90) @ (a.points - [0, 0, 6]).T).T + [1, 0, 6], atol=1e-9)
    prov = json.loads((tmp_path / "moved.vtp.json").read_text())
    assert "matrix" in json.dumps(prov)
    for args, word in [
        (["--to", "0,0,0:0,0,1"], "--align-ring"),
        ([], "nothing to do"),
        (["--rotate", "x90"], "AXIS:DEGREES"),
        (["--rotate", "w:90"], "x, y, z"),
        (["--scale", "0"], "non-zero"),
        (["--align-ring", "R1"], "--to"),
        (["--align-ring", "R7", "--to", "0,0,0:0,0,1"], "unknown ring"),
        (["--align-ring", "R1", "--to", "0,0,0:0,0,0"], "zero length"),
    ]:
        bad = tmp_path / "bad.vtp"
        r = cli("transform", src, "-o", bad, *args)
        assert r.code == 2 and word in r.err, (args, r.err)
        assert not bad.exists()


# ------------------------------------------------------------------------- cap


def test_cap_closes_the_tube_reusing_its_rings():
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.validate import failures
    from cardiomesh_cli.algorithms.capping import cap_rings

    t = _tube()
    rings = extract_rings(t)
    out, report = cap_rings(t)
    assert failures(out, ["closed", "manifold", "oriented", "outward", "no_self_intersections"]) == []
    assert [x[1] for x in report] == [2, 3]  # one new tag per cap
    # the input is kept as it is: same points first, same triangles; one centre per cap
    assert out.n_points == t.n_points + 2 and np.array_equal(out.points[:t.n_points], t.points)
    assert np.array_equal(out.triangles[:t.n_cells], t.triangles)
    for r, (_, tag, k, _how) in zip(rings, report):
        fan = out.triangles[out.tags == tag]
        assert k == r.n_points == len(fan)
        assert set(np.unique(fan)) == set(r.vertices.tolist()) | {int(fan[:, 2].max())}
    # the volume is about the polygonal prism: n-gon area x length
    n = rings[0].n_points
    R = np.linalg.norm(rings[0].points - rings[0].centroid, axis=1).mean()
    assert topology.signed_volume(out.points, out.triangles) == pytest.approx(
        0.5 * n * R ** 2 * np.sin(2 * np.pi / n) * 12.0, rel=0.01)  # staggered rings: not a prism exactly


def test_cli_cap_one_ring_and_errors(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.kernels.rings import extract_rings

    src = tmp_path / "tube.vtp"
    write_mesh(_tube(), src)
    out = tmp_path / "one.vtp"
    r = cli("cap", src, "-o", out, "--rings", "near:0,0,12", "--tag", 6)
    assert r.code == 0, r.err
    s = read_mesh(out)
    (left,) = extract_rings(s)
    assert np.allclose(left.centroid, [0, 0, 0], atol=1e-9)
    assert set(map(int, np.unique(s.tags))) == {1, 6}
    bad = tmp_path / "bad.vtp"
    r = cli("cap", src, "-o", bad, "--rings", "near:0,0,12", "--require-closed")
    assert r.code == 2 and "closed" in r.err and not bad.exists()
    r = cli("cap", out, "-o", bad, "--rings", "R1;R1")
    assert r.code == 2 and "twice" in r.err and not bad.exists()
    closed = tmp_path / "closed.vtp"
    assert cli("cap", src, "-o", closed).code == 0
    r = cli("cap", closed, "-o", bad)
    assert r.code == 2 and "closed" in r.err and not bad.exists()
