"""The PIDOC node `pidoc` (`node`) and its pure parts: windows cut from the sample
stream, the worker that trains (or identifies) them beside the executor, the board of
each window's estimates, the latched outbox, and its status."""
