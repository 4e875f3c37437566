"""world spheres in 3D and its bonded additions: bonds, angle springs, obstacles, closure in space, pictures.

Issue 16 items 1 and 5 (docs/spheres.md). The closure measure (lqa/chem/closure3d.py) is checked
against the point-in-ring measure in 2D and on built shells in 3D; the engine's parts each by a
short seeded run or directly on the kernels.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from lqa import load_text
from lqa.chem.closure3d import enclosed
from lqa.chem.observe import rings_and_enclosed
from lqa.cli import main
from lqa.engines import make_engine
from lqa.engines.spheres_bonds import angle_forces

R_S = 0.5  # the substrate's radius in every closure test


# ---- shapes to test closure on ----------------------------------------------------------------
def ring(n: int, r_link: float, center=(0.0, 0.0), stretch: float = 1.0, rng=None):
    """n links of radius r_link touching round a circle (bond length 2 r_link · stretch), jittered."""
    radius = stretch * r_link / math.sin(math.pi / n)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack((np.cos(a), np.sin(a))) * radius + np.asarray(center)
    if rng is not None:
        pts += rng.normal(0, 0.05 * r_link, pts.shape)
    return pts, np.array([[i, (i + 1) % n] for i in range(n)])


def icosahedron(edge: float, center=(0.0, 0.0, 0.0)):
    """12 vertices and 30 edges of a regular icosahedron of the given edge, about a centre."""
    g = (1 + 5 ** 0.5) / 2
    v = []
    for s1, s2 in itertools.product((-1, 1), repeat=2):
        v += [(0, s1, s2 * g), (s1, s2 * g, 0), (s2 * g, 0, s1)]
    v = np.array(v, dtype=float) * edge / 2
    d = np.linalg.norm(v[:, None] - v[None], axis=2)
    edges = np.array([(i, j) for i in range(12) for j in range(i + 1, 12) if abs(d[i, j] - edge) < 1e-9])
    return v + np.asarray(center), edges


def geodesic(radius: float):
    """A frequency-2 geodesic sphere: the icosahedron's edges split at their midpoints (42 vertices, 120 edges)."""
    v, e = icosahedron(1.0)
    v = v / np.linalg.norm(v[0])
    pts = list(v)
    mid = {}
    for a, b in e.tolist():
        m = v[a] + v[b]
        mid[(a, b)] = len(pts)
        pts.append(m / np.linalg.norm(m))
    pts = np.array(pts) * radius
    edges = set()
    for a, b in e.tolist():
        edges |= {(a, mid[(a, b)]), (b, mid[(a, b)])}
    faces = [f for f in itertools.combinations(range(12), 3)
             if all(tuple(sorted(p)) in {tuple(x) for x in e.tolist()} for p in itertools.combinations(f, 2))]
    for f in faces:
        ms = [mid[tuple(sorted(p))] for p in itertools.combinations(f, 2)]
        edges |= {tuple(sorted(p)) for p in itertools.combinations(ms, 2)}
    return pts, np.array(sorted(edges))


# ---- closure: 2D against the point-in-ring measure ------------------------------------------
@pytest.mark.parametrize("n", [7, 10, 16])
@pytest.mark.parametrize("periodic", [False, True])
def test_closure_agrees_with_point_in_ring_in_2d(n, periodic):
    """Rings of touching links (radius 0.9, jittered, seed n) around and beside the catalyst, whole and
    with one link gone: the reachability measure says what the point-in-ring measure says."""
    rng = np.random.default_rng(n)
    box = (40.0, 40.0)
    center = (18.0, 0.0) if periodic else (0.0, 0.0)  # periodic: the ring straddles the side x = ±20
    pts, bonds = ring(n, 0.9, center=center, stretch=1.0, rng=rng)
    if periodic:
        pts[:, 0] = (pts[:, 0] + 20.0) % 40.0 - 20.0
    cats = np.array([center, (center[0] - 10.0, 7.0)])
    for drop in (None, 0):
        p, b = pts, bonds
        if drop is not None:  # a link gone: its two bonds with it, a gap of two bond lengths
            keep = np.arange(n) != drop
            p = pts[keep]
            remap = -np.ones(n, dtype=int)
            remap[keep] = np.arange(n - 1)
            b = remap[bonds[(bonds != drop).all(axis=1)]]
        want = []
        for c in cats:  # the point-in-ring measure, on the ring unwrapped round the catalyst
            q = p - c
            q -= np.array(box) * np.rint(q / np.array(box))
            allpts = np.vstack((q, [[0.0, 0.0]]))
            mask = np.zeros(len(allpts), dtype=bool)
            mask[-1] = True
            want.append(rings_and_enclosed(allpts, b, mask)[1] == 1)
        got = enclosed(p, np.full(len(p), 0.9), b, cats, R_S, box, periodic=periodic)
        assert got.tolist() == want
        assert want == ([True, False] if drop is None else [False, False])


