"""How the commands print numbers in their tables."""
from __future__ import annotations

import math


def cell(value, spec: str) -> str:
    """`value` formatted by `spec`; "-" for a figure that is missing or not a number."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)
