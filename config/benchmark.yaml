# The paper's benchmark for the three nodes, for --params-file (any ROS 2 node reads it):
#   pidoc-sim --ros-args --params-file config/benchmark.yaml
#   pidoc-node --ros-args --params-file config/benchmark.yaml
#   pidoc-monitor --ros-args --params-file config/benchmark.yaml
vdp_sim:
  ros__parameters:
    mu: 1.0
    x0: 1.0
    v0: 0.0
    dt: 0.010003334444814937    # 30 / 2999: the first 3000 samples are the paper's grid
    real_time_factor: 3.0
    noise: 0.0
pidoc:
  ros__parameters:
    amplitude: 2.0
    lam: 1.0
    layers: 6
    neurons: 30
    window: 3000
    hop: 3000
    reduction: sum
    x0: .nan
    seed: 0
    warm_start: true
pidoc_monitor:
  ros__parameters:
    rmse_warn: 0.25
    rmse_error: 1.0
