"""The live progress line names what the mission is doing, not the command stage."""

from __future__ import annotations

from navexec.executive.runner import RunOptions, activity, prepare


def test_the_progress_line_shows_the_missions_running_leaf():
    ses = prepare(RunOptions(progress=False))
    ses.robot.start()
    seen = []
    try:
        for _ in range(160):  # 32 s: localise, fetch the shown goal, drive leg 1
            ses.robot.advance(ses.period)
            ses.bt.tick()
            seen.append(activity(ses.root))
    finally:
        ses.robot.stop()
        ses.stack.planner.close()
        ses.stack.global_costmap.close()
    assert seen[0].startswith("LocaliseFromQR: searching")
    assert any(a.startswith("FetchFirstGoal") for a in seen)
    driving = [a for a in seen if a.startswith("FollowPath")]
    assert len(driving) > 50 and any(a != "FollowPath: planning" for a in driving)
    assert not any(a.startswith(("SendCommand", "CollisionMonitor")) for a in seen)
