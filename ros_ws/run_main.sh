#!/usr/bin/env bash
# README's main command: set up the workspace (cached), bring up the full graph in
# simulation (lockstep), play a scenario, record the bag and analyse it. Output goes to
# runs/<name>/ (bag/, report/, logs/), whose path is printed at the end.
#   bash ros_ws/run_main.sh [bringup args...]   e.g. --scenario walk --name my-walk
# Defaults: --robot sle_paper --scenario paper_step --control-mode lockstep
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/env.sh"
cd "$(dirname "$WS")"
exec ros_ws/install/exo_control/lib/exo_control/bringup "$@"
