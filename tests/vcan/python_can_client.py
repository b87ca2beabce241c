#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""An independent client for joule-vdrive: python-can on raw frames, no joule code.

Checks the boot-up after an NMT reset, an expedited SDO upload of 0x1000, an SDO download of
0x1017 and the heartbeat it turns on, and NMT start seen in that heartbeat. Then a third-party
master that leaves 0x60C2 at its default (1 ms) and sends SYNC every 20 ms: enabled in CSP by SDO,
40 targets ramping 2000 increments, then 0.5 s at rest; the drive follows at the interval it
measures and ends on the last target, with no fault.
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


def sdo_write(index, sub, value, size):
    command = {1: 0x2F, 2: 0x2B, 4: 0x23}[size]
    data = [command, index & 0xFF, index >> 8, sub] + list(value.to_bytes(4, "little", signed=value < 0))
    send(0x600 + node, data)
    m = expect(0x580 + node, predicate=lambda m: m.data[1] == index & 0xFF and m.data[2] == index >> 8)
    assert m.data[0] == 0x60, f"0x{index:04X}:{sub} refused: {m.data.hex()}"


def sdo_read(index, sub, signed=False):
    send(0x600 + node, [0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0])
    m = expect(0x580 + node, predicate=lambda m: m.data[1] == index & 0xFF and m.data[2] == index >> 8)
    assert m.data[0] & 0xE3 == 0x43 or m.data[0] & 0xE3 == 0x4B or m.data[0] & 0xE3 == 0x4F, m.data.hex()
    return int.from_bytes(m.data[4:8], "little", signed=signed)


def sync():
    send(0x080, [])


sdo_write(0x6060, 0, 8, 1)  # CSP; 0x60C2 stays at its default
period = 0.02
for cw in (0x06, 0x07, 0x0F):
    sdo_write(0x6040, 0, cw, 2)
    sync()
    time.sleep(period)
statusword = sdo_read(0x6041, 0)
assert statusword & 0x6F == 0x27, f"not Operation Enabled: 0x{statusword:04X}"
start = sdo_read(0x6064, 0, signed=True)
next_sync = time.monotonic()
speeds = []
for k in range(1, 41 + 25):  # 40 targets, then 25 SYNC periods (0.5 s) at the last
    sdo_write(0x607A, 0, start + 50 * min(k, 40), 4)
    next_sync += period
    time.sleep(max(0.0, next_sync - time.monotonic()))
    sync()
    if 10 <= k <= 30:  # mid-ramp, somewhere inside a period: the motion between the targets
        speeds.append(sdo_read(0x606C, 0, signed=True))
position = sdo_read(0x6064, 0, signed=True)
statusword = sdo_read(0x6041, 0)
print(f"0x60C2 at its default, SYNC every 20 ms: 0x6064 = {position - start} of 2000 increments, "
      f"statusword 0x{statusword:04X}")
assert statusword & 0x08 == 0, f"the drive faulted: 0x{statusword:04X}"
# 50 increments per 20 ms is 2500 inc/s. A drive that took 0x60C2's 1 ms for each target would
# jump to it and wait for the rest of the period: read at the same moment of each period, its
# speed is then off the mean (vdrive_unit_tests checks that SYNC by SYNC; here, a wide band).
speeds.sort()
median = speeds[len(speeds) // 2]
print(f"0x606C mid-ramp: median {median} inc/s (2500 expected), from {speeds[0]} to {speeds[-1]}")
assert 1500 <= median <= 3500, f"the drive did not follow at the SYNC interval: median 0x606C {median} inc/s"
assert abs(position - start - 2000) <= 3, f"0x6064 ended {position - start} increments from the start, not 2000"
bus.shutdown()
print("PASS")
