#!/usr/bin/env python3
"""The multi-node demo; the same as `pidoc-demo` (run it with the venv's python)."""
import sys

from pidoc_ros.cli.demo import main

if __name__ == "__main__":
    sys.exit(main())
