# Beam (ARCH, CoRL 2025): one arbiter chooses primitive *and* part at every step, as the paper's
# high-level policy does; it decides again after every success until every part is booked as
# assembled, and after every failure (recovery). Feasibility of each option (GRASP needs the
# part's prerequisites done and an empty hand; INSERT and PLACE need the part in the hand)
# comes from the skills' preconditions. The policy (oracle, scripted, random, keyboard, the
# DiT) is chosen when the episode starts; the tree does not change.
schema: arch-bt/tree/1
name: beam
description: "5-part Beam: legs into the base, feet onto the legs, chosen by the arbiter"
task: ../beam.yaml
root:
  sequence:
    name: beam assembly
    memory: true
    children:
      - arbiter:
          name: assemble
          args: {part: pending_parts}
          until: {condition: {name: all assembled, check: all_done}}
          max_decisions: 40       # 4 parts x 2 primitives on the shortest path, + recoveries
          max_failures: 8
          # an insertion that failed twice in a row from this grasp is not offered a third time
          # until something else ran (PLACE and a new grasp): the explicit retry policy
          retry_limit: {INSERT: 2}
          options:
            - primitive: {skill: GRASP, params: {part: "{part}"}}
            - primitive: {skill: INSERT, params: {part: "{part}"}}
            # recovery: put the held part down on a free spot, standing up when the hand can
            # (a part picked up on its side, or tilted in the fingers by failed inserts), to
            # grasp it again from above
            - primitive: {skill: PLACE, params: {part: "{part}"}}
      - subtree: {file: common/home.yaml}
