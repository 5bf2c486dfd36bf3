from pidoc_ros.cli.progress import TrainingProgress, training_line

TRAINING = {"state": "training", "training_window": 0.0, "training_iteration": 412.0,
            "training_loss": 812.345678, "buffered": 1500.0, "windows_filled": 1.0}


def test_the_line_names_the_window_in_training_and_the_one_filling():
    assert training_line(TRAINING, 3000) == (
        "  pidoc: window 0 training: iteration 412, loss 812.35; "
        "window 1 filling: 1500 / 3000 samples")


def test_a_buffering_pidoc_says_how_far_its_window_is():
    status = {"state": "buffering", "buffered": 20.0, "windows_filled": 0.0}
    assert training_line(status, 3000) == "  pidoc: window 0 filling: 20 / 3000 samples"


def test_nothing_is_said_of_an_idle_pidoc():
    assert training_line({"state": "buffering", "buffered": 0.0, "windows_filled": 2.0},
                         3000) is None


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_lines_come_at_most_once_a_period_and_only_when_something_moved():
    clock, lines = Clock(), []
    progress = TrainingProgress(3000, lines.append, period_s=3.0, clock=clock)
    progress.update(TRAINING)
    clock.now = 1.0
    progress.update({**TRAINING, "training_iteration": 500.0})      # too soon
    clock.now = 4.0
    progress.update(TRAINING)                                       # as printed: nothing new
    progress.update({**TRAINING, "training_iteration": 600.0})
    assert [line.split(", loss")[0][-3:] for line in lines] == ["412", "600"]
