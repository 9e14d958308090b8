"""Surface thickening (Fedele & Quarteroni, Section 2.1.4, eqs. 2–3):
``w = ½ α (σ − τ) n`` along outward normals, optionally iterated with the thickness
recomputed after each pass so that the target is met."""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np
from ..errors import InputError
from ..kernels.intersect import pair_keys
from ..kernels.topology import nonzero_rows, unique_sorted, vertex_normals


# --------------------------------------------------------------------------- thickening

def outward_check(points: np.ndarray, triangles: np.ndarray, *, topology_known: bool = False) -> list[str]:
    """Problems that make 'outward normal' undefined or wrong (empty list when fine).

    The surface must be manifold, closed and consistently oriented, with normals
    pointing out of the enclosed material: the validation's ``outward`` rule
    (positive signed volume per closed component, negative when nested inside an
    odd number of others: a cavity, a shell's inner wall).  ``topology_known``:
    the caller has already checked manifold / closed / oriented (same triangles).
    """
    from ..mesh import Surface
    from ..validate import failures

    reqs = ["outward"] if topology_known else ["manifold", "closed", "oriented", "outward"]
    return failures(Surface(points, triangles), reqs)


def thickening_displacement(points: np.ndarray, triangles: np.ndarray, tau: np.ndarray,
                            sigma: float, alpha: float = 1.0, *, invert: bool = False,
                            movable: np.ndarray | None = None,
                            normals: np.ndarray | None = None,
                            normal_triangles: np.ndarray | None = None) -> np.ndarray:
    """Eqs. (2)–(3): ``w = ½ α (σ − τ) n`` where τ < σ (τ > σ with ``invert``), 0 elsewhere.

    ``n`` is the angle-weighted vertex normal: at a crease (an RV horn, a base
    edge) it bisects the sides, where an area-weighted normal leans towards the
    larger triangles; measured on the biventricular sample it lets the iteration
    reach σ without thinning any point.  ``normal_triangles`` (a mask of the wall
    triangles): a moving point on a wall that also touches other triangles (the rim
    of a cut wall: its valve band) takes the normal of its wall triangles only.
    """
    tau = np.asarray(tau, np.float64)
    sel = (tau > sigma) if invert else (tau < sigma)
    if movable is not None:
        sel &= np.asarray(movable, bool)
    # the normals of the points that move only (from their triangles: the same bits)
    nrm = vertex_normals(points, triangles, "angle", at=sel) if normals is None else normals
    if normals is None and normal_triangles is not None:
        # a point on a wall moves along the wall's normal: at a rim the cut face's triangles
        # would tilt it towards the face, and the face (stretched by the warp) folds
        T = np.asarray(triangles)
        wt = np.asarray(normal_triangles, bool)
        rim = np.zeros(len(points), bool)
        rim[T[wt].ravel()] = True
        other = np.zeros(len(points), bool)
        other[T[~wt].ravel()] = True
        rim &= other & sel                      # moving wall points that touch another tag
        if rim.any():
            nrm = nrm.copy()
            nrm[rim] = vertex_normals(points, T[wt], "angle", at=rim)[rim]
    w = np.zeros_like(points)
    w[sel] = 0.5 * alpha * (sigma - tau[sel])[:, None] * nrm[sel]
    return w


@dataclass
class ThickeningResult:
    points: np.ndarray
    passes: int
    history: list        # min τ over the thin (or thick) region after each pass, when measured
    moved: np.ndarray    # (n,) bool
    smoothed: int = 0    # points whose warp was smoothed (or shortened) so the wall does not cross itself
    #: the surface (points, triangles) the crossing guard last tested, kept alive while the
    #: result is: its facts (self-intersections, coincident points, degenerate triangles)
    #: are found again by :class:`cardiomesh_cli.validate.SurfaceFacts` for an output with
    #: the same points, so the check before saving does not test them a second time
    checked: object = None


