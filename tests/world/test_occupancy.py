import numpy as np
import pytest

from cadence_bullet.sim.scene import Scene, all_hits, load_world, ray_test
from cadence_bullet.world.geometry import box, cone, ellipsoid, prism_roof
from cadence_bullet.world.occupancy import _top_at, polygon_hits_squares, slab_footprint


def probe_cells(scene: Scene, ix: np.ndarray, iy: np.ndarray, n_lines: int = 11) -> tuple[np.ndarray, np.ndarray]:
    """Ray-test what the occupancy grid claims about cells, independently of how it was computed.

    Args:
        ix, iy: (M,) cell indices.
        n_lines: horizontal rays per direction across each cell square.

    Returns:
        solid (M,) bool: some collision body meets the cell square at flight altitude (a
        horizontal ray across the square hits, or the centre is inside a body);
        above (M,) bool: a vertical ray from high above down to flight altitude hits something.
    """
    res, alt = scene.grid.res_m, scene.grid.alt_m
    cx, cy = scene.grid.centre(np.asarray(ix), np.asarray(iy))
    m = len(cx)
    offs = np.linspace(-res / 2, res / 2, n_lines)
    # rays along x at several y offsets, and along y at several x offsets, across the square
    o1 = np.stack(np.broadcast_arrays(cx[:, None] - res / 2, cy[:, None] + offs, alt), -1).reshape(-1, 3)
    e1 = o1 + [res, 0.0, 0.0]
    o2 = np.stack(np.broadcast_arrays(cx[:, None] + offs, cy[:, None] - res / 2, alt), -1).reshape(-1, 3)
    e2 = o2 + [0.0, res, 0.0]
    b, _ = ray_test(scene.client, np.concatenate([o1, o2]), np.concatenate([e1, e2]))
    crossed = (b.reshape(2, m, n_lines) >= 0).any(axis=(0, 2))
    centre = np.stack([cx, cy, np.full(m, alt)], 1)
    beyond = centre.copy()
    beyond[:, 0] = scene.cfg.size_m / 2 + 5.0  # past the map edge: outside every body
    inside = np.array([any(h.count(body) % 2 for body in set(h))
                       for h in all_hits(scene.client, centre, beyond, max_hits=256)])
    top = np.stack([cx, cy, np.full(m, alt + 100.0)], 1)
    above, _ = ray_test(scene.client, top, centre)
    return crossed | inside, above >= 0


def test_slab_footprint_of_a_box_is_its_rectangle():
    fp = slab_footprint(box(0, 0, 0, 4, 2, 3), 1.0, 1.0)
    assert sorted(map(tuple, np.round(fp, 6))) == [(0, 0), (0, 2), (4, 0), (4, 2)]
    assert len(slab_footprint(box(0, 0, 0, 4, 2, 3), 3.5, 4.0)) == 0


def test_gable_roof_slice_narrows_with_height():
    roof = prism_roof(0, 0, 10, 6, 3.0, 2.0, hip=False)  # ridge along x at y = 3, 5 m high
    fp = slab_footprint(roof, 4.0, 4.0)  # half way up: 3 m wide band
    assert np.allclose([fp[:, 1].min(), fp[:, 1].max()], [1.5, 4.5])
    assert np.allclose([fp[:, 0].min(), fp[:, 0].max()], [0, 10])
    hip = slab_footprint(prism_roof(0, 0, 10, 6, 3.0, 2.0, hip=True), 4.0, 4.0)
    assert hip[:, 0].min() > 0.5 and hip[:, 0].max() < 9.5  # a hip roof narrows along the ridge too


def test_polygon_square_overlap():
    tri = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
    cx = np.array([0.5, 1.6, 3.5, -0.4])
    cy = np.array([0.5, 1.6, 0.5, 1.0])
    # the second square's corner (1.1, 1.1) lies just beyond the hypotenuse x + y = 2? no: 2.2 > 2
    assert polygon_hits_squares(tri, cx, cy, 0.5).tolist() == [True, False, False, True]


def test_top_surface_heights():
    roof = prism_roof(0, 0, 10, 6, 3.0, 2.0, hip=False)
    z = _top_at(roof, np.array([5.0, 5.0, 20.0]), np.array([3.0, 1.5, 3.0]))
    assert np.allclose(z[:2], [5.0, 4.0]) and np.isneginf(z[2])
    assert np.isclose(_top_at(cone(0, 0, 1.0, 2.0, 4.0), np.array([0.0]), np.array([0.0]))[0], 5.0)
    assert np.isclose(_top_at(ellipsoid(0, 0, 5.0, 2.0, 3.0, 0.0), np.array([0.0]), np.array([0.0]))[0], 8.0)


def test_grid_agrees_with_pybullet_rays(tiny_world_fine):
    """At least 2,000 cells: horizontal rays at flight altitude and vertical rays from above agree
    with the grid on at least 99.5% of them."""
    scene = load_world(tiny_world_fine)
    n = scene.cfg.grid_cells
    assert n * n >= 2000
    ix, iy = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    solid, above = probe_cells(scene, ix, iy)
    g = scene.grids
    assert 0.05 < solid.mean() < 0.95  # the test sees both kinds of cell
    assert (solid == g["solid"][ix, iy]).mean() >= 0.995
    assert (above == (g["height"][ix, iy] > scene.cfg.flight_alt_m)).mean() >= 0.995
    assert not (g["solid"] & ~g["occupied"]).any()  # the margin only adds cells


@pytest.mark.slow
def test_quick_grid_agrees_with_pybullet_rays(tmp_path):
    from cadence_bullet.config import get_preset
    from cadence_bullet.world.build import generate_world

    generate_world(get_preset("quick").world, 11, "quick", tmp_path / "q")
    scene = load_world(tmp_path / "q")
    rng = np.random.default_rng(0)
    ix, iy = rng.integers(0, scene.cfg.grid_cells, size=(2, 3000))
    solid, above = probe_cells(scene, ix, iy)
    assert (solid == scene.grids["solid"][ix, iy]).mean() >= 0.995
    assert (above == (scene.grids["height"][ix, iy] > scene.cfg.flight_alt_m)).mean() >= 0.995
