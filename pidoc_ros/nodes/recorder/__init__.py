"""The recorder node `pidoc_record` (`node`, the command `pidoc-record`) and its pure parts:
what it holds of each topic, what the stamps say it missed, and the bag on disk."""