#: with the wall tags given (``internal``/``external``), the moving points where a wall meets
#: another tag (the rim of a cut wall, its valve band) go along the wall's own normal, not one
#: tilted towards the other tag's triangles: on the staircased lv-muscle pipeline's boolean
#: wall the tilted rim normals folded the band, the crossing guard smoothed the warp there and
#: the iteration stalled at 2.79-3.17 of 3.5 mm on some remeshes of it (3.47-3.48 in 2 passes
#: with the wall's normals, every one measured)
WALL_NORMALS = True
#: rounds of the crossing guard per pass (each smooths on a region one ring wider)
UNFOLD_ROUNDS = 12


def changed_groups(before, after, moving: np.ndarray) -> np.ndarray:
    """(m,) groups for the self-intersection test of a surface whose points ``moving``
    moved (``before``/``after``: the :class:`~cardiomesh_cli.validate.SurfaceFacts` of
    the surface before and after, same triangles): 3 for the triangles a crossing can
    be new on, 1 for the rest.

    A pair of triangles whose points did not move has the same coordinates before and
    after; its test differs only if what the test reads besides them differs: which
    triangles count as degenerate (the tolerance is relative to the bounding box, which
    the move can change) and which vertices count as the same (coincident-point groups:
    relative too, and a moved point can join two groups).  So the changed triangles
    are those touching a moved point, those whose degeneracy changed, and those touching
    a point in a coincident group before or after (none, on a valid surface): every
    crossing the move can have created has a triangle in group 3."""
    from ..validate import _no_merge

    T = np.asarray(after.s.triangles)
    mv = np.asarray(moving, bool)
    dirty = mv[T[:, 0]] | mv[T[:, 1]] | mv[T[:, 2]]
    T0 = np.asarray(before.s.triangles)
    same = T0.__array_interface__ == T.__array_interface__ or np.array_equal(T0, T)   # the same memory, or values
    if same:
        after.areas_from(before, dirty)   # the unmoved triangles' areas are the input's
    d0, d1 = before.degenerate, after.degenerate
    if not np.array_equal(d0, d1):
        dirty[np.setxor1d(unique_sorted(d0), unique_sorted(d1), assume_unique=True)] = True
    for lab in (before.vertex_groups, after.vertex_groups):
        if not _no_merge(lab):
            multi = np.bincount(lab, minlength=len(lab))[lab] > 1
            dirty |= multi[T].any(1)
    return np.where(dirty, 3, 1).astype(np.uint8)


