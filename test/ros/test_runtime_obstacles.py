"""Runtime obstacle set: atomic updates, static names protected, operations for a live graph."""

import numpy as np
import pytest

from manip_planner.collision.obstacles import Box, Sphere
from manip_planner.exceptions import ObstacleSpecError
from manip_planner.msg_adapters.obstacle_msgs import ObstacleOp, ObstacleUpdate
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.ros.runtime_obstacles import RuntimeObstacles, obstacle_ops
from manip_planner.solvers.replanner import Replanner

BALL = Sphere(center=[0.5, 0.5, 0.5], radius=0.1, name="ball")
BOX = Box(center=[0.8, 0.0, 0.3], size=[0.2, 0.2, 0.2], name="box")


def test_add_replace_remove_and_revision():
    store = RuntimeObstacles()
    change = store.apply(ObstacleUpdate(False, (ObstacleOp("ball", BALL), ObstacleOp("box", BOX))))
    assert change.added == ("ball", "box") and change.revision == 1 and change.changed
    bigger = Sphere(center=[0.5, 0.5, 0.5], radius=0.2, name="ball")
    change = store.apply(ObstacleUpdate(False, (ObstacleOp("ball", bigger), ObstacleOp("box", None))))
    assert change.replaced == ("ball",) and change.removed == ("box",) and change.revision == 2
    assert change.replanner_ops() == (("remove", "ball"), ("remove", "box"), ("add", bigger))
    assert obstacle_ops((BALL, BOX), (bigger,)) == change.replanner_ops()
    assert obstacle_ops((BALL,), (BALL, BOX)) == (("add", BOX),) and obstacle_ops((BOX,), (BOX,)) == ()
    assert "replaced ['ball']" in change.summary() and "1 runtime obstacles" in change.summary()
    same = store.apply(ObstacleUpdate(False, (ObstacleOp("ball", bigger), ObstacleOp("nothing", None))))
    assert not same.changed and same.revision == 2
    assert store.snapshot() == (2, (bigger,))
    cleared = store.apply(ObstacleUpdate(True, ()))
    assert cleared.removed == ("ball",) and store.snapshot() == (3, ())


def test_static_names_are_refused_whole():
    store = RuntimeObstacles()
    with pytest.raises(ObstacleSpecError, match="static obstacle") as err:
        store.apply(ObstacleUpdate(False, (ObstacleOp("ball", BALL), ObstacleOp("table", BOX))), ["table"])
    assert err.value.field == "obstacles[1].name"
    assert store.snapshot() == (0, ())


def test_operations_bring_a_live_graph_to_the_new_set(ur10):
    """A replanner updated with replanner_ops() holds the new set, and removing it again drops it."""
    planner = Planner(ur10)
    request = PlanRequest(start_q=[0.0, -1.2, 0.6, -1.0, -1.2, 0.0], goal_position=[0.8, 0.3, 0.4], duration=2.0)
    rp = Replanner(planner, request)
    assert rp.result.success and rp.result.min_clearance_m is None
    # a ball 13 cm below the planned tool position 1 s in: 2.6 cm from the arm, within the 5 cm safety distance
    q_mid = rp.result.trajectory.state_at(1.0)[0]
    center = ur10.tool_position(ur10.create_data(), q_mid) + np.array([0.0, 0.0, -0.13])
    ball = Sphere(center=center, radius=0.05, name="ball")
    store = RuntimeObstacles()

    def apply(change):
        for op, arg in change.replanner_ops():
            rp.add_obstacle(arg) if op == "add" else rp.remove_obstacle(arg)
        return rp.update()

    before = planner.with_obstacles([ball])._min_clearance(rp.result.sampled.positions)
    result = apply(store.apply(ObstacleUpdate(False, (ObstacleOp("ball", ball),))))
    assert rp.planner.obstacles == (ball,)
    assert result.success and result.min_clearance_m is not None
    assert result.min_clearance_m > before  # the live graph now pushes the arm away from it
    moved = Sphere(center=center + np.array([0.0, 0.0, -0.02]), radius=0.05, name="ball")
    result = apply(store.apply(ObstacleUpdate(False, (ObstacleOp("ball", moved),))))
    assert rp.planner.obstacles == (moved,) and result.success
    result = apply(store.apply(ObstacleUpdate(True, ())))
    assert rp.planner.obstacles == () and result.min_clearance_m is None
