"""Local repair of the few bad triangles a remesher leaves: edge flips, edge
collapses, point moves (to the best of a few trial positions: the neighbours' mean and the
triangles' ideal points) and flips accepted together with the moves of their points, around
each triangle below a quality, keeping tag borders, creases, open rings and fixed points.

The work is local: a loop over the bad triangles only (tens on a remeshed
surface), each looking at the fans of its corners.  Every operation must raise the
worst quality of the triangles it replaces, keep each new triangle's normal within
``max_turn`` degrees of the normals it replaces, and keep its edges no longer than
``max_length`` or, where the replaced triangles already had a longer one (MMG leaves a
few edges past 2 h), than that; a collapse must pass the link condition (the surface
stays manifold).
"""

from __future__ import annotations

import math

import numpy as np


#: below this many triangles :func:`_quality` and :func:`_normal` run on Python floats (the
#: loop's calls are on a fan, 2-12 triangles, where numpy's per-call cost was 0.1 ms of each)
SMALL = 32
_Q = 4.0 * math.sqrt(3.0)


def _quality(p: np.ndarray) -> np.ndarray:
    """(k, 3, 3) corner coordinates -> quality 4·√3·area / Σ edge² (as kernels.quality).
    Below :data:`SMALL` triangles the same operations in the same order on Python floats
    (the same bits: each a single IEEE operation, sums left to right as numpy's over three)."""
    if len(p) < SMALL:
        return np.array([_quality1(*c) for c in p.tolist()], np.float64)
    e0, e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(e0, -e2), axis=1)
    s = (e0 ** 2).sum(1) + (e1 ** 2).sum(1) + (e2 ** 2).sum(1)
    return np.divide(_Q * area, s, out=np.zeros_like(s), where=s > 0)


def _cross1(a, b, c) -> tuple:
    """(b − a) × (c − a) of three points given as Python floats, with the components and
    their squared length as numpy's ``cross`` and ``norm`` make them (c − a is the
    array form's −e2 exactly: IEEE subtraction is antisymmetric)."""
    u0, u1, u2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    v0, v1, v2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    x = u1 * v2 - u2 * v1
    y = u2 * v0 - u0 * v2
    z = u0 * v1 - u1 * v0
    return x, y, z, x * x + y * y + z * z


def _quality1(a, b, c) -> float:
    area = 0.5 * math.sqrt(_cross1(a, b, c)[3])
    s = 0.0                                    # (0 + x is x: the array form's sum exactly)
    for p, q in ((b, a), (c, b), (a, c)):      # the edges e0, e1, e2 of the array form
        d0, d1, d2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
        s += d0 * d0 + d1 * d1 + d2 * d2
    return _Q * area / s if s > 0 else 0.0


def _normal(p: np.ndarray) -> np.ndarray:
    if len(p) < SMALL:
        out = []
        for a, b, c in p.tolist():
            x, y, z, n2 = _cross1(a, b, c)
            ln = max(math.sqrt(n2), 1e-300)
            out.append((x / ln, y / ln, z / ln))
        return np.array(out, np.float64).reshape(-1, 3)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


class _Rows(dict):
    """Triangle id -> its corners as a tuple of ints, made from the mesh's ``T`` on first use."""

    def __init__(self, mesh):
        super().__init__()
        self.mesh = mesh

    def __missing__(self, t):
        row = self[t] = tuple(self.mesh.T[t].tolist())
        return row


