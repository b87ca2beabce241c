# SPDX-License-Identifier: Apache-2.0
"""A client for jouled's control socket (JSON lines), for scripts and notebooks.

    import joule
    with joule.Client() as j:                      # $JOULE_SOCKET, else /run/joule/jouled.sock
        print(j.status()["axes"][0]["position_rad"])
        records = j.move({"lift": 1.0}, duration=2)   # waits; a record per axis
        print(records[0]["measured_copper_j"], records[0]["predicted_copper_j"])
        for event in j.watch(period_ms=200):       # status snapshots and events, until jouled stops
            ...

Every failure is an exception: `ConnectionFailed` (jouled cannot be reached: not running, or the
socket is for a group you are not in), `Refused` (jouled said no, with its reason), `MoveFailed`
(the move was accepted and did not complete: stopped, faulted, replaced), `Timeout` and
`Disconnected` (jouled went away). All are `JouleError`s, and carry jouled's answer in `.reply`.
The standard library only; Python 3.9 and later."""

import grp
import json
import math
import os
import socket as _socket
import stat
import time

__all__ = ["Client", "JouleError", "ConnectionFailed", "Refused", "MoveFailed", "Timeout", "Disconnected",
           "DEFAULT_SOCKET", "__version__"]
__version__ = "0.1.0"

DEFAULT_SOCKET = "/run/joule/jouled.sock"
_MAX_LINE = 64 * 1024 * 1024  # a status or energy answer is far smaller; more is not jouled talking


class JouleError(Exception):
    """What went wrong, in jouled's words where it gave them; `reply` is its answer (or None)."""

    def __init__(self, message, reply=None):
        super().__init__(message)
        self.reply = reply


class ConnectionFailed(JouleError):
    """jouled cannot be reached at the socket (the message says why and what to do)."""


class Refused(JouleError):
    """jouled refused the request (bad input, an axis that cannot move, an infeasible move)."""

    @property
    def minimum_duration_s(self):
        """For a move that is too short: the shortest feasible duration, in s (else None)."""
        return (self.reply or {}).get("minimum_duration_s")


class MoveFailed(JouleError):
    """An accepted move that did not complete; `records` has each axis's result and reason."""

    @property
    def records(self):
        return (self.reply or {}).get("records", [])


class Timeout(JouleError):
    """No answer from jouled in time."""


class Disconnected(JouleError):
    """jouled closed the connection (it stopped or restarted)."""


def _connect(path, timeout):
    s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(path)
    except PermissionError as e:
        s.close()
        try:
            group = grp.getgrgid(os.stat(path).st_gid).gr_name
        except (OSError, KeyError):
            group = "its group"
        raise ConnectionFailed(f"cannot reach jouled at {path} ({e.strerror}): the socket is for group '{group}' "
                               f"(control.group); add yourself with: sudo usermod -aG {group} $USER "
                               "(then log in again)") from None
    except OSError as e:
        s.close()
        hint = "is it running (systemctl status jouled)? socket= or $JOULE_SOCKET name another"
        if os.path.exists(path) and not stat.S_ISSOCK(os.stat(path).st_mode):
            hint = "that path is not a socket"
        raise ConnectionFailed(f"cannot reach jouled at {path} ({e.strerror or e}): {hint}") from None
    return s


