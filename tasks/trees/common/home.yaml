# Subtree: take the arm back to the workcell's home pose (planned MOVE). Included by the task
# trees at the end of an assembly, so the camera sees the finished product unobstructed.
schema: arch-bt/tree/1
name: home
root:
  primitive:
    name: go home
    skill: MOVE
    params: {goal: "{robot.home_pose}"}