class _Mesh:
    def __init__(self, points, tris, tags, fixed, feature_keys):
        self.P = np.array(points, np.float64, copy=True)
        self.moved = np.zeros(len(self.P), bool)   # the points :meth:`move` moved
        # triangles, tags and live flags in buffers with room to grow (appending by vstack copied
        # the whole mesh at every operation: 5 ms each at 1M triangles)
        T = np.asarray(tris, np.int64).reshape(-1, 3)
        G = np.asarray(tags)
        self.nt = len(T)
        self.nt0 = self.nt                     # the input's triangles are the first nt0
        cap = self.nt + max(64, self.nt // 16)
        self._T = np.empty((cap, 3), np.int64)
        self._T[:self.nt] = T
        self._G = np.empty(cap, G.dtype)
        self._G[:self.nt] = G
        self._alive = np.zeros(cap, bool)
        self._alive[:self.nt] = True
        self.fixed = np.asarray(fixed, bool)
        self.n = len(self.P)
        self.features = set(feature_keys)
        order = np.argsort(self.T.ravel(), kind="stable")
        counts = np.bincount(self.T.ravel(), minlength=self.n)
        self.ptr = np.r_[0, np.cumsum(counts)]
        self.v2t_flat = order // 3
        self.v2t_over: dict[int, set] = {}
        # the triangles' corners as Python tuples, for the membership tests of the fans
        # (``b in T[t]`` on a numpy row cost ~10 µs; on a tuple, 50 ns), made for the
        # triangles the loop looks at only (all of them: 1.1 s at 1M triangles)
        self.rows = _Rows(self)
        self.cls_cache: dict[int, int] = {}   # :func:`_cls` per point, while its fan is unchanged
        self.frozen = False   # the points of feature curves fixed too (``improve_worst(worst_first=)``)
        # :func:`_acceptable`'s rule: None, an operation must raise its neighbourhood's worst
        # triangle; a quality, it may lower it down to that (:func:`collapse_short`)
        self.floor = None
        # (:func:`collapse_short`) per tag, the net area change its operations may make in all
        # (None: any), and what they have made (:func:`_within_area_budget`)
        self.area_budget: dict | None = None
        self.area_spent: dict = {}
        # every triangle's quality (the sweeps' selection and the operations' "before"),
        # measured again only where a triangle is new or a corner moved (a whole-surface pass
        # was 0.3-0.5 s a sweep at 1M); ``q_dirty``: the ids whose value is not current
        self._q = np.empty(cap)
        self.q_known = False
        self.q_dirty: set[int] = set()

    def quality_min(self, tris) -> float:
        """The smallest quality of the live triangles ``tris`` (``_quality(P[T[tris]]).min()``,
        from the kept values; a triangle whose value is not current is measured, on Python
        floats: the same bits)."""
        if not self.q_known:
            self.qualities()
        q, dirty, rows, P = self._q, self.q_dirty, self.rows, self.P
        best = math.inf
        for t in tris:
            if t in dirty:
                a, b, c = rows[t]
                v = _quality1(P[a].tolist(), P[b].tolist(), P[c].tolist())
                q[t] = v
                dirty.discard(t)
            else:
                v = float(q[t])
            if v < best:
                best = v
        return best

    def move(self, v: int, position) -> None:
        """Point v to ``position``; the qualities of its triangles are measured again."""
        self.P[v] = position
        self.moved[v] = True
        self.q_dirty.update(self.tris_of(v))

    def qualities(self) -> np.ndarray:
        """The quality of every triangle (dead ones too: mask with :attr:`alive`)."""
        if not self.q_known:
            self._q[:self.nt] = _quality(self.P[self.T])
            self.q_known = True
        elif self.q_dirty:
            ids = np.fromiter(sorted(self.q_dirty), np.int64, len(self.q_dirty))
            self._q[ids] = _quality(self.P[self.T[ids]])
        self.q_dirty.clear()
        return self._q[:self.nt]

    @property
    def T(self) -> np.ndarray:
        return self._T[:self.nt]

    @property
    def G(self) -> np.ndarray:
        return self._G[:self.nt]

    @property
    def alive(self) -> np.ndarray:
        return self._alive[:self.nt]

    def key(self, a, b):
        return (min(a, b), max(a, b))

    def tris_of(self, v):
        s = self.v2t_over.get(v)
        if s is None:
            s = {int(t) for t in self.v2t_flat[self.ptr[v]:self.ptr[v + 1]]}
            self.v2t_over[v] = s
        return s

    def edge_tris(self, a, b):
        rows = self.rows
        return [t for t in self.tris_of(a) if b in rows[t]]

    def is_feature(self, a, b, tris=None):
        tris = self.edge_tris(a, b) if tris is None else tris
        if len(tris) != 2:
            return True
        return self.G[tris[0]] != self.G[tris[1]] or self.key(a, b) in self.features

    def neighbours(self, v):
        rows = self.rows
        return {x for t in self.tris_of(v) for x in rows[t]} - {v}

    def replace(self, old: list, new_tris: np.ndarray, new_tags):
        for t in old:
            self.alive[t] = False
            for v in self.rows[t]:
                self.tris_of(v).discard(t)
                self.cls_cache.pop(v, None)
        start, k = self.nt, len(new_tris)
        if start + k > len(self._T):              # grow the buffers by half
            cap = (start + k) * 3 // 2 + 64
            for name, width in (("_T", 3), ("_G", 0), ("_alive", 0), ("_q", 0)):
                old_buf = getattr(self, name)
                buf = np.zeros((cap, 3) if width else cap, old_buf.dtype)
                buf[:start] = old_buf[:start]
                setattr(self, name, buf)
        self._T[start:start + k] = new_tris
        self._G[start:start + k] = new_tags
        self._alive[start:start + k] = True
        self.nt = start + k
        for k, tri in enumerate(map(tuple, np.asarray(new_tris, np.int64).tolist())):
            self.rows[start + k] = tri
            self.q_dirty.add(start + k)
            for v in tri:
                self.tris_of(v).add(start + k)
                self.cls_cache.pop(v, None)


def _corners(m: _Mesh, tris: np.ndarray, moved=None) -> np.ndarray:
    """Corner coordinates (k, 3, 3) of ``tris``, with ``moved = (v, position)`` standing
    for point v at a trial position (a local change: no copy of all the points)."""
    pn = m.P[tris]
    if isinstance(moved, dict):
        tr = np.asarray(tris)
        for v, pos in moved.items():
            pn[tr == v] = pos
    elif moved is not None:
        pn[np.asarray(tris) == moved[0]] = moved[1]
    return pn


def _longest(p: np.ndarray) -> float:
    """The longest edge of the (k, 3, 3) corners (``norm(p - roll(p, 1, axis=1), axis=2).max()``;
    below :data:`SMALL` triangles on Python floats, the same bits)."""
    if len(p) >= SMALL:
        return float(np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max())
    best = -math.inf
    for tri in p.tolist():
        for k in range(3):
            a, b = tri[k], tri[k - 1]
            d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
            best = max(best, math.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
    return best


def _acceptable(m: _Mesh, old: list, new: np.ndarray, max_turn: float, max_length: float, moved=None) -> bool:
    q_old = m.quality_min(old)
    pn = _corners(m, new, moved)
    q_new = _quality(pn)
    floor = m.floor
    if floor is None:
        if q_new.min() <= q_old + 1e-6:
            return False
    elif q_new.min() < min(floor, q_old):     # (:func:`collapse_short`: no worse than the floor)
        return False
    L = _longest(pn)
    po = m.P[m.T[old]]
    if L > max_length and L > _longest(po):   # too long, unless the old triangles had a longer edge
        return False
    n_old = _normal(po)
    n_new = _normal(pn)
    # each new triangle close to every old one it overlaps: compare with the mean old normal
    # and with the closest old normal
    c = np.cos(np.radians(max_turn))
    best = (n_new @ n_old.T).max(1)
    return bool((best >= c).all())


def _within_area_budget(m: _Mesh, old: list, new: np.ndarray, new_tags, moved=None) -> bool:
    """Whether replacing the triangles ``old`` by ``new`` (tags ``new_tags``) keeps every tag's
    area change within what :attr:`_Mesh.area_budget` has left, spending it if so (no budget:
    always)."""
    budget = m.area_budget
    if budget is None:
        return True
    po = m.P[m.T[old]]
    pn = _corners(m, new, moved)
    a_old = 0.5 * np.linalg.norm(np.cross(po[:, 1] - po[:, 0], po[:, 2] - po[:, 0]), axis=1)
    a_new = 0.5 * np.linalg.norm(np.cross(pn[:, 1] - pn[:, 0], pn[:, 2] - pn[:, 0]), axis=1)
    delta: dict = {}
    for g, a in zip(m.G[old].tolist(), a_old.tolist()):
        delta[g] = delta.get(g, 0.0) - a
    for g, a in zip(np.asarray(new_tags).tolist(), a_new.tolist()):
        delta[g] = delta.get(g, 0.0) + a
    spent = m.area_spent
    if any(abs(spent.get(g, 0.0) + d) > budget.get(g, 0.0) for g, d in delta.items()):
        return False
    for g, d in delta.items():
        spent[g] = spent.get(g, 0.0) + d
    return True


def _free_edges(m: _Mesh, t: int):
    """The edges (a, b) of ``t`` = (a, b, c) that are no tag border nor crease, longest first,
    with the triangles on them: (a, b, c, et)."""
    tri = m.T[t]
    p = m.P[tri]
    L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)   # edge k: corner k -> k+1
    for k in np.argsort(-L):
        a, b, c = int(tri[k]), int(tri[(k + 1) % 3]), int(tri[(k + 2) % 3])
        et = m.edge_tris(a, b)
        if not m.is_feature(a, b, et):
            yield a, b, c, et


def _across(m: _Mesh, t: int, et: list, a: int, b: int, c: int):
    """The triangle t2 across edge (a, b) of ``t`` = (a, b, c) and its third corner d, or
    None where the flipped edge (c, d) exists already."""
    t2 = et[0] if et[1] == t else et[1]
    d = [int(x) for x in m.T[t2] if x not in (a, b)][0]
    return None if d in m.neighbours(c) else (t2, d)


def _try_flip(m: _Mesh, t: int, max_turn: float, max_length: float) -> bool:
    return any(_flip(m, t, et, a, b, c, m.G[t], max_turn, max_length) for a, b, c, et in _free_edges(m, t))


def _flip(m: _Mesh, t: int, et: list, a: int, b: int, c: int, tag, max_turn: float, max_length: float) -> bool:
    """Edge (a, b) of ``t`` = (a, b, c), shared with the other triangle of ``et``, flipped to
    (c, d) when acceptable; both new triangles take ``tag``."""
    across = _across(m, t, et, a, b, c)
    if across is None:
        return False
    t2, d = across
    new = np.array([[c, a, d], [d, b, c]], np.int64)
    if not _acceptable(m, [t, t2], new, max_turn, max_length):
        return False
    m.replace([t, t2], new, np.array([tag, tag]))
    return True


#: a cap (a triangle with an angle of at least this many degrees) whose longest edge is a tag
#: border or a crease: no flip, collapse or move can mend it (its corners are ends of feature
#: curves; flipping a free edge inverts a triangle), so that edge is flipped and the feature runs
#: through the cap's apex instead, a hair off its old line (``_try_cap_flip``; measured: the 1 mm
#: staircased lv-wall at size 1.2 kept one such cap, quality 0.003, where the base band's border
#: met an endocardial ridge).  140° rather than 160°: the rebuilt RV crescent tips leave caps of
#: 148-154° whose three edges are all features (biv-rv-endo on 1.2 mm voxels at 1.0: 0.263 ->
#: 0.624; five rows of a 100-remesh scan higher, one lower, 0.302 -> 0.262, where a pass that
#: crossed itself was redone with points kept; the 25-row sweep unchanged)
CAP_ANGLE = 140.0
#: two points of two feature curves joined by an edge below this share of the triangle's longest
#: are twins: one merges into the other (a ridge MMG found beside a tag border, 0.05 mm off it
#: on the 1.2 mm staircased biv-wall at size 1.2, left two needles of quality 0.09; 0.01 before)
TWIN_RATIO = 0.1
#: the end of a feature curve collapses along its last edge when that edge is below this share of
#: the triangle's longest (the curve one short edge shorter); an end was fixed, and the needle it
#: made with a point beside it stayed
END_RATIO = 0.25
#: a corner (three or more feature curves meet) merges into the feature point at the other end
#: of one of its feature edges when that edge is below this share of the triangle's longest:
#: a triangle of three feature edges, one of them 0.09 mm, stayed a needle of quality 0.15
#: (biv-wall on 1.5 mm voxels at size 2: 0.173 -> 0.448; biv-rv-endo on 1 mm at 3: 0.294 -> 0.380)
CORNER_RATIO = 0.25


def _try_cap_flip(m: _Mesh, t: int, max_turn: float, max_length: float) -> bool:
    """A cap's longest edge (a, b), a feature, flipped to the apex c: the triangle across it
    becomes two with the apex, both with its tag, and (a, c), (c, b) carry the feature on."""
    tri = m.T[t]
    p = m.P[tri]
    L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)   # edge k: corner k -> k+1
    k = int(np.argmax(L))
    a, b, c = int(tri[k]), int(tri[(k + 1) % 3]), int(tri[(k + 2) % 3])
    u, v = m.P[a] - m.P[c], m.P[b] - m.P[c]
    cos = float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-300)
    if cos > np.cos(np.radians(CAP_ANGLE)):
        return False
    et = m.edge_tris(a, b)
    if len(et) != 2 or not m.is_feature(a, b, et):
        return False
    t2 = et[0] if et[1] == t else et[1]
    if not _flip(m, t, et, a, b, c, m.G[t2], max_turn, max_length):
        return False
    if m.key(a, b) in m.features:
        m.features.discard(m.key(a, b))
        m.features |= {m.key(a, c), m.key(c, b)}
        m.cls_cache.clear()
    return True


