"""The monitor's input status (`pidoc_monitor: input`): what it received and dropped, and a
level that warns of what is new."""
from __future__ import annotations

from pidoc_ros.nodes.monitor.pairing import WindowPairs
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory

DROPS = ("samples", "truth samples", "commands", "trajectories")    # `drops`, in their order


def input_values(plant: PlantHistory, truth: PlantHistory, references: ReferenceHistory,
                 windows: WindowPairs, reports: int, writer=None) -> dict:
    """The status's values; with a report writer (its counts `written` and `failures`),
    what it wrote."""
    dropped = plant.dropped
    commands_dropped = references.dropped
    rejected = windows.refused
    return {"samples_received": plant.received,
            "samples_accepted": plant.accepted,
            "samples_dropped": sum(dropped.values()),
            **{f"dropped_{reason}": count for reason, count in sorted(dropped.items())},
            "samples_missing": plant.timeline.missing,
            "samples_pending": plant.timeline.pending,
            "buffer_restarts": plant.timeline.restarts,
            "truth_received": truth.received,
            "truth_dropped": sum(truth.dropped.values()),
            "truth_pending": truth.timeline.pending,
            "commands_received": references.received,
            "commands_dropped": sum(commands_dropped.values()),
            **{f"commands_dropped_{reason}": count
               for reason, count in sorted(commands_dropped.items())},
            "commands_pending": references.timeline.pending,
            "trajectories_received": windows.received,
            "trajectories_rejected": sum(rejected.values()),
            **{f"trajectories_rejected_{reason}": count
               for reason, count in sorted(rejected.items())},
            "trajectories_unpaired_dropped": windows.unpaired_dropped,
            "windows_waiting": windows.waiting, "reports": reports,
            **({} if writer is None else {"reports_written": writer.written,
                                          "reports_unwritten": writer.failures})}


def drops(values: dict) -> tuple[int, ...]:
    """What was dropped in all, of each of DROPS."""
    return (values["samples_dropped"], values["truth_dropped"], values["commands_dropped"],
            values["trajectories_rejected"] + values["trajectories_unpaired_dropped"])


def input_level(new: tuple[int, ...]) -> tuple[str, str]:
    """WARN while something was dropped since the last status (`new`: the rise of each of
    DROPS), naming what."""
    if not any(new):
        return "OK", "receiving"
    return "WARN", ", ".join(f"{count} {what} dropped" for count, what in zip(new, DROPS)
                             if count)
