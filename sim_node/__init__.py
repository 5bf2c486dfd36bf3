"""The van der Pol circuit: a pure simulation core (`vdp`) and its ROS 2 node (`node`)."""