def test_closure_in_2d_needs_room_for_a_substrate():
    """A ring's gap narrower than a substrate is shut; wider, open (the measure's physical reading)."""
    pts, bonds = ring(12, 0.9)
    cat = np.zeros((1, 2))
    open_ring = bonds[:-1]  # the bond 11-0 gone, the two links still side by side: 1.8 apart < 2 (0.9 + 0.5)
    assert enclosed(pts, np.full(12, 0.9), open_ring, cat, R_S, (30.0, 30.0)).tolist() == [True]
    assert enclosed(pts, np.full(12, 0.2), open_ring, cat, R_S, (30.0, 30.0)).tolist() == [False]  # links of 0.2


# ---- closure: built shells in 3D -------------------------------------------------------------
@pytest.mark.parametrize("periodic", [False, True])
def test_a_closed_shell_encloses_and_a_shell_with_a_hole_does_not(periodic):
    """An icosahedron of links (edge 1.5, radius 0.6: faces shut to a substrate of 0.5) holds the catalyst
    at its centre and not one outside; with a vertex gone (a pentagonal hole of circumradius 1.28 > 1.1)
    it holds none. Periodic: the shell straddles the side x = ±6 and escape is half a box away."""
    box = (12.0, 12.0, 12.0)
    c = np.array([5.5, 0.0, 0.0]) if periodic else np.zeros(3)
    v, e = icosahedron(1.5, center=c)
    if periodic:
        v[:, 0] = (v[:, 0] + 6.0) % 12.0 - 6.0
    cats = np.array([c, c + np.array([-4.0, 3.0, 0.0])])
    r = np.full(12, 0.6)
    assert enclosed(v, r, e, cats, R_S, box, periodic=periodic).tolist() == [True, False]
    keep = np.arange(12) != 0
    remap = np.cumsum(keep) - 1
    e2 = remap[e[(e != 0).all(axis=1)]]
    assert enclosed(v[keep], r[keep], e2, cats, R_S, box, periodic=periodic).tolist() == [False, False]


def test_a_geodesic_shell_of_touching_links_encloses():
    """42 links (radius 0.45) on a sphere of radius 2.6: closed; a cap of six links gone: open."""
    v, e = geodesic(2.6)
    r = np.full(len(v), 0.45)
    cat = np.zeros((1, 3))
    assert enclosed(v, r, e, cat, R_S, (10.0, 10.0, 10.0)).tolist() == [True]
    cap = np.argsort(np.linalg.norm(v - v[0], axis=1))[:6]
    keep = ~np.isin(np.arange(len(v)), cap)
    remap = np.cumsum(keep) - 1
    e2 = remap[e[keep[e].all(axis=1)]]
    assert enclosed(v[keep], r[keep], e2, cat, R_S, (10.0, 10.0, 10.0)).tolist() == [False]


# ---- bonds and their guards in 3D ------------------------------------------------------------
def test_bonds_in_3d_with_valence_ring_and_angle_guards():
    """Links of valence 3 bond on contact in a periodic box (seed 2): degree at most 3, no ring below 4,
    every bond near its rest length by the minimum image (some straddle the sides), and each bond made
    at 90 degrees or more to the others at its ends (checked at every bonding, against the guard)."""
    m = load_text("world spheres { dims 3; size 8 x 8 x 8; boundary periodic; seed 2 }\n"
                  "type L { shape sphere 0.5; valence 3; diffusion 0.2; bond spring 4 0.5 }\nplace 60 L random\n"
                  "join: L^n + L -> L^(n+1) where ring >= 4, angle >= 90\n")
    with make_engine(m) as sim:
        made = []
        bond = sim._bond

        def watch(a, b, spec_kind=None):  # each new bond's angles at both ends, as the guard saw them
            for p, q in ((a, b), (b, a)):
                x = np.array(sim._near_image(p, p))
                u = np.array(sim._near_image(q, p)) - x
                for o in p.bonds:
                    w = np.array(sim._near_image(o, p)) - x
                    made.append(math.degrees(math.acos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1))))
            bond(a, b, spec_kind)
        sim._bond = watch
        for _ in range(8):
            sim.run_until(sim.t + 1.0)
            sim.observe()
        f = sim.frame()
        assert sim.counts()["bonds"] == len(f.bonds) > 20
        assert np.bincount(f.bonds.ravel(), minlength=f.n).max() <= 3
        from lqa.chem.observe import ring_cycles
        assert all(len(c) >= 4 for c in ring_cycles(f.bonds))
        dx = f.positions[f.bonds[:, 0]] - f.positions[f.bonds[:, 1]]
        raw = np.linalg.norm(dx, axis=1)
        dx -= 8.0 * np.rint(dx / 8.0)
        length = np.linalg.norm(dx, axis=1)
        assert np.all(np.abs(length - 1.0) < 0.35) and sim.invariants.max_bond_stretch < 0.5
        assert (raw > 4).any()  # bonds across the periodic sides
        assert made and min(made) >= 90 - 1e-6


