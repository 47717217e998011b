# The simulated stack, in start order. Not a parameter file: `vdc_stack`, `vdc_run_scenario` and
# launch/sim.launch.py read it. Each node gets its own YAML, then the scenario YAML, then overrides.
nodes:
  - executable: pybullet_sim
    params: [pybullet_sim.yaml]
  - executable: vdc_controller
    params: [vdc_controller.yaml]
  - executable: trajectory_node
    params: [trajectory_node.yaml]
