# Bad-input fixture: a flow mapping that is never closed (YAML syntax error on the parts line).
schema: arch-bt/task/1
name: malformed
workcell: ../../../tasks/workcells/panda_table.yaml
parts:
  leg_1:
    goal: {receptacle: base, site: socket_1
    spawn: {orientations: [upright]}