def test_bonds_form_and_break_in_3d():
    m = load_text("world spheres { dims 3; size 8 x 8 x 8; boundary periodic; seed 3 }\n"
                  "type A { shape sphere 0.5; valence 1; diffusion 0.2 }\ntype B { shape sphere 0.5; valence 1; diffusion 0.2 }\n"
                  "place 30 A random\nplace 30 B random\nbind: A + B -> A.B\nsplit: A.B -> A + B @ 1\n")
    with make_engine(m) as sim:
        sim.run_until(6.0)
        c = sim.counts()
        assert c["A"] == c["B"] == 30 and 0 < c["bonds"] <= 30
        assert sim.events[0] > 10 and sim.events[1] > 5 and sim.events[0] - sim.events[1] == c["bonds"]


# ---- angle springs ---------------------------------------------------------------------------
def _energy(pos, triples, par):
    e = 0.0
    for (i, j, k), (rest, stiff, one) in zip(triples, par):
        u, w = pos[i] - pos[j], pos[k] - pos[j]
        phi = math.acos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1))
        if not one or phi < rest:
            e += stiff * (phi - rest) ** 2 / 2
    return e


@pytest.mark.parametrize("dims", [2, 3])
def test_angle_forces_are_minus_the_gradient_of_the_energy(dims):
    """K (φ − φ₀)²/2 over random triples (seed 5): the kernel's forces against central differences, and
    they sum to zero."""
    rng = np.random.default_rng(5)
    pos = rng.normal(0, 1, (6, dims))
    triples = np.array([[0, 1, 2], [3, 1, 4], [2, 5, 0]])
    par = np.array([[math.radians(150), 3.0, 0.0], [math.radians(60), 2.0, 0.0], [math.radians(170), 5.0, 1.0]])
    f = np.zeros_like(pos)
    angle_forces(pos, f, triples, par, np.ones(dims) * 100, False)
    num = np.zeros_like(pos)
    h = 1e-6
    for i in range(6):
        for a in range(dims):
            p, q = pos.copy(), pos.copy()
            p[i, a] += h
            q[i, a] -= h
            num[i, a] = -(_energy(p, triples, par) - _energy(q, triples, par)) / (2 * h)
    assert np.allclose(f, num, atol=1e-5) and np.allclose(f.sum(axis=0), 0, atol=1e-12)


@pytest.mark.parametrize("dims", [2, 3])
def test_angle_stiffness_straightens_chains_and_sets_the_substeps(dims):
    """Chains of valence-2 links with 'angle stiffness 200 rest 180' (seed 4) are straighter than without,
    and the stiffness raises the sub-steps a step needs (docs/spheres.md, "Sub-steps")."""
    from lqa.engines.spheres import substeps

    size = "size 12 x 12" if dims == 2 else "size 8 x 8 x 8"
    shape = "circle" if dims == 2 else "sphere"
    text = (f"world spheres {{ dims {dims}; {size}; boundary walls; seed 4 }}\n"
            f"type L {{ shape {shape} 0.5; valence 2; diffusion 0.1; bond spring 4 0.5 ANGLE }}\n"
            "place 40 L random\njoin: L^n + L -> L^(n+1) where ring >= 4\n")
    means = []
    for angle in ("", "; angle stiffness 200 rest 180"):
        m = load_text(text.replace(" ANGLE", angle))
        means.append(substeps(m, m.world.dt)[0])
        with make_engine(m) as sim:
            sim.run_until(6.0)
            f = sim.frame()
            deg = np.bincount(f.bonds.ravel(), minlength=f.n)
            phis = []
            for j in np.flatnonzero(deg == 2):
                i, k = [b[0] if b[1] == j else b[1] for b in f.bonds.tolist() if j in b]
                u, w = f.positions[i] - f.positions[j], f.positions[k] - f.positions[j]
                phis.append(math.degrees(math.acos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1))))
            assert len(phis) > 5
            means.append(float(np.mean(phis)))
    n_plain, phi_plain, n_stiff, phi_stiff = means
    assert n_stiff > n_plain
    assert phi_stiff > 165 and phi_stiff > phi_plain + 10