def _cls(m: _Mesh, v: int) -> int:
    """0 inside a tag (free), 1 on one feature curve (two feature edges), 2 fixed (also every
    point of a feature curve while the mesh's features are ``frozen``).
    A function of v's fan (its edges' triangles and tags) and the feature set only: kept
    until :meth:`_Mesh.replace` changes the fan or a cap flip the features."""
    c = m.cls_cache.get(v)
    if c is None:
        if m.fixed[v]:
            c = 2
        else:
            k = _feature_degree(m, v)
            c = 0 if k == 0 else (1 if k == 2 and not m.frozen else 2)
        m.cls_cache[v] = c
    return c


def _feature_degree(m: _Mesh, v: int) -> int:
    """How many feature edges (tag borders, creases, open boundary edges) meet at ``v``."""
    return sum(1 for u in m.neighbours(v) if m.is_feature(v, u))


def _movable_degree(m: _Mesh, v: int) -> int:
    """:func:`_feature_degree` of a point the short-edge rules may move, 0 for one they may not
    (fixed, or the features frozen): 1 ends a feature curve, 3 or more is a corner where curves
    meet (class-2 points of :func:`_cls` that may still go along a short edge)."""
    return 0 if (m.fixed[v] or m.frozen) else _feature_degree(m, v)