class _Lines:
    """JSON objects from a socket, one per line; lines that are not JSON objects are skipped."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = b""

    def next(self, deadline):
        while True:
            nl = self.buffer.find(b"\n")
            if nl >= 0:
                line, self.buffer = self.buffer[:nl], self.buffer[nl + 1:]
                try:
                    value = json.loads(line)
                except ValueError:
                    continue
                if isinstance(value, dict):
                    return value
                continue
            if len(self.buffer) > _MAX_LINE:
                raise JouleError(f"a line of more than {_MAX_LINE} bytes from the socket: not jouled")
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise Timeout("no answer from jouled in time")
            self.sock.settimeout(left)
            try:
                chunk = self.sock.recv(65536)
            except _socket.timeout:
                raise Timeout("no answer from jouled in time") from None
            except OSError as e:
                raise Disconnected(f"the connection to jouled failed: {e}") from None
            if not chunk:
                raise Disconnected("jouled went away (it stopped, or restarted)")
            self.buffer += chunk


def _number(name, value, low=None, high=None, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}: {value!r} is not a finite number")
    if positive and value <= 0:
        raise ValueError(f"{name}: {value} is not above 0")
    if low is not None and value < low or high is not None and value > high:
        raise ValueError(f"{name}: {value} is outside {low}..{high}")
    return value


class Client:
    """One connection to jouled. Not for several threads at once: give each thread its own."""

    def __init__(self, socket=None, timeout=10.0):
        """`socket`: the control socket's path ($JOULE_SOCKET, else /run/joule/jouled.sock).
        `timeout`: s to wait for an answer, on top of a move's own duration."""
        self.path = socket or os.environ.get("JOULE_SOCKET") or DEFAULT_SOCKET
        self.timeout = _number("timeout", timeout, positive=True)
        self._sock = _connect(self.path, self.timeout)
        self._lines = _Lines(self._sock)
        self._id = 0

    def close(self):
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the protocol ------------------------------------------------------------------------

    def _send(self, request):
        if self._sock is None:
            raise JouleError("this client is closed")
        self._id += 1
        request = dict(request, id=self._id)
        try:
            self._sock.sendall((json.dumps(request, allow_nan=False) + "\n").encode())
        except OSError as e:
            raise Disconnected(f"cannot send to jouled: {e}") from None
        return self._id

    def _answer(self, ident, deadline, accepted=None):
        """The answer to request `ident`; an `accepted` answer goes to the callback, and the wait
        grows by the duration it announces."""
        while True:
            a = self._lines.next(deadline)
            if a.get("id") != ident:
                continue  # an event, or the answer to a request given up on
            if a.get("accepted"):
                if isinstance(a.get("duration_s"), (int, float)) and deadline is not None:
                    deadline += a["duration_s"]
                if accepted is not None:
                    accepted(a)
                continue
            return a

    def request(self, cmd, extra_wait_s=0.0, accepted=None, **fields):
        """Any command of the protocol (see the README's control socket table): its answer, or
        `Refused` with jouled's reason when the answer is not ok."""
        ident = self._send(dict(fields, cmd=cmd))
        a = self._answer(ident, time.monotonic() + self.timeout + extra_wait_s, accepted)
        if not a.get("ok", True):
            if "records" in a and "error" not in a:
                raise MoveFailed(_move_failure(a), a)
            raise Refused(a.get("error") or "jouled refused without a reason", a)
        return a

    # -- commands ----------------------------------------------------------------------------

    def status(self):
        """The cycle's statistics and every axis: state, NMT, phase, position_rad, velocity_rad_s,
        current_a, ..."""
        return self.request("status")

    def axes(self):
        """{axis name: its status} from `status()`."""
        return {a["axis"]: a for a in self.status().get("axes", [])}

    def move(self, targets, duration=None, deadline=None, profile=None, timing=None, limits=None, relative=False,
             wait=True, on_plan=None, replace=False):
        """Move axes to `targets` ({axis: rad}, or the distance with `relative=True`) in `duration` s
        (None: the axis's default; "auto": the energy-optimal duration, with `deadline` s as its
        bound). `profile`: parabolic, trapezoid, quadratic-spline, s-curve, as-curve, optimal;
        `timing`: "optimal", "paper" or {"x1", "x2", "r2"}; `limits`: {velocity, acceleration,
        jerk} tighter than the axis's. `replace=True` retargets: an axis that moves is taken over
        where it is (position, velocity and acceleration continuous) with an optimal plan, and the
        replaced move's records end "replaced".

        With `wait` (the default) it returns the records of the finished move, one per axis
        (predicted and measured energy, result), and raises `MoveFailed` if any axis did not
        complete; `on_plan` gets the plan when jouled accepts the move. Without `wait` it returns
        the plan as soon as jouled has accepted it."""
        if not isinstance(targets, dict) or not targets:
            raise ValueError("targets: give {axis: rad}, at least one axis")
        req = {"targets": {str(k): _number(f"targets.{k}", v) for k, v in targets.items()}, "wait": bool(wait)}
        if relative:
            req["relative"] = True
        if replace:
            req["replace"] = True
        extra = 0.0
        if duration == "auto":
            req["duration"] = "auto"
        elif duration is not None:
            req["duration"] = _number("duration", duration, positive=True)
            extra += duration
        if deadline is not None:
            req["deadline"] = _number("deadline", deadline, positive=True)
            extra += deadline
        if profile is not None:
            req["profile"] = str(profile)
        if timing is not None:
            req["timing"] = timing
        if limits is not None:
            req["limits"] = {str(k): _number(f"limits.{k}", v, positive=True) for k, v in limits.items()}
        a = self.request("move", extra_wait_s=extra, accepted=on_plan, **req)
        return a.get("records", []) if wait else a

    def move_through(self, waypoints, duration=None, relative=False, limits=None, wait=True, on_plan=None):
        """Move through waypoints: [(at_s, {axis: rad}), ...], the last one the end, every axis of the
        move in each (at_s None on all of them, and a `duration`: the times chosen for the least
        copper, one axis). Each axis passes each waypoint at its time with the velocity that costs
        least, from rest to rest; the records are one per axis, `timing` "waypoints"."""
        if not isinstance(waypoints, (list, tuple)) or not waypoints:
            raise ValueError("waypoints: give [(at_s, {axis: rad}), ...], at least one")
        points = []
        for i, w in enumerate(waypoints):
            if not isinstance(w, (list, tuple)) or len(w) != 2 or not isinstance(w[1], dict) or not w[1]:
                raise ValueError(f"waypoint {i + 1}: give (at_s, {{axis: rad}})")
            p = {"targets": {str(k): _number(f"waypoint {i + 1}.{k}", v) for k, v in w[1].items()}}
            if w[0] is not None:
                p["at_s"] = _number(f"waypoint {i + 1}.at_s", w[0], positive=True)
            points.append(p)
        req = {"waypoints": points, "wait": bool(wait)}
        if relative:
            req["relative"] = True
        if duration is not None:
            req["duration"] = _number("duration", duration, positive=True)
        if limits is not None:
            req["limits"] = {str(k): _number(f"limits.{k}", v, positive=True) for k, v in limits.items()}
        extra = max([p.get("at_s", 0.0) for p in points] + [duration or 0.0])
        a = self.request("move", extra_wait_s=extra, accepted=on_plan, **req)
        return a.get("records", []) if wait else a

    def velocity(self, velocities, timeout_ms=None):
        """A velocity command ({axis: rad/s}): each axis changes to its velocity from where it is
        (least copper, jerk-limited) and keeps it; with no new command within `timeout_ms` (or the
        axis's velocity_commands.timeout_ms) it ramps to rest. Send it again, at 10-50 Hz as a
        navigation stack does, to keep going. The jog's record ends when it rests."""
        if not isinstance(velocities, dict) or not velocities:
            raise ValueError("velocities: give {axis: rad/s}, at least one axis")
        req = {"velocities": {str(k): _number(f"velocities.{k}", v) for k, v in velocities.items()}}
        if timeout_ms is not None:
            req["timeout_ms"] = int(_number("timeout_ms", timeout_ms, 1, 60000))
        return self.request("velocity", **req)

    def stop(self, *axes):
        """Ramp the axes (all by default) to rest; a move they were in ends `stopped`."""
        return self.request("stop", **({"axes": list(axes)} if axes else {}))

    def enable(self, *axes):
        return self.request("enable", **({"axes": list(axes)} if axes else {}))

    def disable(self, *axes):
        return self.request("disable", **({"axes": list(axes)} if axes else {}))

    def fault_reset(self, *axes):
        return self.request("fault-reset", **({"axes": list(axes)} if axes else {}))

    def energy(self, last=None):
        """The last moves' records (`moves`) and the energy since start per axis (`since_start`)."""
        if last is not None:
            if isinstance(last, bool) or not isinstance(last, int) or last < 0:
                raise ValueError(f"last: {last!r} is not a count")
            return self.request("energy", last=last)
        return self.request("energy")

    def sdo_read(self, node, index, sub, type="u32"):
        """An object of a drive, read over SDO (jouled's own SDO client)."""
        return self.request("sdo-read", node=node, index=_hex(index), sub=sub, type=type)["value"]

    def sdo_write(self, node, index, sub, type, value):
        return self.request("sdo-write", node=node, index=_hex(index), sub=sub, type=type, value=value)

    def watch(self, period_ms=200, timeout=None):
        """Status snapshots (`event` "status") every `period_ms`, and every event as it happens
        (move, fault, emcy, heartbeat-lost, ...), as an iterator of dicts, on a connection of its
        own. It raises `Disconnected` when jouled goes away; with `timeout` (s) it ends there.
        Breaking out of the loop (or closing the iterator) closes the connection."""
        period_ms = int(_number("period_ms", period_ms, 1, 60000))
        end = None if timeout is None else time.monotonic() + _number("timeout", timeout, positive=True)
        sock = _connect(self.path, self.timeout)
        try:
            lines = _Lines(sock)
            sock.sendall((json.dumps({"cmd": "watch", "period_ms": period_ms, "id": 1}) + "\n").encode())
            first = lines.next(time.monotonic() + self.timeout)
            while first.get("id") != 1:
                first = lines.next(time.monotonic() + self.timeout)
            if not first.get("ok", True):
                raise Refused(first.get("error") or "jouled refused the watch", first)
            while True:
                try:
                    # A status comes every period: ten periods without one is a jouled that hangs.
                    wait = self.timeout + 10 * period_ms / 1000.0
                    deadline = time.monotonic() + wait if end is None else min(end, time.monotonic() + wait)
                    event = lines.next(deadline)
                except Timeout:
                    if end is not None and time.monotonic() >= end:
                        return
                    raise
                if "event" in event:
                    yield event
        finally:
            sock.close()


def _hex(index):
    return f"0x{index:04X}" if isinstance(index, int) else str(index)


def _move_failure(a):
    parts = []
    for r in a.get("records", []):
        if isinstance(r, dict) and r.get("result") != "completed":
            why = f" ({r['reason']})" if r.get("reason") else ""
            parts.append(f"axis '{r.get('axis', '?')}' {r.get('result', 'ended')}{why}")
    return f"move {a.get('move', '?')} did not complete: " + ("; ".join(parts) or "jouled gave no reason")