# ---- obstacles -------------------------------------------------------------------------------
@pytest.mark.parametrize("text", [
    "world spheres { size 16 x 16; seed 1 }\ntype A { shape circle 0.5; diffusion 0.5 }\nplace 120 A random\n"
    "obstacle circle 2 at (0, 0) (5, 5)\nobstacle box (-7, -7) (-3, -4)\nwall (-6, 6) (0, 3) thickness 0.4\n",
    "world spheres { dims 3; size 10 x 10 x 10; seed 1 }\ntype A { shape sphere 0.5; diffusion 0.5 }\n"
    "place 150 A random\nobstacle sphere 2 at (0, 0, 0) (3, 3, 3)\nobstacle plane (0, 0, -2) normal (0, 0, 1)\n",
    "world spheres { dims 3; size 10 x 10 x 10; boundary periodic; seed 1 }\n"
    "type A { shape sphere 0.5; diffusion 0.5 }\nplace 150 A random\nobstacle sphere 2.5 at (4.5, 0, 0)\n",
], ids=["2d", "3d", "3d-periodic"])
def test_obstacles_keep_bodies_out(text):
    """Placement keeps clear of every obstacle; over 4 s (fast bodies, D = 0.5) no centre gets inside one
    (the escaped invariant, which counts them), and no body overlaps one by more than the pairs' bound in
    tests/test_spheres.py (0.45 σ; σ = 1 here: the crowd presses bodies on an obstacle that does not give)."""
    from lqa.engines.spheres_obstacles import signed_distance

    m = load_text(text)
    with make_engine(m) as sim:
        obs, poly = sim._obstacles
        first = signed_distance(sim._pos[:sim._n], obs, poly, sim.box, sim.periodic)
        assert first.min() >= 0.5 - 1e-9
        worst = np.inf
        for _ in range(8):
            sim.run_until(sim.t + 0.5)
            sim.observe()
            worst = min(worst, float(signed_distance(sim._pos[:sim._n], obs, poly, sim.box, sim.periodic).min()))
        assert sim.invariants.escaped == 0 and worst > 0.5 - 0.45
        sim._pos[0] = obs[0, 1:1 + sim.dims]  # a centre put inside the first obstacle is counted
        sim.observe()
        assert sim.invariants.escaped >= 1


@pytest.mark.parametrize("text,where,says", [
    ("world { }\ntype A\nobstacle sphere 1 at (0, 0, 0)\n", ":3:1:", "spheres engine"),
    ("world spheres { }\ntype A\nobstacle sphere 1 at (0, 0, 0)\n", ":3:1:", "dims 3"),
    ("world spheres { dims 3; size 9 x 9 x 9 }\ntype A { shape sphere 0.5 }\nobstacle circle 1 at (0, 0)\n", ":3:1:",
     "obstacle sphere R"),
    ("world spheres { dims 3; size 9 x 9 x 9; boundary periodic }\ntype A { shape sphere 0.5 }\n"
     "obstacle plane (0, 0, 0) normal (0, 0, 1)\n", ":3:1:", "periodic"),
    ("world spheres { }\ntype A\nobstacle circle 1 at (0, 0) friction 0.1\n", ":3:29:", "friction"),
    ("world spheres { dims 3; size 9 x 9 x 9 }\ntype A { shape sphere 0.5 }\n"
     "obstacle plane (0, 0, 5) normal (0, 0, 1)\n", ":3:1:", "no room"),
])
def test_obstacles_that_cannot_be_are_refused_at_their_line(tmp_path, capsys, text, where, says):
    p = tmp_path / "m.lqa"
    p.write_text(text)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert where in err and says in err, err