def unfold_displacement(points: np.ndarray, triangles: np.ndarray, w: np.ndarray, free: np.ndarray,
                        baseline: np.ndarray | None = None, before=None) -> tuple[np.ndarray, np.ndarray, bool, object]:
    """Smooth the warp ``w`` where it makes the wall cross itself; returns (w, changed mask,
    resolved, the surface ``points + w`` last tested: its facts are cached).

    On a staircased or remeshed wall the vertex normals (and the thickness τ) are
    noisy from point to point; where a narrow strip moves far compared with its
    edges (the thin rim band at a wedge-shaped base), two neighbours moving along
    normals a few degrees apart overturn the small triangles between them and the
    moved wall crosses itself.  Here the crossing triangles are found on ``P + w``
    (pairs not in ``baseline``, the crossings ``points`` already have: computed
    when needed unless given), and ``w`` is replaced by its
    neighbourhood average (umbrella Laplacian of the vector field) on their points,
    the region growing by a ring each round while crossings remain (at most
    :data:`UNFOLD_ROUNDS`); each point keeps the length of its warp, only the
    directions are smoothed, so the points still move by the paper's amount.  Only
    ``free`` points change (the others, not moved or excluded, keep w = 0 and act
    as fixed data), so the untouched region stays untouched; where nothing crosses,
    ``w`` is returned unchanged (bit for bit).  ``resolved`` is False when the
    crossings remain after the last round (a fold that smoothing the directions
    cannot undo).

    The test is proportional to the warp: only the pairs with a triangle the warp
    moves (:func:`changed_groups`) are tested, on ``P + w`` and for the baseline on
    ``P`` (every other pair is the same on both); the tested surface's facts are
    limited to those pairs (``SurfaceFacts.limit_self_intersections``), so the output
    check finds every crossing the warp makes, and none the input had elsewhere.
    ``before``: the :class:`~cardiomesh_cli.validate.SurfaceFacts` of ``points`` when the
    caller has them.
    """
    from ..kernels.point_fields import point_adjacency
    from ..mesh import Surface
    from ..validate import SurfaceFacts, self_intersections

    n_t = len(triangles)
    base = None if baseline is None else pair_keys(baseline, n_t)
    w = np.asarray(w, np.float64).copy()
    free = np.asarray(free, bool)
    # the points the warp can move in any round (w changes on free points only)
    moving = nonzero_rows(w) | free
    if before is None:
        before = SurfaceFacts.of(Surface(points, triangles))   # the input's, found by digest
    base_groups = None
    changed = np.zeros(len(points), bool)
    A = inv_deg = None
    length = None   # the warp's lengths, kept by the smoothing (found at its first round)
    region = np.zeros(len(points), bool)
    for r in range(UNFOLD_ROUNDS + 1):
        # through the facts cache, as the output check computes them: a pass that comes
        # out clean is the output's points, and the check before saving finds the answer
        tested = Surface(points + w, triangles)
        after = SurfaceFacts.of(tested)
        groups = changed_groups(before, after, moving)
        pairs = after.limit_self_intersections(groups).self_intersections
        if len(pairs):
            if baseline is None and (base is None or not np.array_equal(groups, base_groups)):
                # the input's crossings among the same pairs (the others are the same on both)
                base = pair_keys(self_intersections(points, triangles, before.vertex_groups, before.degenerate,
                                                     groups), n_t)
                base_groups = groups
            keys = pair_keys(pairs, n_t)
            pairs = np.asarray(pairs).reshape(-1, 2)[~np.isin(keys, base)]
        if len(pairs) == 0:
            return w, changed, True, tested
        if r == UNFOLD_ROUNDS:
            break
        if A is None:
            length = np.linalg.norm(w, axis=1)
            A = point_adjacency(len(points), triangles)
            deg = np.asarray(A.sum(1)).ravel()
            inv_deg = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)[:, None]
        core = np.zeros(len(points), bool)
        core[np.asarray(triangles)[pairs.ravel()].ravel()] = True
        if region.any():
            region |= (A @ region.astype(np.float64)) > 0
        region |= core
        region &= free
        if not (core & free).any():
            break  # the crossing is between points that may not move: nothing to smooth
        for _ in range(4):
            avg = (A @ w) * inv_deg
            w[region] = 0.5 * w[region] + 0.5 * avg[region]
        ln = np.linalg.norm(w[region], axis=1)
        w[region] *= np.divide(length[region], ln, out=np.zeros_like(ln), where=ln > 0)[:, None]
        changed |= region
    return w, changed, False, tested


def check_parameters(sigma: float, alpha: float = 1.0, iterations: int = 1) -> None:
    """The parameters' domain (InputError naming the parameter)."""
    if not np.isfinite(sigma) or sigma <= 0:
        raise InputError(f"sigma {sigma}: the thickness threshold must be a positive length", param="sigma")
    if not np.isfinite(alpha) or alpha <= 0:
        raise InputError(f"alpha {alpha}: the factor must be positive", param="alpha")
    if iterations < 1:
        raise InputError(f"iterations {iterations} must be >= 1", param="iterations")


