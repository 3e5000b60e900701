# The Beam tree with a final inspection (skills/inspect.py): once every part is booked home and
# the arm is home, the camera looks twice from that clear view; a part it sees off its joint in
# both looks is withdrawn, INSPECT fails, and the retry goes back to assembling. Measured
# against tasks/trees/beam.yaml in results/arbiter/v4/README.md (Beam with faults).
schema: arch-bt/tree/1
name: beam_inspect
description: "5-part Beam with a final inspection: assemble, go home, look; again if the camera disagrees"
task: ../beam.yaml
root:
  retry:
    name: assemble until the camera agrees
    attempts: 3
    child:
      sequence:
        name: beam assembly
        memory: true
        children:
          - arbiter:
              name: assemble
              args: {part: pending_parts}
              until: {condition: {name: all assembled, check: all_done}}
              max_decisions: 40
              max_failures: 8
              retry_limit: {INSERT: 2}
              options:
                - primitive: {skill: GRASP, params: {part: "{part}"}}
                - primitive: {skill: INSERT, params: {part: "{part}"}}
                - primitive: {skill: PLACE, params: {part: "{part}"}}
          - subtree: {file: common/home.yaml}
          - primitive: {name: inspect, skill: INSPECT, params: {looks: 2}}