# ---- enclosed on a 3D run --------------------------------------------------------------------
def test_enclosed_is_the_3d_closure_measure_on_a_run():
    """12 links bonded as an icosahedron (edge 1.5, radius 0.6) round a catalyst: rings 19 (30 − 12 + 1),
    enclosed 1; with one link's bonds cut, enclosed 0."""
    m = load_text("world spheres { dims 3; size 12 x 12 x 12; seed 1 }\n"
                  "type S { shape sphere 0.5 }\ntype L { shape sphere 0.6; mass 2; valence 5 }\ntype K { shape sphere 0.7 }\n"
                  "place 12 L random\nplace 1 K random\nK + 2S -> K + L\nL^n + L -> L^(n+1) where ring >= 3\n")
    with make_engine(m) as sim:
        v, e = icosahedron(1.5)
        links = [b for b in sim._rows if b.kind == 1]
        cat = next(b for b in sim._rows if b.kind == 2)
        for b, x in zip(links, v):
            sim._pos[b.row] = x
        sim._pos[cat.row] = 0.0
        for a, b in e.tolist():
            sim._bond(links[a], links[b])
        assert sim._closure() == (19, 1)
        for q in list(links[0].bonds):
            sim._unbond(links[0], q)
        assert sim._closure()[1] == 0


# ---- pictures and trajectories ----------------------------------------------------------------
def test_3d_snapshot_is_a_depth_sorted_projection(tmp_path):
    """The spheres engine's painter draws a 3D frame from +z: a near body in its type's colour over a far one,
    the far one faded towards the background."""
    from PIL import Image

    from lqa.drawing.draw import make_painter, save_snapshot
    from lqa.drawing.spheres_draw import SpheresPainter
    from lqa.runtime.frame import Frame

    m = load_text("world spheres { dims 3; size 10 x 10 x 10 }\ntype A { shape sphere 1; color \"#d62728\" }\n"
                  "type B { shape sphere 1; color \"#1f77b4\" }\n")
    p = make_painter(m, pixels=300)
    assert isinstance(p, SpheresPainter)
    f = Frame(0.0, np.array([[0.0, 0.0, 4.0], [0.6, 0.0, -4.0], [-3.0, 3.0, -4.9]]), np.zeros(3),
              np.array([0, 1, 1]), np.zeros((0, 2), dtype=np.int64))
    path = save_snapshot(p, f, tmp_path / "s.png")
    im = Image.open(path).convert("RGB")
    near = im.getpixel(tuple(int(v) for v in p.world_to_pixel(np.array([[0.3, -0.5]]))[0]))
    far = im.getpixel(tuple(int(v) for v in p.world_to_pixel(np.array([[-3.0, 2.5]]))[0]))
    assert near[0] > 150 and near[2] < 100  # A, on top, in its red
    assert far[2] > far[0] and far[0] > 31 + 40  # B, far down, blue faded towards the light background


def test_a_bonded_3d_run_writes_a_gsd_file_that_ovito_reads(tmp_path):
    """HOOMD's schema as OVITO reads it: positions (N, 3), a box with Lz > 0 and dimensions 3, type ids and
    names, diameters, and the bonds' groups."""
    import gsd.hoomd

    p = tmp_path / "m.lqa"
    p.write_text("world spheres { dims 3; size 8 x 8 x 8; boundary periodic; seed 2 }\n"
                 "type L { shape sphere 0.5; valence 3; diffusion 0.2 }\ntype S { shape sphere 0.3; diffusion 0.2 }\n"
                 "place 50 L random\nplace 20 S random\njoin: L^n + L -> L^(n+1) where ring >= 4\n")
    out = tmp_path / "r"
    assert main(["run", str(p), "--time", "3", "--out", str(out), "--trajectory", str(out / "t.gsd"),
                 "--snapshot", "end.png"]) == 0
    assert (out / "end.png").stat().st_size > 1000
    with gsd.hoomd.open(str(out / "t.gsd")) as traj:
        g = traj[-1]
        assert g.configuration.dimensions == 3 and list(g.configuration.box[:3]) == [8, 8, 8]
        assert g.particles.position.shape == (70, 3) and g.particles.types == ["L", "S"]
        assert sorted(set(g.particles.diameter.tolist())) == pytest.approx([0.6, 1.0])
        assert g.bonds.N > 0 and g.bonds.group.shape == (g.bonds.N, 2) and g.bonds.group.max() < 70
        assert np.all(g.particles.typeid[g.bonds.group] == 0)  # only links bond