def _on_tag_border(m: _Mesh, v: int) -> bool:
    """Whether an edge at ``v`` has triangles of two tags."""
    for u in m.neighbours(v):
        et = m.edge_tris(v, u)
        if len(et) == 2 and m.G[et[0]] != m.G[et[1]]:
            return True
    return False


def _try_collapse(m: _Mesh, t: int, max_turn: float, max_length: float, only=None) -> bool:
    """Collapse an edge of triangle ``t`` (the shortest first that may go; ``only``: that
    edge (a, b) of it)."""
    tri = m.T[t]
    p = m.P[tri]
    L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)
    for k in np.argsort(L):
        a, b = int(tri[k]), int(tri[(k + 1) % 3])
        if only is not None and {a, b} != set(only):
            continue
        et = m.edge_tris(a, b)
        if len(et) != 2:
            continue
        ca, cb = _cls(m, a), _cls(m, b)
        feat = m.is_feature(a, b, et)
        # two points of feature curves a hair apart (MMG leaves such pairs where two ridges
        # run side by side, and the ends of two curves that stop side by side): the one merges
        # into the other, nothing moves (``TWIN_RATIO``); two ends so joined make one curve
        # ... and an end of a curve whose last edge is this short one: the curve loses that edge
        close = bool(L[k] < TWIN_RATIO * L.max()) and not feat
        short_end = feat and bool(L[k] < END_RATIO * L.max())
        short_corner = feat and bool(L[k] < CORNER_RATIO * L.max())
        da, db = (_movable_degree(m, a), _movable_degree(m, b)) if close or short_end or short_corner else (0, 0)
        ea, eb = (close or short_end) and da == 1, (close or short_end) and db == 1
        twin = close and (ca == 1 or ea) and (cb == 1 or eb)
        # ... and a corner joined to a feature point by a short feature edge: two corners (or a
        # corner and a curve) a hair apart merge, the short curve piece between them gone
        # (``CORNER_RATIO``)
        corner = short_corner and not (ea or eb)
        if corner:
            ea, eb = da >= 3, db >= 3
            short_end = corner = ea or eb
        order = ((a, b, ca, cb, eb), (b, a, cb, ca, ea))
        if (twin or corner) and _on_tag_border(m, b) and not _on_tag_border(m, a):
            order = order[::-1]     # of twins, the point on a tag border stays (the tags' areas)
        for keep, gone, ck, cg, end in order:
            # the vertex that goes: free, or on a feature curve sliding along this edge of it,
            # or a twin, or an end (or a corner) going along its last (its short) edge
            if (cg == 2 and not (end and (twin or short_end))) or (cg == 1 and not feat and not twin) \
                    or (cg == 0 and feat):
                continue
            opp = {int(x) for s in et for x in m.T[s]} - {a, b}
            extra = (m.neighbours(a) & m.neighbours(b)) - opp
            if extra:
                # the link condition fails; a free point of three triangles beside the edge
                # (a pocket, folded back on itself) goes with the collapse (``_collapse_pocket``)
                if _collapse_pocket(m, a, b, keep, gone, extra, max_turn, max_length):
                    return True
                continue
            pos = m.P[keep].copy()
            if cg == 0 and ck == 0:
                pos = 0.5 * (m.P[a] + m.P[b])
            fan = [s for s in m.tris_of(gone) if s not in et]
            if not fan:
                continue
            new = m.T[fan].copy()
            new[new == gone] = keep
            # triangles of the kept vertex move too when it moves (both free)
            moved = [s for s in m.tris_of(keep) if s not in et] if cg == 0 and ck == 0 else []
            old = list(et) + fan + moved
            new_all = np.vstack([new, m.T[moved]]) if moved else new
            if not _acceptable(m, old, new_all, max_turn, max_length, (keep, pos) if moved else None):
                continue
            if not _within_area_budget(m, old, new_all, m.G[fan + moved], (keep, pos) if moved else None):
                continue
            m.move(keep, pos)
            _carry_features(m, gone, keep)
            m.replace(old, new_all, m.G[fan + moved])
            return True
    return False


