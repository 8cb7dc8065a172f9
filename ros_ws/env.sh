# Source this file (bash): the workspace's venv, its install space and the DDS environment.
#   source ros_ws/env.sh            loopback-only DDS (config/dds/loopback.env), the default
#   EXO_DDS=network source ros_ws/env.sh   to reach other machines (config/dds/network.env)
# ROS_DOMAIN_ID is left as the caller set it (tests pick their own).
_exo_ws="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
_exo_root="$(dirname "$_exo_ws")"
_exo_venv="${EXO_VENV:-$_exo_ws/.venv}"
if [[ ! -f "$_exo_ws/install/setup.bash" ]]; then
  echo "exo: $_exo_ws/install is missing; run ros_ws/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_exo_venv/bin/activate"
if [[ "${ROS_DISTRO:-}" != "jazzy" || ! -d /opt/ros/jazzy ]]; then
  export AMENT_PREFIX_PATH="$_exo_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
# colcon's setup.bash wants these unset-safe.
set +u
# shellcheck disable=SC1091
source "$_exo_ws/install/setup.bash"
_exo_env_file="$_exo_root/config/dds/${EXO_DDS:-loopback}.env"
if [[ ! -f "$_exo_env_file" ]]; then
  echo "exo: unknown EXO_DDS='${EXO_DDS:-}' (no $_exo_env_file)" >&2
  return 1 2>/dev/null || exit 1
fi
while IFS='=' read -r _k _v; do
  [[ -z "$_k" || "$_k" == \#* ]] && continue
  if [[ -z "$_v" ]]; then
    unset "$_k"
  elif [[ "$_v" == *.xml ]]; then
    export "$_k=$_exo_root/config/dds/$_v"
  else
    export "$_k=$_v"
  fi
done < "$_exo_env_file"
export ROS_HOME="${ROS_HOME:-$_exo_ws/log/ros_home}"
export EXO_ROOT="$_exo_root"
unset _exo_ws _exo_root _exo_venv _exo_env_file _k _v
