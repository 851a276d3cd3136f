import numpy as np
import pytest

from cadence_bullet.world.motion import GridMotion, action_set, run_lengths, steps_from_free


def _brute_runs(free):
    n = free.shape[0]
    out = np.zeros((4, n, n), int)
    for h, (dx, dy) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
        for ix in range(n):
            for iy in range(n):
                k = 0
                while True:
                    x, y = ix + (k + 1) * dx, iy + (k + 1) * dy
                    if not (0 <= x < n and 0 <= y < n and free[x, y]):
                        break
                    k += 1
                out[h, ix, iy] = k
    return out


@pytest.mark.parametrize("seed", range(5))
def test_run_lengths_match_brute_force(seed):
    free = np.random.default_rng(seed).random((9, 9)) > 0.3
    assert np.array_equal(run_lengths(steps_from_free(free)), _brute_runs(free))


def test_moves_stop_short_of_obstacles_and_edges():
    occ = np.zeros((10, 10), bool)
    occ[6, 2] = True
    m = GridMotion(occ, 2.0, (2.0, 4.0, 8.0, 16.0))
    names = [a.name for a in m.actions]
    fwd16 = names.index("forward_16m")
    assert m.step(2, 2, 0, fwd16) == (5, 2, 0, 3, "obstacle")  # stops in the cell before (6, 2)
    assert m.step(2, 5, 0, fwd16) == (9, 5, 0, 7, "edge")
    assert m.step(2, 5, 0, names.index("forward_4m")) == (4, 5, 0, 2, None)
    assert m.step(2, 5, 0, names.index("strafe_left_4m")) == (2, 7, 0, 2, None)  # facing +x, left is +y
    assert m.step(2, 5, 0, names.index("strafe_right_4m")) == (2, 3, 0, 2, None)
    assert m.step(2, 5, 0, 0)[:3] == (2, 5, 3) and m.step(2, 5, 0, 1)[:3] == (2, 5, 1)


def test_transition_table_is_the_step_function():
    occ = np.random.default_rng(3).random((12, 12)) > 0.75
    m = GridMotion(occ, 2.0, (2.0, 4.0, 8.0))
    table = m.transition_table()
    assert table.shape == (len(action_set((2.0, 4.0, 8.0))), 12 * 12 * 4)
    for ix, iy in np.argwhere(~occ)[::5]:
        for h in range(4):
            for a in range(len(m.actions)):
                nx, ny, nh, _, _ = m.step(int(ix), int(iy), h, a)
                assert table[a, m.state_index(ix, iy, h)] == m.state_index(nx, ny, nh)
                assert not occ[nx, ny]
