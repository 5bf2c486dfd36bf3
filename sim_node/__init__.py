"""The simulator of the van der Pol circuit: its LSODA stepper (`vdp`) and the ROS 2 node
`vdp_sim` (`node`). The circuit's equations are `pidoc_ros.core.plant`; this package builds on
the `core` and `ros` layers of `pidoc_ros`, and nothing there imports it."""

from pidoc_ros.lifecycle import guard_module_start

guard_module_start()           # `python -m sim_node.node`, as in `pidoc_ros`