def thicken_points(points: np.ndarray, triangles: np.ndarray, tau: np.ndarray, sigma: float,
                   alpha: float = 1.0, *, invert: bool = False, movable: np.ndarray | None = None,
                   iterations: int = 1, recompute=None, tolerance: float = 0.01,
                   unfold: bool = True, input_facts=None,
                   normal_triangles: np.ndarray | None = None) -> ThickeningResult:
    """Section 2.1.4 with optional iteration.

    One pass is the paper's algorithm.  With ``iterations > 1`` and a ``recompute``
    callback (points -> τ), the thickness is measured again after each pass and the
    warp re-applied to the points still below σ (above σ with ``invert``), until
    they are all within ``tolerance``·σ of it: the normal displacement of the paper
    does not reach σ in one pass where the wall's two sides are not parallel.

    ``unfold``: before each pass is applied, the warp's directions are smoothed
    where it would make the wall cross itself (:func:`unfold_displacement`; the
    paper's warp unchanged where nothing crosses); the iteration then recovers the
    thickness the smoothing gave up.  A later pass whose crossings smoothing cannot
    undo is not applied (the iteration stops at the last pass that does not cross).
    ``input_facts``: the :class:`~cardiomesh_cli.validate.SurfaceFacts` of the input
    surface when the caller has them (the first pass's guard reuses them).
    ``normal_triangles``: see :func:`thickening_displacement`.
    """
    check_parameters(sigma, alpha, iterations)
    if iterations > 1 and recompute is None:
        raise InputError("iterating needs the thickness recomputed after each pass",
                         hint="give a recompute callback")
    P = np.asarray(points, np.float64).copy()
    tau = np.asarray(tau, np.float64)
    moved = np.zeros(len(P), bool)
    smoothed = np.zeros(len(P), bool)
    history = []
    passes = 0
    best = None  # (worst gap, points, passes, moved) of the best pass so far
    checked = None
    gain = np.ones(len(P))  # per-point step multiplier learnt from the previous pass
    for k in range(int(iterations)):
        w = thickening_displacement(P, triangles, tau, sigma, alpha, invert=invert, movable=movable,
                                    normal_triangles=normal_triangles)
        w *= gain[:, None]
        active = nonzero_rows(w)
        if not active.any():
            break
        if unfold:
            w_s, ch, resolved, tested = unfold_displacement(P, triangles, w, active,
                                                            before=input_facts if k == 0 else None)
            if not resolved and passes:
                break  # a fold smoothing cannot undo: keep the last pass, which does not cross
            if resolved:  # (a first pass that cannot be undone stays the paper's warp: refused downstream)
                w = w_s
                smoothed |= ch
                checked = tested
        # the guard's tested surface is P + w when it resolved (the same operation): its points
        P = checked.points if (unfold and resolved and checked is tested) else P + w
        moved = moved | active
        passes += 1
        if recompute is not None:
            old_tau = tau
            tau = np.asarray(recompute(P), np.float64)
            # a pass should change τ by α(σ − τ) (both sides move ½ of it); where it
            # changed less (a crease, sides not parallel) the next step is longer
            expect = alpha * (sigma - old_tau) * gain
            ok = active & (np.abs(expect) > 1e-3 * sigma)
            ratio = np.divide(tau - old_tau, expect, out=np.ones(len(P)), where=ok)
            gain[ok] = np.clip(gain[ok] / np.clip(ratio[ok], 0.25, 2.0), 0.5, 4.0)
            history.append(float(tau[moved].max() if invert else tau[moved].min()))
            short = (tau[moved] - sigma) if invert else (sigma - tau[moved])
            gap = float(short.max())
            deficit = float(np.maximum(short - tolerance * sigma, 0.0).sum())
            if best is not None and deficit >= best[0]:
                # no progress (a crease or a narrow cavity limits the normal warp):
                # keep the best pass rather than folding the surface further
                P, passes, moved = best[1], best[2], best[3]
                history[-1] = best[4]
                break
            best = (deficit, P, passes, moved, history[-1])
            if gap <= tolerance * sigma:
                break
    return ThickeningResult(P, passes, history, moved, int((smoothed & moved).sum()), checked)


