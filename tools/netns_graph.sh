#!/usr/bin/env bash
# The graph split over "hosts" = network namespaces on one bridge (root only):
#   gait_host: detectors + fusion (+ whatever you run with `ip netns exec gait_host`)
#   lidar_host<k>: one data source each (replay of one sensor's scans)
#   tools/netns_graph.sh up [N]    # bridge br-gait 10.77.0.0/24, N driver hosts (default 3)
#   tools/netns_graph.sh down
# DDS: same ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast discovery on the
# bridge), FASTRTPS_DEFAULT_PROFILES_FILE=config/fastdds_udp_only.xml (no shared memory).
set -euo pipefail
cmd=${1:-up}; n=${2:-3}; BR=br-gait
hosts() { echo gait_host; for k in $(seq 1 "$n"); do echo "lidar_host$k"; done; }
case "$cmd" in
  up)
    ip link add "$BR" type bridge 2>/dev/null || true
    ip link set "$BR" up
    i=1
    for h in $(hosts); do
      ip netns add "$h"
      ip link add "veth-$i" type veth peer name eth0 netns "$h"
      ip link set "veth-$i" master "$BR" up
      ip -n "$h" addr add "10.77.0.$((i + 1))/24" dev eth0
      ip -n "$h" link set eth0 up
      ip -n "$h" link set lo up
      ip -n "$h" route add 224.0.0.0/4 dev eth0      # DDS discovery multicast
      echo "$h 10.77.0.$((i + 1))"
      i=$((i + 1))
    done ;;
  down)
    for h in $(hosts); do ip netns del "$h" 2>/dev/null || true; done
    ip link del "$BR" 2>/dev/null || true ;;
  *) echo "usage: $0 up|down [N]" >&2; exit 2 ;;
esac
