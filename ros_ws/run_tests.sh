#!/usr/bin/env bash
# README's test command: set up the workspace (cached), then lint, type-check and run
# every test (unit tests of the ROS-free cores, integration tests of the real nodes over
# the loopback-only DDS profile, each run on its own ROS_DOMAIN_ID).
#   bash ros_ws/run_tests.sh [pytest args...]
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(dirname "$WS")"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/env.sh"
cd "$ROOT"

echo "== ruff"
ruff check src test bench tools
echo "== mypy (ROS-free cores, strict)"
mypy $(cat "$ROOT/.mypy-core" | grep -v '^#')
echo "== pytest"
set +e
python -m pytest -q -p no:cacheprovider "$@"
rc=$?
set -e
if [[ $rc -eq 5 ]]; then
  echo "pytest collected no test" >&2
  exit 0
fi
exit $rc
