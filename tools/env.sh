# Source this (bash) to get the workspace environment: ROS (apt or wheels),
# the venv and the colcon overlay.
_ws_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ -f /opt/ros/jazzy/setup.bash ]; then . /opt/ros/jazzy/setup.bash; fi
. "$_ws_root/.venv/bin/activate"
. "$_ws_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
unset _ws_root
