"""The console scripts of [project.scripts], `pidoc_ros.entry_points:pidoc_sim` and the rest:
each imports its module only once the start-up guard is in place (`launcher`), so that
Ctrl-C while torch or rclpy loads is one line and exit code 130."""
from pidoc_ros.lifecycle import launcher

MODULES = {
    "pidoc_sim": "pidoc_ros.nodes.sim.node", "pidoc_node": "pidoc_ros.nodes.trainer.node",
    "pidoc_monitor": "pidoc_ros.nodes.monitor.node",
    "pidoc_controller": "pidoc_ros.nodes.controller.node",
    "pidoc_compare": "pidoc_ros.cli.compare", "pidoc_demo": "pidoc_ros.cli.demo",
    "pidoc_hosts": "pidoc_ros.cli.hosts", "pidoc_echo": "pidoc_ros.cli.echo",
    "pidoc_train": "pidoc_ros.cli.train", "pidoc_reproduce": "pidoc_ros.cli.reproduce",
    "pidoc_record": "pidoc_ros.nodes.recorder.node", "pidoc_identify": "pidoc_ros.cli.identify",
}


def __getattr__(name: str):
    """The script's function, as its `from pidoc_ros.entry_points import NAME` asks."""
    if name not in MODULES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return launcher(MODULES[name])
