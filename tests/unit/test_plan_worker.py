"""The planner in its child process answers like the planner in this one."""

from planner_service.plan_worker import PlannerProcess, PlannerSpec
from planner_service.planning.rhc import RhcPlanner


def test_child_process_plans_the_same_as_in_process_and_recovers(paper, snapshot0):
    spec = PlannerSpec(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 7)
    here = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 7)
    worker = PlannerProcess(spec)
    worker.start()
    try:
        first = worker.step(snapshot0)
        assert first.plans == here.step(snapshot0).plans
        # The child keeps its state (the warm start) between calls, as the local one does.
        assert worker.step(snapshot0).plans == here.step(snapshot0).plans
        proc = worker._proc
        assert proc is not None
        proc.kill()
        proc.join()
        # A dead child is replaced on the next call (a fresh planner: same seed, same plan).
        assert worker.step(snapshot0).plans == first.plans
    finally:
        worker.stop()
    assert worker._proc is None