def _carry_features(m: _Mesh, gone: int, keep: int) -> None:
    """Before ``gone`` collapses into ``keep``: its crease edges (gone, u) become (keep, u)
    (without this the crease a point slid along was lost at its next edge: that edge could
    be flipped, and its ends were taken for fixed points)."""
    if not m.features:
        return
    for u in m.neighbours(gone):
        k = m.key(gone, u)
        if k in m.features:
            m.features.discard(k)
            if u != keep:
                m.features.add(m.key(keep, u))
                m.cls_cache.pop(u, None)
    m.cls_cache.pop(keep, None)


def _valence3_ring(m: _Mesh, w: int):
    """The triangle that replaces the three of a point ``w`` of valence 3 (their edges
    opposite w, chained, in the fan's orientation), or None."""
    fan = sorted(m.tris_of(w))
    if len(fan) != 3:
        return None
    nxt = {}
    for s in fan:
        tri = [int(x) for x in m.T[s]]
        i = tri.index(w)
        nxt[tri[(i + 1) % 3]] = tri[(i + 2) % 3]   # the edge opposite w, as the triangle runs it
    u = next(iter(nxt))
    ring = [u, nxt[u], nxt[nxt[u]]]
    if nxt.get(ring[2]) != u or len(set(ring)) != 3:
        return None
    return fan, ring


def _collapse_pocket(m: _Mesh, a: int, b: int, keep: int, gone: int, extra: set, max_turn: float,
                     max_length: float) -> bool:
    """Collapse (a, b) into ``keep`` where the link condition fails only because of a free
    point w of valence 3 opposite the edge (its neighbours a, b and the one extra common
    neighbour x of a and b: its three triangles a pocket folded back over the edge): w's
    triangles become one, (x, b, a), then the edge collapses; one operation, accepted as a
    whole (measured: the 1.2 mm staircased biv-wall at size 3 kept a 0.37 mm edge, quality
    0.299, where the 3.5 mm base band narrows at the septum)."""
    if len(extra) != 1:
        return False
    x = int(next(iter(extra)))
    opp = {int(v) for s in m.edge_tris(a, b) for v in m.T[s]} - {a, b}
    # w: opposite the edge, of valence 3, its third neighbour the extra common one
    cands = [w for w in opp if m.neighbours(w) == {a, b, x} and _cls(m, w) == 0]
    if len(cands) != 1:
        return False
    r = _valence3_ring(m, cands[0])
    if r is None:
        return False
    wfan, ring = r
    # the triangles after w is removed: its fan replaced by the ring triangle
    live = {s: [int(x) for x in m.T[s]] for s in (m.tris_of(gone) | m.tris_of(keep)) if s not in wfan}
    live[-1] = ring
    et = [s for s, tri in live.items() if a in tri and b in tri]
    if len(et) != 2:
        return False
    nb = lambda v: {x for tri in live.values() if v in tri for x in tri} - {v}   # noqa: E731
    opp = {x for s in et for x in live[s]} - {a, b}
    if nb(a) & nb(b) != opp:
        return False
    fan = [s for s, tri in live.items() if gone in tri and s not in et]
    if not fan:
        return False
    new = np.array([[keep if x == gone else x for x in live[s]] for s in fan], np.int64)
    old = sorted(set(wfan) | {s for s in m.tris_of(gone)})
    if not _acceptable(m, old, new, max_turn, max_length):
        return False
    if not _within_area_budget(m, old, new, m.G[fan]):
        return False
    _carry_features(m, gone, keep)
    m.replace(old, new, m.G[fan])     # (the ring triangle holds the edge: it is not in ``fan``)
    return True


_H = 0.5 * math.sqrt(3.0)


def _free_targets(m: _Mesh, v: int, rows: np.ndarray, moved=None) -> list:
    """Trial positions of a free point ``v`` in the tangent plane of its fan ``rows``
    (k, 3) (``moved``: other points at trial positions, as in :func:`_corners`): the
    mean of its neighbours; the mean of its ideal points, one per triangle (the apex
    that makes the triangle equilateral over its edge opposite v), plain and weighted
    by 1/q² (the worst triangles pull hardest); and the half-way points of these from v
    (the neighbours' mean alone misses the pairs of valence 5 and 8-9 MMG leaves: an
    obtuse triangle at the point of valence 5)."""
    pn = _corners(m, rows, moved)
    here = pn[rows == v][0]
    nrm = _normal(pn)
    n = nrm.sum(0)
    n /= max(np.linalg.norm(n), 1e-300)
    # the edge opposite v, in the triangle's order: v -> a -> b, so v lies left of a -> b
    i = np.argmax(rows == v, axis=1)
    k = np.arange(len(rows))
    pa, pb = pn[k, (i + 1) % 3], pn[k, (i + 2) % 3]
    e = pb - pa
    side = np.cross(n, e)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300)
    ideal = 0.5 * (pa + pb) + _H * np.linalg.norm(e, axis=1, keepdims=True) * side
    q = np.maximum(_quality(pn), 1e-3)
    w = 1.0 / (q * q)
    lap = pa.mean(0)       # each neighbour is an ``a`` of exactly one triangle of a closed fan
    out = [lap, ideal.mean(0), (w[:, None] * ideal).sum(0) / w.sum()]
    out += [0.5 * (here + x) for x in out]
    return [x - ((x - here) @ n) * n for x in out]


