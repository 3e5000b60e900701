# FMB: the nine pegs one after the other (for_each, task order), each by its own arbiter that
# chooses the primitive: GRASP, then INSERT if the peg came up upright, or REORIENT in the
# fixture first if it was lying on its side. The arbiter decides again after every success
# until the peg is booked as inserted, and after a failure (recovery: regrasp, reorient again,
# or PLACE: put the held peg down, standing when the hand can, to grasp it anew, e.g. after
# failed insertions turned it in the fingers).
schema: arch-bt/tree/1
name: fmb
description: "FMB: nine pegs into the board; per-peg arbiter over GRASP / REORIENT / INSERT"
task: ../fmb.yaml
root:
  sequence:
    name: fmb assembly
    memory: true
    children:
      - for_each:
          name: pegs
          var: part
          child:
            arbiter:
              name: "peg {part}"
              until: {condition: {name: "{part} inserted", check: done, params: {part: "{part}"}}}
              max_decisions: 12    # shortest path is 2 (upright) or 4 (side) primitives
              max_failures: 4
              # explicit retries: INSERT twice from one grasp; a REORIENT that failed from this
              # grasp (no IK or a collision at the fixture) would fail the same way again
              retry_limit: {INSERT: 2, REORIENT: 1}
              options:
                - primitive: {skill: GRASP, params: {part: "{part}"}}
                - primitive: {skill: REORIENT, params: {part: "{part}"}}
                - primitive: {skill: INSERT, params: {part: "{part}"}}
                - primitive: {skill: PLACE, params: {part: "{part}"}}
      - subtree: {file: common/home.yaml}
