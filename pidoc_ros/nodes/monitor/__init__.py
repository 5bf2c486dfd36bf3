"""The monitor node `pidoc_monitor` (`node`) and its pure parts: the histories of the
plant and the reference, each trajectory paired with its window, the window reports and
the thread that writes their files."""
