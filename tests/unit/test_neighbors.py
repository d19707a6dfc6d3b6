"""The uniform-grid neighbour search against the all-pairs reference, the counting sort,
particle reordering, and that reordering does not change the physics.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import sphfluid
from sphfluid.neighbors import NeighborGrid, brute_force_neighbors
from sphfluid.state import State

# --- random clouds with the awkward cases built in -------------------------------------------


@st.composite
def clouds(draw, max_n=40):
    """(lower, upper, h, x): a domain (multiple of h or not) and points in it.

    Coordinates are a mix of uniform values, exact cell borders lower + k h, the lower
    and upper walls, and duplicates of other points.
    """
    dim = draw(st.sampled_from((2, 3)))
    h = draw(st.one_of(st.sampled_from((0.1, 0.0457, 1.0 / 3.0, 0.02)), st.floats(0.01, 1.0)))
    lower = np.array([draw(st.one_of(st.just(0.0), st.floats(-1.0, 1.0))) for _ in range(dim)])
    if draw(st.booleans()):
        cells = np.array([draw(st.integers(1, 6)) for _ in range(dim)], dtype=float)  # a multiple of h
    else:
        cells = np.array([draw(st.floats(0.3, 6.0)) for _ in range(dim)])  # not a multiple of h
    upper = lower + cells * h
    n = draw(st.integers(0, max_n))
    pts = np.empty((n, dim))
    for i in range(n):
        for d in range(dim):
            kind = draw(st.sampled_from(("uniform", "uniform", "border", "lower", "upper")))
            if kind == "uniform":
                c = draw(st.floats(lower[d], upper[d]))
            elif kind == "border":
                c = lower[d] + draw(st.integers(0, int(np.ceil(cells[d])))) * h
            elif kind == "lower":
                c = lower[d]
            else:
                c = upper[d]
            pts[i, d] = min(max(c, lower[d]), upper[d])  # the boundary keeps particles in the domain
    if n >= 2 and draw(st.booleans()):  # coincident particles
        k = draw(st.integers(1, n - 1))
        pts[:k] = pts[n - k:] if draw(st.booleans()) else pts[0]
    return lower, upper, h, pts


def grid_sets(lower, upper, h, x, width=0):
    g = NeighborGrid(lower, upper, h, width=width)
    g.update(np.ascontiguousarray(x))
    return g, g.as_sets()


def assert_same_neighbours(got, want, x, h):
    """Exactly the same sets: both searches use the same r^2 < h^2 test, without fastmath."""
    assert len(got) == len(want) == x.shape[0]
    for i, (a, b) in enumerate(zip(got, want)):
        for j in a ^ b:
            r = np.linalg.norm(x[i] - x[j])
            raise AssertionError(f"particle {i}: neighbour {j} at r = {r!r} (h = {h!r}) in only one search")


@given(clouds())
def test_grid_equals_all_pairs(cloud):
    lower, upper, h, x = cloud
    g, got = grid_sets(lower, upper, h, x)
    assert_same_neighbours(got, brute_force_neighbors(x, h), x, h)
    # never its own neighbour, and symmetric (Newton's third law in the force pass needs it)
    for i, s in enumerate(got):
        assert i not in s
        for j in s:
            assert i in got[j]


@given(clouds(max_n=25))
def test_counting_sort_order_is_a_permutation_grouped_by_cell(cloud):
    lower, upper, h, x = cloud
    g = NeighborGrid(lower, upper, h)
    g.sort(np.ascontiguousarray(x))
    n = x.shape[0]
    order = np.asarray(g.order)
    np.testing.assert_array_equal(np.sort(order), np.arange(n))  # a permutation
    cid = g.cell_id[order]
    assert np.all(np.diff(cid) >= 0)  # grouped (sorted) by cell
    for c in np.unique(cid):  # cell_start brackets exactly the particles of each cell
        members = order[g.cell_start[c]: g.cell_start[c + 1]]
        assert set(members.tolist()) == set(np.flatnonzero(g.cell_id == c).tolist())
    # the cell really contains the particle: decode the x-fastest index (ghost layer: +1)
    k = np.empty((n, g.dim), dtype=np.int64)
    rest = g.cell_id.copy()
    for d in range(g.dim - 1, -1, -1):
        k[:, d] = rest // g.strides[d]
        rest = rest % g.strides[d]
    k -= 1
    assert np.all(k >= 0) and np.all(k < g.dims_inner)  # an interior cell, never a ghost
    # cells may be a hair wider than h (against round-off), never narrower: the 3^dim block
    # around a cell must cover every point within h
    cell = getattr(g, "cell", g.h)
    assert h <= cell <= h * (1 + 1e-3)
    slack = 1e-9 * h  # round-off of (x - lower) / cell at a border may pick either side
    assert np.all(x >= lower + k * cell - slack)
    assert np.all((x <= lower + (k + 1) * cell + slack) | (k == g.dims_inner - 1))  # upper wall: last cell


def test_pairs_at_distance_h_across_cells():
    """Regression: cells exactly h wide let round-off put such a pair two cells apart."""
    # lower = -0.37, h = 0.1: x_i = lower + 2 h rounds to -0.17, and x_j = -0.07000000000000002 is
    # 0.09999999999999998 < h away from it (in floating point), so brute force pairs them
    h, lower = 0.1, np.array([-0.37, -0.37])
    x = np.array([[-0.17, -0.2], [-0.07000000000000002, -0.2]])
    assert np.sum((x[0] - x[1]) ** 2) < h * h
    _, got = grid_sets(lower, lower + 6 * h, h, x)
    assert got == brute_force_neighbors(x, h) == [{1}, {0}]


@given(h=st.one_of(st.sampled_from((0.1, 0.03, 0.07, 1.0 / 3.0, 0.0457)), st.floats(0.01, 1.0)),
       lower=st.one_of(st.sampled_from((0.0, -0.37, 0.1)), st.floats(-1.0, 1.0)),
       cells=st.integers(2, 40), k=st.integers(0, 39), nudge=st.sampled_from((-1, 0, 1)), ulps=st.integers(0, 4))
def test_pairs_straddling_a_border_at_just_under_h(h, lower, cells, k, nudge, ulps):
    """The adversarial case for round-off: x_i on (or an ulp off) a border lower + k h and
    x_j = x_i + h pulled back by a few ulp, so that |x_i - x_j| may be < h in floating point."""
    k = min(k, cells - 1)
    xi = lower + k * h
    if nudge:
        xi = np.nextafter(xi, xi + nudge)
    xj = xi + h
    for _ in range(ulps):
        xj = np.nextafter(xj, -np.inf)
    upper = lower + cells * h
    assume(lower <= xi and xj <= upper)
    x = np.array([[xi, lower + 0.5 * h], [xj, lower + 0.5 * h]])
    _, got = grid_sets([lower, lower], [upper, upper], h, x)
    assert got == brute_force_neighbors(x, h)


@settings(max_examples=300, deadline=None)
@given(h=st.one_of(st.sampled_from((0.1, 0.07, 1.0 / 3.0)), st.floats(0.01, 1.0)),
       frac=st.tuples(*[st.sampled_from((0.0, 1e-12, 0.3, 0.5, 0.999999, 1.0))] * 3),
       direction=st.tuples(*[st.floats(-1.0, 1.0)] * 3), ulps=st.integers(0, 3),
       outside=st.sampled_from((0.0, -1e-9, 1e-9)))
def test_3d_pairs_just_under_h_across_edges_and_corners(h, frac, direction, ulps, outside):
    """The 3D search skips rows and end cells farther than h from the particle (_build_lists):
    a pair just under h apart in any direction, from any offset in a cell (on its faces, edges
    and corners included), possibly a hair outside the domain, must still be found."""
    u = np.array(direction)
    assume(np.linalg.norm(u) >= 1e-3)
    u /= np.linalg.norm(u)
    lower = np.zeros(3)
    upper = lower + 5 * h
    xi = lower + (2 + np.array(frac)) * h
    xj = xi + h * u
    for _ in range(ulps):  # pull x_j back towards x_i by a few ulp per axis
        xj = np.nextafter(xj, xi)
    x = np.array([xi, xj, lower + outside, upper - outside])
    _, got = grid_sets(lower, upper, h, x)
    assert_same_neighbours(got, brute_force_neighbors(x, h), x, h)


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("n", (0, 1, 2))
def test_tiny_clouds(dim, n):
    x = np.full((n, dim), 0.25) + np.arange(n)[:, None] * 0.01
    _, got = grid_sets(np.zeros(dim), np.ones(dim), 0.1, x)
    assert got == [set() if n == 1 else {1 - i} for i in range(n)]  # all within h of each other


@pytest.mark.parametrize("dim", (2, 3))
def test_dense_cloud_overflows_and_the_table_grows(dim, rng):
    h = 0.1
    n = 300 if dim == 2 else 400
    x = 0.5 + rng.uniform(-0.02, 0.02, size=(n, dim))  # every pair within h: n - 1 neighbours each
    g = NeighborGrid(np.zeros(dim), np.ones(dim), h)
    initial = g.width
    assert initial < n - 1  # the test only means something if it overflows
    g.update(x)
    assert g.width >= n - 1
    assert np.all(g.nbr_count == n - 1)
    assert g.as_sets() == [set(range(n)) - {i} for i in range(n)]
    # and an explicitly tiny initial table grows the same way
    _, got = grid_sets(np.zeros(dim), np.ones(dim), h, x, width=2)
    assert got == [set(range(n)) - {i} for i in range(n)]


@given(clouds(), st.integers(-1, 1))
def test_table_exactly_as_wide_as_the_largest_count(cloud, extra):
    """A table whose width equals (or is one off) the largest neighbour count: the search writes
    every candidate to the next free slot, so a full row must still hold exactly its neighbours."""
    lower, upper, h, x = cloud
    want = brute_force_neighbors(x, h)
    most = max((len(s) for s in want), default=0)
    assume(most + extra >= 1)
    _, got = grid_sets(lower, upper, h, x, width=most + extra)
    assert_same_neighbours(got, want, x, h)


@given(clouds(), st.booleans())
def test_the_two_fused_search_kernels_give_the_same_bits(cloud, narrow):
    """muller2003 switches between the branching and the branch-free list+density kernels by
    their speed alone, so both must give identical lists, densities and pressures (narrow: a
    table one wider than the largest count, the branch-free kernel's edge case)."""
    from sphfluid.physics.density import lists_and_density_poly6

    lower, upper, h, x = cloud
    x = np.ascontiguousarray(x)
    n = x.shape[0]
    mass = np.linspace(0.5, 1.5, n)
    width = max((len(s) for s in brute_force_neighbors(x, h)), default=0) + 1 if narrow else 0
    out = []
    for compact in (False, True):
        g = NeighborGrid(lower, upper, h, width=width)
        rho, p = np.zeros(n), np.zeros(n)
        stats = lists_and_density_poly6(g, x, mass, h, 3.0 / h ** 8, 500.0, 1.0, rho, p, 0.5, compact)
        rows = [g.nbr[i, : g.nbr_count[i]].tolist() for i in range(n)]
        out.append((rows, rho.tobytes(), p.tobytes(), stats))
    assert out[0] == out[1]


def test_faster_of_two_probes_both_and_keeps_the_faster():
    from sphfluid.solvers.muller2003 import FasterOfTwo

    chooser = FasterOfTwo(interval=10, steps=2)
    cost = {False: 2.0, True: 1.0}  # the second kernel is faster
    used = []
    for _ in range(30):
        second = chooser.pick()
        used.append(second)
        chooser.record(second, cost[second])
    assert used[:4] == [False, False, True, True]  # the probe: each twice
    assert all(used[4:10]) and used[10:14] == [False, False, True, True] and all(used[14:20])
    cost = {False: 1.0, True: 2.0}  # now the first is: the next probe switches back
    for _ in range(5):  # calls 30-33 probe, 34 uses the new choice
        second = chooser.pick()
        chooser.record(second, cost[second])
    assert second is False and chooser.pick() is False


@pytest.mark.parametrize("dim", (2, 3))
def test_threaded_cloud_matches_all_pairs(dim, rng):
    """Above parallel.SERIAL_BELOW particles the lists are built on several threads."""
    n = 3000
    x = rng.uniform(0.0, 1.0, size=(n, dim))
    h = 0.06 if dim == 2 else 0.12
    _, got = grid_sets(np.zeros(dim), np.ones(dim), h, x)
    assert_same_neighbours(got, brute_force_neighbors(x, h), x, h)


@pytest.mark.parametrize("dim", (2, 3))
def test_lists_are_the_same_arrays_for_any_thread_count(dim, rng):
    """Each pair is tested once, from its lower slot, and written into both lists; a pair across two
    threads' ranges is found from both sides (neighbors._build_lists). Whatever the ranges, every
    list must hold each neighbour once, in increasing slot order: the same arrays for 1, 2 and 3
    threads (parallel.py's bitwise promise). A dense clump makes the ranges split cells full of
    pairs, and the counts catch a neighbour written twice (a set would not)."""
    from sphfluid import parallel

    n = 3000
    x = rng.uniform(0.0, 1.0, size=(n, dim))
    x[: n // 3] = 0.5 + rng.uniform(-0.08, 0.08, size=(n // 3, dim))
    h = 0.06 if dim == 2 else 0.12
    want = brute_force_neighbors(x, h)
    tables = []
    before = parallel.threads()
    try:
        for threads in (1, 2, 3):
            parallel.set_threads(threads)
            g = NeighborGrid(np.zeros(dim), np.ones(dim), h)
            g.update(x)
            slot = np.argsort(g.order)  # the sorted slot of each particle
            for i in range(n):
                row = g.nbr[i, : g.nbr_count[i]]
                assert np.all(np.diff(slot[row]) > 0), (threads, i)  # increasing: no neighbour twice
                assert set(row.tolist()) == want[i], (threads, i)
            tables.append([g.nbr[i, : g.nbr_count[i]].copy() for i in range(n)])
    finally:
        parallel.set_threads(before)
    for other in tables[1:]:
        for a, b in zip(tables[0], other):
            np.testing.assert_array_equal(a, b)


def test_regrid_after_particles_move(rng):
    """The cached tables are rebuilt, not appended to, on each update."""
    g = NeighborGrid(np.zeros(2), np.ones(2), 0.1)
    for _ in range(3):
        x = rng.uniform(0, 1, size=(200, 2))
        g.update(x)
        assert_same_neighbours(g.as_sets(), brute_force_neighbors(x, 0.1), x, 0.1)


# --- reordering ------------------------------------------------------------------------------------


def test_state_permute_keeps_ids_consistent(rng):
    n = 50
    x = rng.uniform(size=(n, 3))
    v = rng.normal(size=(n, 3))
    s = State.from_positions(x, v, 2.0)
    s.rho[:] = rng.uniform(900, 1100, n)
    extra = s.add_field("alpha")
    extra[:] = np.arange(n) * 10.0
    order = rng.permutation(n)
    s.permute(order)
    np.testing.assert_array_equal(s.id, order)  # new[i] = old[order[i]]
    np.testing.assert_array_equal(s.x, x[order])
    np.testing.assert_array_equal(s.v, v[order])
    np.testing.assert_array_equal(s.extra["alpha"], np.arange(n)[order] * 10.0)  # solver fields follow
    for name, arr in s.fields().items():
        assert arr.flags.c_contiguous, name
    back = s.by_id()
    np.testing.assert_array_equal(back.x, x)
    np.testing.assert_array_equal(back.id, np.arange(n))
    np.testing.assert_array_equal(back.extra["alpha"], np.arange(n) * 10.0)


def _run_by_id(reorder_interval, steps=30):
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.02,
                                         reorder_interval=reorder_interval)
    sim.run(steps=steps)
    return sim.state.by_id(), sim.state.id.copy()


def test_reordering_does_not_change_the_physics():
    a, ids_a = _run_by_id(1)
    b, ids_b = _run_by_id(0)
    np.testing.assert_array_equal(ids_b, np.arange(ids_b.size))  # interval 0: never reordered
    assert not np.array_equal(ids_a, np.arange(ids_a.size))  # interval 1: really reordered
    # The same particles interact with the same neighbours; only the order of the neighbour
    # sums changes, i.e. the round-off (1e-16 relative per step). 30 steps of a dam break
    # amplify that by far less than 1e7 (the flow is not chaotic on 6 ms), so positions agree
    # to 1e-9 of the domain size (1.6 m); a real difference (a missed or doubled neighbour,
    # a particle swapped with another) moves particles by ~1e-4 m or more.
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9 * 1.6)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-9 * max(1.0, np.abs(b.v).max()))
    np.testing.assert_allclose(a.rho, b.rho, rtol=1e-9)


def test_results_do_not_depend_on_the_thread_count():
    """parallel.py: each particle's result depends only on its own neighbour loop, so any
    thread count gives bitwise the same state (5000 particles: above SERIAL_BELOW)."""
    from sphfluid import parallel

    def run():
        sim = sphfluid.Simulation.from_scene("dam-break", dim=2)  # dx = 0.008: 5000 particles
        assert sim.state.n > parallel.SERIAL_BELOW
        sim.run(steps=20)
        return sim.state.by_id()

    before = parallel.threads()
    try:
        parallel.set_threads(1)
        one = run()
        parallel.set_threads(2)
        two = run()
    finally:
        parallel.set_threads(before)
    for name in ("x", "v", "rho", "p", "a"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)  # exact, by design
