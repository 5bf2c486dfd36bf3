"""The controller node `vdp_controller` (`node`) and its pure parts: the answers it
sends per sample, the model it follows and the waits for one, the commands held for a
full reader, and its status."""