def _best_move(m: _Mesh, v: int, rows: np.ndarray, moved=None):
    """The trial position of free point ``v`` (:func:`_free_targets`) whose fan ``rows`` has
    the highest worst quality, and that quality."""
    trials = np.asarray(_free_targets(m, v, rows, moved))
    # every trial's fan at once (one quality call on 6k triangles: the same bits as six)
    fans = np.repeat(_corners(m, rows, moved)[None], len(trials), axis=0)
    at_v = np.asarray(rows) == v
    fans[:, at_v] = trials[:, None, :]
    worst = _quality(fans.reshape(-1, 3, 3)).reshape(len(trials), -1).min(1)
    k = int(np.argmax(worst))
    if np.isnan(worst[k]):          # (non-finite trials: stay put)
        return np.array((moved or {}).get(v, m.P[v]), np.float64), -1.0
    return trials[k], float(worst[k])


def _try_move(m: _Mesh, t: int, max_turn: float, max_length: float) -> bool:
    """Move a corner of ``t``: a free point to the best of its trial positions
    (:func:`_free_targets`), a point on a feature curve to the mean of its two neighbours
    along it."""
    for v in (int(x) for x in m.T[t]):
        c = _cls(m, v)
        if c == 2:
            continue
        fan = sorted(m.tris_of(v))
        if c == 0:
            target, _ = _best_move(m, v, m.T[fan])
        else:
            nb = [u for u in sorted(m.neighbours(v)) if m.is_feature(v, u)]
            target = m.P[nb].mean(0)
        if _acceptable(m, fan, m.T[fan], max_turn, max_length, (v, target)):
            m.move(v, target)
            return True
    return False


def _try_flip_relax(m: _Mesh, t: int, max_turn: float, max_length: float) -> bool:
    """Flip an edge of ``t`` and move the free points of the two triangles to their best
    trial positions, accepted as one operation (what neither does alone: the flip that
    evens out a valence-5 / valence-9 pair makes two poor triangles until the points
    move)."""
    for a, b, c, et in _free_edges(m, t):
        across = _across(m, t, et, a, b, c)
        if across is None:
            continue
        t2, d = across
        old = sorted(m.tris_of(a) | m.tris_of(b) | m.tris_of(c) | m.tris_of(d))
        keep = [s for s in old if s != t and s != t2]
        new = np.vstack([m.T[keep], np.array([[c, a, d], [d, b, c]], np.int64)])
        moved = {}
        for w in (c, d, a, b):
            if _cls(m, w) != 0:
                continue
            rows = new[(new == w).any(1)]
            before = float(_quality(_corners(m, rows, moved)).min())
            at, q = _best_move(m, w, rows, moved)
            if q > before:
                moved[w] = at
        if not _acceptable(m, old, new, max_turn, max_length, moved):
            continue
        m.replace([t, t2], new[-2:], np.array([m.G[t], m.G[t]]))
        for w, at in moved.items():
            m.move(w, at)
        return True
    return False


def _fan_dihedral_max(m: _Mesh, v: int, moved=None) -> float:
    """Largest angle (degrees) between the normals of neighbouring triangles around ``v``
    (``moved``: one point at a trial position, as in :func:`_corners`)."""
    fan = sorted(m.tris_of(v))
    n = _normal(_corners(m, m.T[fan], moved))
    worst = 0.0
    for i, t in enumerate(fan):     # a fan: a handful of triangles
        for j in range(i + 1, len(fan)):
            if len(set(m.T[t].tolist()) & set(m.T[fan[j]].tolist())) == 2:
                worst = max(worst, float(np.degrees(np.arccos(np.clip(n[i] @ n[j], -1.0, 1.0)))))
    return worst


def _relieve_fold(m: _Mesh, a: int, b: int, min_quality: float) -> bool:
    """Move the free point opposite a too-sharp edge (a, b) to the mean of its neighbours
    when that opens the fold without a triangle worse than ``min_quality`` or than before."""
    for t in m.edge_tris(a, b):
        c = [int(x) for x in m.T[t] if x not in (a, b)][0]
        if _cls(m, c) != 0:
            continue
        fan = sorted(m.tris_of(c))
        trial = (c, m.P[sorted(m.neighbours(c))].mean(0))
        q_old = _quality(m.P[m.T[fan]]).min()
        q_new = _quality(_corners(m, m.T[fan], trial)).min()
        if q_new < min(min_quality, q_old):
            continue
        before = max(_fan_dihedral_max(m, v) for v in (c, a, b))
        after = max(_fan_dihedral_max(m, v, trial) for v in (c, a, b))
        if after < before - 1.0:
            m.move(c, trial[1])
            return True
    return False


