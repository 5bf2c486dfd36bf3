"""One setting: its default, what it means, and the rule its values keep.

Each setting is written once and read by every place that offers it: `PidocConfig` validates
with it, the nodes declare their ROS parameters from it (descriptions, ranges, `--help`), and
the command lines build their flags and help from it.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Setting:
    name: str
    default: Any
    help: str
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False              # lower itself excluded: > rather than >=
    choices: tuple[str, ...] | None = None
    allow_inf: bool = False               # +inf is a value with a meaning (lam = inf)
    allow_nan: bool = False               # nan is a value with a meaning (x0 = nan)
    read_only: bool = False               # fixed once a node has started

    def __post_init__(self):
        if self.problem(self.default) is not None:
            raise ValueError(f"{self.name}: the default {self.default!r} breaks its own rule")

    @property
    def kind(self) -> type:
        return type(self.default)

    def replace(self, **changes) -> Setting:
        return dataclasses.replace(self, **changes)

    def rule(self) -> str:
        """The rule in words, as the error messages and `--help` give it."""
        if self.kind is bool:
            return "true or false"
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        if self.kind is str:
            return "a string"
        if self.kind is int:
            text = "an integer"
        else:
            text = "a finite number" if not (self.allow_inf or self.allow_nan) else "a number"
        bounds = []
        if self.lower is not None:
            bounds.append(f"{'>' if self.lower_open else '>='} {self.lower:g}")
        if self.upper is not None:
            bounds.append(f"<= {self.upper:g}")
        text += (" " + " and ".join(bounds)) if bounds else ""
        extras = [word for word, allowed in (("inf", self.allow_inf), ("nan", self.allow_nan))
                  if allowed]
        return text + (" or " + " or ".join(extras) if extras else "")

    def problem(self, value) -> str | None:
        """Why `value` is refused ("must be ... (got ...)"), or None if it keeps the rule."""
        refusal = f"must be {self.rule()} (got {value!r})"
        if self.kind is bool:
            return None if isinstance(value, bool) else refusal
        if isinstance(value, bool):
            return refusal
        if self.kind is str:
            if not isinstance(value, str):
                return refusal
            return None if self.choices is None or value in self.choices else refusal
        if self.kind is int and not isinstance(value, numbers.Integral):
            return refusal
        if not isinstance(value, numbers.Real):
            return refusal
        if math.isnan(value):
            return None if self.allow_nan else refusal
        if math.isinf(value):
            return None if self.allow_inf and value > 0 else refusal
        if self.lower is not None and (value <= self.lower if self.lower_open
                                       else value < self.lower):
            return refusal
        if self.upper is not None and value > self.upper:
            return refusal
        return None
