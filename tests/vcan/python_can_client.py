#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""An independent client for joule-vdrive: python-can on raw frames, no joule code.

Checks the boot-up after an NMT reset, an expedited SDO upload of 0x1000, an SDO download of
0x1017 and the heartbeat it turns on, and NMT start seen in that heartbeat.
Usage: python_can_client.py IFACE NODE
"""
import sys
import time

import can

iface, node = sys.argv[1], int(sys.argv[2])
bus = can.Bus(interface="socketcan", channel=iface)


def expect(can_id, timeout=5.0, predicate=lambda m: True):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = bus.recv(timeout=0.1)
        if m is not None and m.arbitration_id == can_id and not m.is_remote_frame and predicate(m):
            return m
    sys.exit(f"FAIL: nothing on 0x{can_id:03X} within {timeout} s")


def send(can_id, data):
    bus.send(can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False))


send(0x000, [0x81, node])  # reset node: it boots again
expect(0x700 + node, predicate=lambda m: list(m.data) == [0x00])
print("boot-up seen")

send(0x600 + node, [0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0])
m = expect(0x580 + node)
assert list(m.data) == [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00], m.data.hex()
print("0x1000 =", m.data[4:8][::-1].hex())

send(0x600 + node, [0x2B, 0x17, 0x10, 0x00, 50, 0, 0, 0])  # heartbeat every 50 ms
m = expect(0x580 + node)
assert list(m.data)[:4] == [0x60, 0x17, 0x10, 0x00], m.data.hex()
expect(0x700 + node, predicate=lambda m: list(m.data) == [0x7F])
print("heartbeat pre-operational")

send(0x000, [0x01, node])
expect(0x700 + node, predicate=lambda m: list(m.data) == [0x05])
print("heartbeat operational after NMT start")
bus.shutdown()
print("PASS")
