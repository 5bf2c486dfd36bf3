"""The monitor's input status: every count under its key, and a level that warns of what
was dropped since the last status."""
import math

from pidoc_ros.nodes.monitor.monitor_input import drops, input_level, input_values
from pidoc_ros.nodes.monitor.pairing import WindowPairs
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.online.samples import Sample


class Writer:
    written, failures = 4, 1


def test_the_counts_come_under_their_keys_with_each_reason_apart():
    plant, truth, references = PlantHistory(kept=10), PlantHistory(kept=10), ReferenceHistory(10)
    plant.add_sample(Sample(0.0, 0.0, 0.0, 0.0))
    plant.add_sample("not_finite")
    references.add_reference("no_joint")
    references.add_reference(Sample(0.0, math.nan, math.nan, math.nan))
    windows = WindowPairs(limit=3, wait_s=5.0)
    windows.add_trajectory("control", 0.0, None, "no_points", plant, now=0.0)
    values = input_values(plant, truth, references, windows, reports=2)
    assert values == {
        "samples_received": 2, "samples_accepted": 1, "samples_dropped": 1,
        "dropped_not_finite": 1, "samples_missing": 0, "samples_pending": 0,
        "buffer_restarts": 0, "truth_received": 0, "truth_dropped": 0, "truth_pending": 0,
        "commands_received": 2, "commands_dropped": 1, "commands_dropped_no_joint": 1,
        "commands_pending": 0, "trajectories_received": 0, "trajectories_rejected": 1,
        "trajectories_rejected_no_points": 1, "trajectories_unpaired_dropped": 0,
        "windows_waiting": 0, "reports": 2}
    assert drops(values) == (1, 0, 1, 1)
    written = input_values(plant, truth, references, windows, 2, Writer())
    assert (written["reports_written"], written["reports_unwritten"]) == (4, 1)


def test_the_level_warns_of_what_is_new_and_names_it():
    assert input_level((0, 0, 0, 0)) == ("OK", "receiving")
    assert input_level((3, 0, 0, 2)) == ("WARN", "3 samples dropped, 2 trajectories dropped")
    assert input_level((0, 1, 1, 0)) == ("WARN", "1 truth samples dropped, 1 commands dropped")