def relieve_folds(points: np.ndarray, triangles: np.ndarray, max_dihedral: float, *, fixed=None,
                  tags=None, min_quality: float = 0.3, rounds: int = 3) -> np.ndarray:
    """Points with the folds sharper than ``max_dihedral`` degrees (between the normals of
    two triangles sharing an edge) opened where a free point next to them can move
    (to the mean of its neighbours).  Tag borders are features (their points stay)."""
    from . import topology

    P = np.array(points, np.float64, copy=True)
    tris = np.asarray(triangles, np.int64)
    tags = np.zeros(len(tris), np.int32) if tags is None else np.asarray(tags)
    n = len(P)
    fixed = np.zeros(n, bool) if fixed is None else np.array(fixed, bool, copy=True)
    info = topology.edge_info(tris)
    fixed[info.edges[info.counts != 2].ravel()] = True
    m = _Mesh(P, tris, tags, fixed, [])
    order = np.argsort(info.halfedge_edge, kind="stable")
    start = np.r_[0, np.cumsum(info.counts)[:-1]]
    two = np.flatnonzero(info.counts == 2)
    t1, t2 = order[start[two]] // 3, order[start[two] + 1] // 3
    for _ in range(rounds):
        nrm = _normal(m.P[tris])
        ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", nrm[t1], nrm[t2]), -1.0, 1.0)))
        sharp = two[ang > max_dihedral]
        if not len(sharp):
            break
        moved = False
        for e in sharp:     # the few too-sharp edges
            a, b = (int(x) for x in info.edges[e])
            moved |= _relieve_fold(m, a, b, min_quality)
        if not moved:
            break
    return m.P


#: the pass mends the triangles below a first target before it raises them to the one asked
#: (:func:`improve_worst`): the worst triangles are mended while their neighbourhoods are as
#: MMG left them (one pass straight to 0.8 left the 1 mm staircased biv-wall at size 1.5 with
#: 0.591 where one to 0.7 left 0.657: the 0.7-0.8 triangles mended in its first sweep had
#: changed the fans the 0.657 fix needed)
STAGES = (0.7,)
#: what remeshing asks after its default target (``improve_worst(worst_first=)``): the 32
#: worst triangles below 0.9, for up to 4 more sweeps, until the worst one cannot be mended.
#: The worst triangle is what the remaining ones are judged by, and raising it costs a few
#: dozen operations, not one per triangle below the threshold (a whole pass to 0.85 doubled
#: the time of a 100k remesh).  Measured at size 1.5: CT blood pools LV 0.800 -> 0.822, LA
#: 0.800 -> 0.851 (vmtk 1.5.2: 0.798 / 0.835; +0.1 s), parametric lv-wall at 1.0 0.800 ->
#: 0.841; where a crease or a stuck pair holds the worst triangle (the 100k ellipsoid's 0.798,
#: the staircased biv-walls) nothing changes and it costs one failed attempt
WORST_FIRST = (0.9, 32)


def _stages(min_quality: float) -> list:
    return [q for q in STAGES if q < min_quality] + [min_quality]


def _sweep(m: _Mesh, min_quality: float, max_turn: float, max_length: float, sweeps: int,
           limit: int | None = None) -> None:
    """Up to ``sweeps`` passes over the triangles below ``min_quality``, worst first, each
    mended by the first operation that raises its neighbourhood's worst triangle
    (``limit``: the worst so many of them only, and none once no operation mends the
    worst triangle of the surface: what this stage is for cannot rise any more)."""
    for _ in range(sweeps):
        q = m.qualities()
        bad = np.flatnonzero(m.alive & (q < min_quality))
        # worst first, ties in triangle order (the live triangles' stable sort, cut after the bad ones)
        bad = bad[np.argsort(q[bad], kind="stable")][:limit or len(bad)]
        if not len(bad):
            break
        changed = False
        for i, t in enumerate(bad):       # the bad triangles only
            t = int(t)
            if not m.alive[t]:
                continue
            if m.quality_min([t]) >= min_quality:
                continue
            if any(op(m, t, max_turn, max_length) for op in (_try_flip, _try_collapse, _try_move, _try_cap_flip,
                                                      _try_flip_relax)):
                changed = True
            elif limit is not None and i == 0:
                return
        if not changed:
            break


def improve_worst(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, *, min_quality: float = 0.3,
                  fixed: np.ndarray | None = None, feature_edges: np.ndarray | None = None,
                  max_length: float = np.inf, max_turn: float = 45.0, sweeps: int = 4,
                  worst_first: tuple | None = None, return_kept: bool = False):
    """Flip, collapse and move around the triangles of quality below ``min_quality``.

    ``fixed``: a boolean per point (never moved nor removed; the points of open
    boundary rings are fixed too); tag borders, open boundary edges and ``feature_edges`` (k, 2) are never
    flipped, and a point on one of them only slides along it.  ``worst_first = (q, k)``:
    then up to ``sweeps`` more passes over the ``k`` worst triangles below ``q`` only (a
    bounded cost: at most ``sweeps·k`` mended triangles, the worst ones).  Returns
    (points, triangles, tags) with unused points removed; the order of the untouched
    triangles is kept.  ``return_kept``: also, per triangle, the index of the input triangle it
    is unchanged, else -1 (what a check after the pass needs to look at: the others).
    """
    _info, fixed, keys = _setup(points, triangles, fixed, feature_edges)
    m = _Mesh(points, triangles, np.asarray(tags), fixed, keys)
    for target in _stages(min_quality):
        _sweep(m, target, max_turn, max_length, sweeps)
    if worst_first is not None and worst_first[0] > min_quality:
        # tag borders and creases stay where they are: sliding their points mended triangles
        # at 0.8-0.9 by cutting chords across the borders (seg-lv-cavity at size 3: its mitral
        # cap -1.2 % -> -3.6 %; lv-wall on 1.5 mm voxels, its base band -1.6 -> -2.5 %)
        m.frozen = True
        m.cls_cache.clear()
        _sweep(m, worst_first[0], max_turn, max_length, sweeps, int(worst_first[1]))
    P, T, G, _used, kept = _compacted(m)
    return (P, T, G, kept) if return_kept else (P, T, G)


