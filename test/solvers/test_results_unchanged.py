"""Plan results of the bench scenarios against numbers recorded from the code before the lean solver loop.

Recorded with the batch solver that linearized every factor through gtsam each iteration (main at
07ceba1, the same plans run with that tree on PYTHONPATH, this machine): status, iterations, mean and
final manipulability, obstacle and self clearance of each plan. The lean terms
(METHOD.md section 18) must give the same iterations and status, and lambda and clearance within
1e-9 relative. Exception, explained: plain GPMP2 on the harder singular start stops after 4
iterations on the step tolerance; its normal equations (start prior sigma 1e-6 against the
GP prior of Q_c = 1e3) are ill-conditioned, and the rounding of the different summation order
of ``A^T A`` (1e-16) shows at 3e-9 in its mean lambda and 4e-9 in its self clearance
(1e-8 tolerance there).
"""

import pytest

from manip_planner.config import PlannerConfig
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import BENCH_SCENARIOS

#: scenario/planner: (status, iterations, mean lambda, final lambda, min clearance m, min self clearance m)
RECORDED = {
    "unconstrained/singularity": ("converged", 15, 0.28325693607453484, 0.3334071033194846, None, 0.05132885946847726),
    "unconstrained/gpmp2": ("converged", 4, 0.025088225988708204, 0.07032677055002443, None, 0.07698473576970023),
    # Re-recorded after the end configuration's ascent learned to hold joints at their limits (METHOD.md
    # section 19): this start's end configuration moved (was 17 iterations, mean lambda 0.28308).
    "singular_far/singularity": ("converged", 16, 0.28301935060520705, 0.34694948153505306, None, 0.04978436003461434),
    "singular_far/gpmp2": ("converged", 4, 0.04318398377887875, 0.12019933420763781, None, 0.06180656901944921),
    "table/singularity": (
        "converged",
        26,
        0.2649850991044008,
        0.24723282138977765,
        0.01960669986104284,
        0.023001951108766377,
    ),
    "table/gpmp2": (
        "converged",
        19,
        0.10303545684220822,
        0.11778086926482838,
        0.049761432208174805,
        0.06677950220230702,
    ),
}


@pytest.fixture(scope="module")
def robot():
    return load_joint_limits("", RobotModel.ur10())


@pytest.mark.parametrize("case", sorted(RECORDED))
def test_results_unchanged(robot, case):
    name, kind = case.split("/")
    sc = BENCH_SCENARIOS[name]
    planner = Planner(robot, PlannerConfig().with_changes(**sc.config), sc.obstacles)
    request = PlanRequest(
        start_q=sc.start,
        goal_position=sc.goal,
        use_singularity=kind == "singularity",
        allowed_planning_time=120.0,  # no deadline on a loaded machine: the results, not the time, are tested
    )
    result = planner.plan(request)
    status, iterations, mean_lam, final_lam, clearance, self_clearance = RECORDED[case]
    rel = 1e-8 if case == "singular_far/gpmp2" else 1e-9
    assert result.status.value == status
    assert result.iterations == iterations
    assert result.mean_manipulability == pytest.approx(mean_lam, rel=rel)
    assert result.final_manipulability == pytest.approx(final_lam, rel=rel)
    if clearance is None:
        assert result.min_clearance_m is None
    else:
        assert result.min_clearance_m == pytest.approx(clearance, rel=rel)
    assert result.min_self_clearance_m == pytest.approx(self_clearance, rel=rel)
