import numpy as np
import pybullet as p
import pytest

from cadence_bullet.config import get_preset
from cadence_bullet.errors import PoseError
from cadence_bullet.sim.drone import KinematicDrone, action_set
from cadence_bullet.sim.pose_sensor import PoseSensor
from cadence_bullet.sim.range_sensor import RangeSensor
from cadence_bullet.sim.scene import connect, load_world


@pytest.fixture(scope="module")
def tiny_scene(tiny_world):
    scene = load_world(tiny_world)
    yield scene
    p.disconnect(scene.client)


def test_action_sets_match_the_paper():
    paper = action_set(get_preset("paper").drone.move_magnitudes_m)
    assert len(paper) == 20 and len(action_set(get_preset("quick").drone.move_magnitudes_m)) == 17
    assert [a.name for a in paper[:3]] == ["rotate_cw", "rotate_ccw", "strafe_right_1m"]
    assert paper[-1].name == "forward_32m"


def test_range_sensor_reads_metres_to_a_wall():
    c = connect()
    vs = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.5, 50, 50], physicsClientId=c)
    p.createMultiBody(0, vs, -1, [10.5, 0, 0], physicsClientId=c)
    sensor = RangeSensor(c, max_range_m=30.0, half_width_m=0.5, half_height_m=0.5)
    d = sensor.measure(np.array([[0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 4.0, 90.0], [0.0, 0.0, 4.0, 180.0]]))
    assert d.shape == (3, 3)
    assert np.allclose(d[0], [10.0, 30.0, 30.0], atol=0.01)  # ahead, right (-y), left (+y)
    assert np.allclose(d[1], [30.0, 10.0, 30.0], atol=0.01)  # facing +y: the wall is on the right
    assert np.allclose(d[2], [30.0, 30.0, 30.0], atol=0.01)
    many = sensor.measure(np.tile([[0.0, 0.0, 4.0, 0.0]], (1000, 1)))  # 63,000 rays: several batches
    assert np.allclose(many[:, 0], 10.0, atol=0.01)
    p.disconnect(c)


def test_pose_sensor_noise_is_seeded():
    exact = PoseSensor().read(1.0, 2.0, 4.0, 370.0)
    assert np.allclose(exact, [1.0, 2.0, 4.0, 10.0])
    a = [PoseSensor(0.5, 2.0, rng=3).read(0, 0, 4, 90) for _ in range(2)]
    assert np.array_equal(a[0], a[1]) and not np.allclose(a[0], [0, 0, 4, 90])
    s = PoseSensor(0.5, 0.0, rng=1)
    xs = np.array([s.read(0, 0, 4, 0)[0] for _ in range(2000)])
    assert abs(xs.std() - 0.5) < 0.05


def test_placement_is_validated(tiny_scene):
    drone = KinematicDrone(tiny_scene, get_preset("tiny").drone)
    occ = tiny_scene.grids["occupied"]
    ix, iy = np.argwhere(occ)[0]
    with pytest.raises(PoseError, match="inside or too close to an obstacle"):
        drone.place(int(ix), int(iy), 0)
    with pytest.raises(PoseError, match="outside"):
        drone.place(-1, 0, 0)
    with pytest.raises(PoseError, match="heading index 4 is not one of 0, 1, 2, 3"):
        drone.place(0, 0, 4)
    fx, fy = np.argwhere(~occ)[0]
    drone.place(int(fx), int(fy), 1)
    x, y, z, yaw = drone.pose
    assert (z, yaw) == (4.0, 90.0) and drone.grid.cell_of(x, y) == (fx, fy)


def test_moves_never_enter_obstacles_and_stop_short(tiny_scene):
    """Live (ray) avoidance never enters a cell that the occupancy grid calls occupied."""
    cfg = get_preset("tiny").drone
    drone = KinematicDrone(tiny_scene, cfg)
    occ = tiny_scene.grids["occupied"]
    free = np.argwhere(~occ)
    rng = np.random.default_rng(0)
    reasons = set()
    entered = []
    for _ in range(40):
        ix, iy = free[rng.integers(len(free))]
        drone.place(int(ix), int(iy), int(rng.integers(4)))
        for _ in range(15):
            a = int(rng.integers(len(drone.actions)))
            before = (drone.ix, drone.iy)
            r = drone.step(a)
            assert not occ[r.ix, r.iy]
            entered.append((r.ix, r.iy) != before)
            assert r.distance_m == abs(r.ix - before[0]) * 2.0 + abs(r.iy - before[1]) * 2.0
            if r.action.kind.startswith("rotate"):
                assert r.distance_m == 0 and not r.avoidance_triggered
            else:
                assert r.avoidance_triggered == (r.distance_m < r.action.magnitude_m)
            reasons.add(r.stopped_by)
    assert {"obstacle", "edge", None} <= reasons
    assert sum(entered) > 100


def test_rotations_turn_by_90_degrees(tiny_scene):
    drone = KinematicDrone(tiny_scene, get_preset("tiny").drone)
    fx, fy = np.argwhere(~tiny_scene.grids["occupied"])[0]
    drone.place(int(fx), int(fy), 0)
    assert drone.step(0).heading == 3  # clockwise: 0 -> 270 degrees
    assert drone.step(1).heading == 0 and drone.step(1).heading == 1