def thicken_surface(surface, array: str = "thickness", sigma: float = 1.0, alpha: float = 1.0,
                    exclude_tags=(), invert: bool = False, iterations: int = 1,
                    internal=(), external=(), internal2=(), tolerance: float = 0.01, unfold: bool = True):
    """Warp ``surface`` by w = ½ α (σ − τ) n (eqs. 2–3); returns (surface, ThickeningResult).

    With wall tags (``internal``/``external``[/``internal2``]) the thickness is
    recomputed after the warp (and after each of ``iterations`` passes) and
    written back to ``array``; without them the array is updated to the value the
    paper's warp aims at, τ + α(σ − τ) on the moved points.  ``unfold``: smooth
    the warp where it would make the wall cross itself (see :func:`thicken_points`).
    """
    from ..errors import MeshError
    from .surface_thickness import thickness_field
    from ..kernels.point_fields import tag_points
    from ..validate import require_point_array, require_tags_exist

    from ..validate import SurfaceFacts, surface_failures

    # on the input surface itself (alive through the command): its edge table and
    # components are found again, by their digest, by the check of the output, which has
    # the same triangles
    in_facts = SurfaceFacts.of(surface)
    probs = surface_failures(surface, ["manifold", "closed", "oriented", "outward"], in_facts)
    if probs:
        raise MeshError(f"{probs[0]}: thickening moves points along the outward normals, which need a closed, "
                        "consistently and outward oriented surface", hint="run 'cardiomesh repair' first")
    check_parameters(sigma, alpha, iterations)
    tau = require_point_array(surface, array, None)
    if (tau < 0).any():
        raise InputError(f"point array {array!r} has negative values: not a thickness")
    exclude_tags = list(exclude_tags)
    if exclude_tags:
        if not surface.has_tags:
            raise InputError("exclude_tags given but the surface has no tags", param="exclude_tags")
        require_tags_exist(surface, exclude_tags, None, "excluded tag")
    # a point touching an excluded triangle stays put, so the excluded region is untouched
    movable = ~tag_points(surface.n_points, surface.triangles, surface.tags, exclude_tags)
    recompute = None
    walls = bool(internal) and bool(external)
    if (internal or external or internal2) and not walls:
        raise InputError("give both `internal` and `external` to recompute the thickness", param=("internal", "external"))
    if walls:
        for what, ts in (("internal tag", internal), ("external tag", external), ("internal2 tag", internal2)):
            require_tags_exist(surface, list(ts), None, what)

        def recompute(P):
            return thickness_field(P, surface.triangles, surface.tags, list(internal), list(external),
                                     list(internal2), "project").thickness
    elif iterations > 1:
        raise InputError(f"iterations {iterations} needs the thickness recomputed after each pass",
                         hint="give the wall tags with `internal`/`external` (as for 'cardiomesh thickness')",
                         param=("iterations", "internal", "external"))
    res = thicken_points(surface.points, surface.triangles, tau, sigma, alpha, invert=invert,
                         movable=movable, iterations=iterations, recompute=recompute, tolerance=tolerance,
                         unfold=unfold, input_facts=in_facts,
                         normal_triangles=(np.isin(surface.tags, list(internal) + list(external) + list(internal2))
                                           if walls and WALL_NORMALS else None))
    out = surface.copy()
    out.points = res.points
    if unfold and res.passes:
        # the output check tests the pairs with a triangle the warp moved, against the
        # input (the rest are the input's); after a single pass these are the guard's
        # last test, whose answer the facts cache holds for the same points and groups
        tested = res.checked
        if (res.passes == 1 and tested is not None and getattr(tested, "_si_limit", None) is not None
                and (tested.points is out.points or np.array_equal(tested.points, out.points))
                and np.array_equal(tested.triangles, out.triangles)):
            # one pass: the guard's last test was of these points against the input, moved
            # points res.moved: the output has its limit (and finds its cached answer)
            object.__setattr__(out, "_si_limit", tested._si_limit)
        else:
            facts = SurfaceFacts.of(out)
            facts.limit_self_intersections(changed_groups(in_facts, facts, res.moved))
    if walls:
        out.point_data[array] = recompute(res.points) if res.passes else tau
    else:
        sel = (tau > sigma) if invert else (tau < sigma)
        sel &= movable
        out.point_data[array] = np.where(sel, tau + alpha * (sigma - tau), tau)
    return out, res