def _setup(points, triangles, fixed, feature_edges):
    """What :func:`improve_worst` and :func:`collapse_short` start from: the edge table, the
    fixed points (those given, and the points of open rings and non-manifold edges, which
    stay) and the feature edges as sorted keys."""
    from . import topology

    fixed = np.zeros(len(points), bool) if fixed is None else np.array(fixed, bool, copy=True)
    info = topology.edge_info(triangles)
    fixed[info.edges[info.counts != 2].ravel()] = True
    keys = []
    if feature_edges is not None and len(feature_edges):
        fe = np.sort(np.asarray(feature_edges, np.int64).reshape(-1, 2), 1)
        keys = list(map(tuple, fe.tolist()))
    return info, fixed, keys


def _compacted(m: _Mesh):
    """(points, triangles, tags, the used old point ids, kept) of ``m``'s live triangles, the
    unused points removed (the untouched triangles in their order); ``kept``: per triangle, the
    index of the input triangle it is, unchanged (the same corners, none moved), else -1."""
    idx = np.flatnonzero(m.alive)
    T = m.T[idx]
    G = m.G[idx]
    kept = np.where((idx < m.nt0) & ~m.moved[T].any(1), idx, -1)
    used, inv = np.unique(T, return_inverse=True)
    return m.P[used], inv.reshape(-1, 3), G, used, kept


#: :func:`collapse_short`: a collapse may lower its neighbourhood's worst triangle down to this
SHORT_FLOOR = 0.7
#: :func:`collapse_short`: the net area change of each tag its collapses may make (fraction)
SHORT_AREA_BUDGET = 0.002


def collapse_short(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, min_length, *,
                   floor: float = SHORT_FLOOR, fixed: np.ndarray | None = None,
                   feature_edges: np.ndarray | None = None, max_length: float = np.inf,
                   max_turn: float = 45.0, sweeps: int = 2, area_budget: float | None = SHORT_AREA_BUDGET,
                   return_kept: bool = False):
    """Collapse the edges shorter than ``min_length`` (a length, or one per point: an edge's is
    the smaller of its two), shortest first, each where the triangles after it stay at or above
    ``floor`` in quality (or above the worst they replace), no triangle turns by more than
    ``max_turn`` degrees and no edge grows beyond ``max_length``; the rules of
    :func:`improve_worst` for what may move (fixed points, open rings, tag borders and
    ``feature_edges`` slid along only).  For the short edges MMG leaves where ridges given to it
    zig-zag (its corners, kept): the quality pass mends bad triangles, and these are not bad.
    ``area_budget``: the net area change all the collapses may make on each tag, as a fraction
    of its area (a collapse on a tag border cuts a chord across the border).
    Returns (points, triangles, tags, feature edges as the collapses carried them) with unused
    points removed, and with ``return_kept`` the input triangle each is unchanged, else -1
    (as :func:`improve_worst`)."""
    from . import topology

    info, fixed, keys = _setup(points, triangles, fixed, feature_edges)
    lim_p = np.asarray(min_length, np.float64)

    def short_edges(P, info):
        """The interior edges shorter than their limit, shortest first: (edges, limits)."""
        e = info.edges[info.counts == 2]
        L = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)
        lim = np.minimum(lim_p[e[:, 0]], lim_p[e[:, 1]]) if lim_p.ndim else np.full(len(e), float(lim_p))
        short = np.flatnonzero(L < lim)
        short = short[np.argsort(L[short], kind="stable")]
        return e[short], lim[short]

    edges, lims = short_edges(np.asarray(points, np.float64), info)
    fe = (np.zeros((0, 2), np.int64) if feature_edges is None
          else np.asarray(feature_edges, np.int64).reshape(-1, 2))
    if not len(edges):
        return (points, triangles, tags, fe) + ((np.arange(len(triangles)),) if return_kept else ())
    m = _Mesh(points, triangles, np.asarray(tags), fixed, keys)
    m.floor = float(floor)
    if area_budget is not None:
        tag_area = topology.tag_areas(points, triangles, np.asarray(tags))
        m.area_budget = {g: float(area_budget) * a for g, a in tag_area.items()}
    for _ in range(sweeps):
        changed = False
        for (a, b), lim in zip(edges.tolist(), lims.tolist()):
            et = m.edge_tris(a, b)
            if len(et) != 2:
                continue                                 # gone with an earlier collapse
            d = m.P[a] - m.P[b]
            if math.sqrt(float(d @ d)) >= lim:
                continue                                 # no longer short (a point moved)
            if _try_collapse(m, et[0], max_turn, max_length, only=(a, b)):
                changed = True
        if not changed:
            break
        edges, lims = short_edges(m.P, topology.edge_info(m.T[m.alive]))   # on the mesh as it is now
    P, T, G, used, kept = _compacted(m)
    # the feature edges as the collapses carried them, in the new numbering
    new_id = np.full(len(m.P), -1, np.int64)
    new_id[used] = np.arange(len(used))
    fk = np.array(sorted(m.features), np.int64).reshape(-1, 2)
    fk = new_id[fk] if len(fk) else fk
    fk = fk[(fk >= 0).all(1) & (fk[:, 0] != fk[:, 1])] if len(fk) else fk
    return (P, T, G, fk, kept) if return_kept else (P, T, G, fk)


__all__ = ["improve_worst", "relieve_folds", "collapse_short"]
