"""The model's mu in a controller's laws: the `mu_model` parameter, or pidoc's latest estimate
of `mu_source` (an estimator's name) that passed `model_problem`.
"""
from __future__ import annotations

from collections import deque

from pidoc_ros.core.control import model_problem

PARAMETER = "parameter"              # mu_source: the mu_model parameter, whatever pidoc says
NO_WINDOW = -1                       # model_window: the parameter in use, or no frame_id
SEEN_KEPT = 64                       # (mu, window) pairs remembered per source, to skip repeats


class ModelChoice:
    """The mu in force, and where it came from. Every estimate of either source that passes
    is kept, so that switching `source` at run time takes effect at once; only those of the
    source in use are counted (updates, rejected)."""

    def __init__(self, source: str, parameter: float, limit: float):
        self.source, self.parameter, self.limit = source, parameter, limit
        self._estimates: dict[str, tuple[float, int]] = {}          # source -> (mu, window)
        # the (mu, window) pairs read of each source lately, taken or not
        self._seen: dict[str, deque[tuple[float | str, int]]] = {}
        self.updates = self.rejected = 0

    @property
    def estimate(self) -> tuple[float, int] | None:
        """(mu, window) of the latest estimate of the source accepted; None: the parameter."""
        return self._estimates.get(self.source)

    @property
    def mu(self) -> float:
        estimate = self.estimate
        return self.parameter if estimate is None else estimate[0]

    @property
    def window(self) -> int:
        estimate = self.estimate
        return NO_WINDOW if estimate is None else estimate[1]

    def __str__(self) -> str:
        """"1.4987 (pinn, window 2)", or "1 (parameter)"."""
        estimate = self.estimate
        if estimate is None:
            return f"{self.parameter:g} (parameter)"
        return f"{estimate[0]:g} ({self.source}, window {estimate[1]})"

    def set(self, source: str, parameter: float, limit: float, changed: set[str]) -> str | None:
        """Take the parameters as a set left them (`changed`: the names set); what to log of
        it, None when it touched nothing of the model."""
        before = self.mu
        self.source, self.parameter, self.limit = source, parameter, limit
        if "mu_source" in changed or self.mu != before:
            switched = f"mu_source {source}: " if "mu_source" in changed else ""
            return f"{switched}mu_model {before:g} -> {self}"
        if "mu_model" in changed and self.estimate is not None:
            return (f"mu_model parameter set to {parameter:g}: not in use while mu_source = "
                    f"{source}; mu_model stays {self}")
        return None

    def keep_estimates(self, estimates: dict[str, float | str | None], written: str,
             window: int | None) -> tuple[str | None, str | None]:
        """Keep each source's estimate of a window that passes (`estimates`: source -> mu, why
        there is none, or None where the message does not carry it; `written`: the text of the
        source in use's); what to log of the source in use's, as info (taken) or as a warning
        (refused), both counted. A window's estimate that came already (pidoc sends each
        window again as more estimators finish) is not taken twice, even when it comes again after
        a later window's (a slow network's message of window k after the baselines' of k + 1),
        which would otherwise undo the later estimate."""
        window = NO_WINDOW if window is None else window
        before, taken, refused = self.mu, None, None
        for source, mu in estimates.items():
            seen = self._seen.setdefault(source, deque(maxlen=SEEN_KEPT))
            if mu is None or (mu, window) in seen:
                continue
            seen.append((mu, window))
            problem = mu if isinstance(mu, str) else model_problem(mu, self.limit)
            if problem is None:
                self._estimates[source] = (mu, window)
            if source != self.source:
                continue
            if problem is None:
                self.updates += 1
                taken = f"mu_model {before:g} -> {self}"
            else:
                self.rejected += 1
                refused = (f"refused the {source} estimate {written!r} of window {window}: "
                           f"{problem}; mu_model stays {self} ({self.rejected} refused in all)")
        return taken, refused
