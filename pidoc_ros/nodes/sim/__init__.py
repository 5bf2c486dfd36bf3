"""The simulator node `vdp_sim` (`node`) and its pure parts: the circuit's LSODA stepper
(`vdp`), its stepping, inputs, pacing, outbox and status, and the lock-step loop that the
commands run in one process (`lockstep`). The circuit's equations are
`pidoc_ros.core.plant`."""
