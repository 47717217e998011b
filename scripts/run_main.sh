#!/usr/bin/env bash
# The main job: the whole stack (pybullet_sim, vdc_controller, trajectory_node) in simulation on
# the seed paper's scenario, headless and in lockstep; writes results/<name>/ with metrics.json,
# a rosbag2 (MCAP) folder and the figures. Creates the environment first when it is missing.
# Extra arguments go to vdc_run_scenario, e.g.:  scripts/run_main.sh --controller-type pd
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
exec .venv/bin/vdc_run_scenario "$@"
