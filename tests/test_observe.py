"""Structural closure on hand-built scenes, and closure_summary on hand-computed series."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lqa.chem.observe import closure_summary, points_in_polygon, ring_cycles, rings_and_enclosed


def ring_edges(nodes: list[int]) -> list[list[int]]:
    return [[nodes[i], nodes[(i + 1) % len(nodes)]] for i in range(len(nodes))]


def scene(points: list[tuple[float, float]], catalysts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array(points, dtype=float)
    cat = np.zeros(len(pos), dtype=bool)
    cat[catalysts] = True
    return pos, cat


SQUARE = [(0, 0), (1, 0), (1, 1), (0, 1)]


def assert_cycle_is_closed_walk(cyc: list[int], edges: np.ndarray) -> None:
    bonds = {frozenset(e) for e in np.asarray(edges).tolist()}
    assert len(set(cyc)) == len(cyc), "a basis cycle visits each body once"
    for a, b in zip(cyc, cyc[1:] + cyc[:1]):
        assert frozenset((a, b)) in bonds, f"{a}-{b} is not a bond"


def test_square_catalyst_inside():
    pos, cat = scene(SQUARE + [(0.5, 0.5)], [4])
    assert rings_and_enclosed(pos, np.array(ring_edges([0, 1, 2, 3])), cat) == (1, 1)


def test_square_catalyst_outside():
    pos, cat = scene(SQUARE + [(1.5, 0.5)], [4])
    assert rings_and_enclosed(pos, np.array(ring_edges([0, 1, 2, 3])), cat) == (1, 0)


def test_catalyst_level_with_a_vertex_outside():
    # The ray from the catalyst passes exactly through two corners: half-open
    # edges must not count those as crossings.
    pos, cat = scene(SQUARE + [(-1.0, 1.0), (-1.0, 0.0)], [4, 5])
    assert rings_and_enclosed(pos, np.array(ring_edges([0, 1, 2, 3])), cat) == (1, 0)


def test_open_chain():
    pos, cat = scene(SQUARE + [(0.5, 0.5)], [4])
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    assert rings_and_enclosed(pos, edges, cat) == (0, 0)
    assert ring_cycles(edges) == []


def test_figure_eight_catalyst_in_one_loop():
    # Two squares sharing body 2 at (1, 1): left loop 0-1-2-3, right loop 2-4-5-6.
    pts = [(0, 0), (1, 0), (1, 1), (0, 1), (2, 1), (2, 2), (1, 2), (0.5, 0.5)]
    pos, cat = scene(pts, [7])
    edges = np.array(ring_edges([0, 1, 2, 3]) + ring_edges([2, 4, 5, 6]))
    assert rings_and_enclosed(pos, edges, cat) == (2, 1)
    cycles = ring_cycles(edges)
    assert sorted(sorted(c) for c in cycles) == [[0, 1, 2, 3], [2, 4, 5, 6]]
    for c in cycles:
        assert_cycle_is_closed_walk(c, edges)
    # Moved into the other loop, still one; moved out of both, none.
    pos[7] = (1.5, 1.5)
    assert rings_and_enclosed(pos, edges, cat) == (2, 1)
    pos[7] = (1.5, 0.5)
    assert rings_and_enclosed(pos, edges, cat) == (2, 0)


def test_ring_of_twelve_on_a_circle():
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)]) * 5 + [10, 10]
    extra = np.array([[10, 10], [10.5, 9], [20, 10], [10, 4.9]])  # centre, off-centre, far, just outside
    pos = np.vstack([ring, extra])
    cat = np.zeros(len(pos), bool)
    cat[12:] = True
    # Bonds given shuffled and reversed: the polygon must still come out in bond order.
    edges = np.array(ring_edges(list(range(12))))
    rng = np.random.default_rng(0)
    edges = edges[rng.permutation(len(edges))][:, ::-1]
    assert rings_and_enclosed(pos, edges, cat) == (1, 2)
    (cyc,) = ring_cycles(edges)
    assert sorted(cyc) == list(range(12))
    assert_cycle_is_closed_walk(cyc, edges)


def test_two_disjoint_rings_and_a_tail():
    left = [(0, 0), (2, 0), (2, 2), (0, 2)]
    right = [(10, 0), (12, 0), (12, 2), (10, 2)]
    pts = left + right + [(3, 3), (1, 1), (11, 1), (6, 1)]
    pos, cat = scene(pts, [9, 10, 11])
    edges = np.array(ring_edges([0, 1, 2, 3]) + ring_edges([4, 5, 6, 7]) + [[2, 8]])
    assert rings_and_enclosed(pos, edges, cat) == (2, 2)


def test_catalyst_counted_once_inside_nested_rings():
    outer = [(0, 0), (10, 0), (10, 10), (0, 10)]
    inner = [(4, 4), (6, 4), (6, 6), (4, 6)]
    pos, cat = scene(outer + inner + [(5, 5), (2, 2)], [8, 9])
    edges = np.array(ring_edges([0, 1, 2, 3]) + ring_edges([4, 5, 6, 7]))
    assert rings_and_enclosed(pos, edges, cat) == (2, 2)


def test_no_edges_is_cheap_and_zero():
    pos = np.random.default_rng(1).random((100_000, 2))
    cat = np.zeros(len(pos), bool)
    cat[0] = True
    assert rings_and_enclosed(pos, np.zeros((0, 2), dtype=np.int64), cat) == (0, 0)
    assert rings_and_enclosed(pos, np.array([]), cat) == (0, 0)
    assert ring_cycles(np.zeros((0, 2), dtype=np.int64)) == []


def test_no_catalyst_still_counts_rings():
    pos, cat = scene(SQUARE, [])
    assert rings_and_enclosed(pos, np.array(ring_edges([0, 1, 2, 3])), cat) == (1, 0)


def test_duplicate_and_self_bonds_are_not_rings():
    edges = np.array([[0, 1], [1, 0], [1, 1], [1, 2]])
    assert ring_cycles(edges) == []
    pos, cat = scene([(0, 0), (1, 0), (2, 0), (1, 0.1)], [3])
    assert rings_and_enclosed(pos, edges, cat) == (0, 0)


def test_triangle_with_a_chord_has_cycle_rank_two():
    # A square with one diagonal: E - V + C = 5 - 4 + 1 = 2.
    edges = np.array(ring_edges([0, 1, 2, 3]) + [[0, 2]])
    cycles = ring_cycles(edges)
    assert len(cycles) == 2
    for c in cycles:
        assert_cycle_is_closed_walk(c, edges)
    # Either triangle or the whole square may be in the basis; the union of
    # their interiors covers both halves of the square.
    pos, cat = scene(SQUARE + [(0.7, 0.3), (0.3, 0.7)], [4, 5])
    assert rings_and_enclosed(pos, edges, cat) == (2, 2)


def test_cycle_rank_matches_formula_on_random_graphs():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(3, 30))
        m = int(rng.integers(0, 2 * n))
        e = rng.integers(0, n, size=(m, 2))
        e = e[e[:, 0] != e[:, 1]]
        e = np.unique(np.sort(e, axis=1), axis=0) if len(e) else e.reshape(0, 2)
        cycles = ring_cycles(e)
        if len(e) == 0:
            assert cycles == []
            continue
        # Components by union-find, over the bonded bodies only.
        nodes = np.unique(e)
        root = {int(v): int(v) for v in nodes}

        def find(v: int) -> int:
            while root[v] != v:
                root[v] = root[root[v]]
                v = root[v]
            return v

        for a, b in e.tolist():
            root[find(a)] = find(b)
        comps = len({find(int(v)) for v in nodes})
        assert len(cycles) == len(e) - len(nodes) + comps
        for c in cycles:
            assert_cycle_is_closed_walk(c, e)


def test_points_in_polygon_concave():
    # A U shape: the notch is outside.
    u = np.array([(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)], float)
    pts = np.array([(0.5, 2), (1.5, 2), (2.5, 2), (1.5, 0.5), (4, 1)], float)
    assert points_in_polygon(pts, u).tolist() == [True, False, True, True, False]


# ---- closure_summary -------------------------------------------------------
def test_closure_summary_hand_series():
    t = np.arange(0.0, 12.0)  # 0..11
    enc = np.array([0, 0, 1, 1, 0, 0, 0, 1, 1, 0, 1, 0])
    s = closure_summary(t, enc)
    assert s["first_closure"] == 2.0
    # Breaks at t=4 (mended at 7), t=9 (mended at 10), t=11 (still open).
    assert s["breaks"] == 3
    assert s["repair_times"] == [3.0, 1.0]
    assert s["mean_repair_time"] == pytest.approx(2.0)
    assert s["open_break"] is True
    assert s["enclosed_fraction"] == pytest.approx(5 / 12)
    # From t >= 5: samples 5..11 = [0,0,1,1,0,1,0] -> 3 of 7.
    assert closure_summary(t, enc, start=5.0)["enclosed_fraction"] == pytest.approx(3 / 7)


def test_closure_summary_uneven_times_and_counts_above_one():
    t = np.array([0.0, 0.5, 2.0, 2.5, 7.0, 7.25])
    enc = np.array([2, 1, 0, 0, 3, 3])
    s = closure_summary(t, enc)
    assert s["first_closure"] == 0.0
    assert s["breaks"] == 1
    assert s["repair_times"] == [5.0]
    assert s["open_break"] is False
    assert s["enclosed_fraction"] == pytest.approx(4 / 6)


def test_closure_summary_never_enclosed_and_empty():
    s = closure_summary(np.arange(5.0), np.zeros(5))
    assert s["first_closure"] is None
    assert s["breaks"] == 0 and s["repair_times"] == [] and s["mean_repair_time"] is None
    assert s["enclosed_fraction"] == 0.0
    e = closure_summary(np.zeros(0), np.zeros(0))
    assert e["first_closure"] is None and e["enclosed_fraction"] is None and e["breaks"] == 0
    late = closure_summary(np.arange(5.0), np.ones(5), start=10.0)
    assert late["enclosed_fraction"] is None and late["first_closure"] == 0.0


def test_closure_summary_nan_counts_as_open_and_length_mismatch():
    s = closure_summary(np.arange(4.0), np.array([1, math.nan, 1, 1]))
    assert s["breaks"] == 1 and s["repair_times"] == [1.0]
    with pytest.raises(ValueError):
        closure_summary(np.arange(3.0), np.zeros(4))
