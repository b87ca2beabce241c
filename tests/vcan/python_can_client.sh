#!/bin/bash
# SPDX-License-Identifier: Apache-2.0
# Runs joule-vdrive and the python-can client against it on vcan0 (under tests/harness/vcan-run).
set -u
VDRIVE=$1
SCRIPT=$(dirname "$0")/python_can_client.py
"$VDRIVE" --iface vcan0 --node 4 &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null' EXIT
sleep 0.5
/usr/bin/python3 "$SCRIPT" vcan0 4
