#!/usr/bin/env bash
# Packet capture proof of the loopback-only DDS profile: captures every non-loopback
# interface while the graph runs a short scenario, and prints what left the loopback.
# Needs root and tcpdump (apt-get install tcpdump). Run it after changing config/dds/.
#   bash bench/check_dds_capture.sh [seconds]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/ros_ws/env.sh"
secs="${1:-20}"
out="$(mktemp -d)"
ifaces=$(ip -o link show | awk -F': ' '{print $2}' | cut -d@ -f1 | grep -v '^lo$' || true)
pids=()
for i in $ifaces; do
  # DDS is UDP (RTPS) plus IGMP for multicast joins; DNS is left out.
  tcpdump -i "$i" -n -w "$out/$i.pcap" 'igmp or (udp and not port 53)' >/dev/null 2>&1 & pids+=($!)
done
# Loopback too, as the control: the capture must see the graph's RTPS traffic there.
tcpdump -i lo -n -w "$out/lo.pcap" 'udp' >/dev/null 2>&1 & pids+=($!)
sleep 1
# The full graph with the recorder, for `secs` seconds (SIGINT stops it cleanly).
timeout -s INT "$secs" ros_ws/install/exo_control/lib/exo_control/bringup \
  --run-dir "$out/run" --no-analyze --domain-id "${ROS_DOMAIN_ID:-77}" >"$out/bringup.log" 2>&1 || true
grep -c "every node is up" "$out/bringup.log" >/dev/null || { echo "the graph did not come up: $out/bringup.log"; exit 1; }
sleep 1
kill "${pids[@]}" 2>/dev/null || true
wait 2>/dev/null || true
total=0
for i in $ifaces; do
  n=$(tcpdump -r "$out/$i.pcap" -n 2>/dev/null | grep -c . || true)
  echo "interface $i: $n packets"
  { tcpdump -r "$out/$i.pcap" -n 2>/dev/null || true; } | head -5
  total=$((total + n))
done
lo_n=$(tcpdump -r "$out/lo.pcap" -n 2>/dev/null | grep -c . || true)
echo "loopback (control): $lo_n UDP packets"
echo "bringup log: $out/bringup.log"
if [[ $total -eq 0 ]]; then echo "OK: nothing left the loopback"; else echo "FAIL: $total packets off loopback"; exit 1; fi
