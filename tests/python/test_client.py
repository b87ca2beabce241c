# SPDX-License-Identifier: Apache-2.0
"""The Python client (python/joule) against jouled on the simulated bus (config/sim.yaml, in a
temporary directory), and against fake servers for what jouled itself never does (silence,
garbage, a closed connection). Run by ctest as unit.python_client; JOULED names the binary."""
import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
import unittest

import joule

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
JOULED = os.environ.get("JOULED", os.path.join(ROOT, "build", "daemon", "jouled"))


def start_jouled(directory):
    with open(os.path.join(ROOT, "config", "sim.yaml")) as f:
        config = f.read().replace("/tmp/joule-sim", directory)
    path = os.path.join(directory, "sim.yaml")
    with open(path, "w") as f:
        f.write(config)
    with open(os.path.join(directory, "jouled.out"), "w") as log:
        proc = subprocess.Popen([JOULED, "--config", path], stdout=log, stderr=subprocess.STDOUT)
    sock = os.path.join(directory, "jouled.sock")
    end = time.monotonic() + 30
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"jouled exited with {proc.returncode}: " + open(log.name).read())
        try:
            with joule.Client(sock, timeout=2) as c:
                if all(a.get("enable") == "enabled" for a in c.status()["axes"]):
                    return proc, sock
        except joule.JouleError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError("jouled did not enable its axes within 30 s: " + open(log.name).read())


class AgainstJouled(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="joule-python-")
        cls.proc, cls.sock = start_jouled(cls.dir)

    @classmethod
    def tearDownClass(cls):
        if cls.proc.poll() is None:
            cls.proc.send_signal(signal.SIGTERM)
            cls.proc.wait(30)
        shutil.rmtree(cls.dir, ignore_errors=True)

    def client(self):
        return joule.Client(self.sock, timeout=10)

    def test_status_names_every_axis_with_finite_feedback(self):
        with self.client() as j:
            axes = j.axes()
        self.assertEqual(sorted(axes), ["left_wheel", "lift", "right_wheel"])
        for name, a in axes.items():
            self.assertEqual(a["enable"], "enabled", name)
            self.assertTrue(math.isfinite(a["position_rad"]), name)

    def test_a_move_waits_for_its_records_and_ends_where_it_was_sent(self):
        with self.client() as j:
            start = j.axes()["lift"]["position_rad"]
            target = 0.8 if start < 0.4 else 0.0
            plans = []
            records = j.move({"lift": target}, duration=3, profile="s-curve", on_plan=plans.append)
            self.assertEqual(len(plans), 1)
            self.assertEqual(plans[0]["axes"][0]["profile"], "s-curve")
            (r,) = records
            self.assertEqual((r["axis"], r["result"]), ("lift", "completed"))
            self.assertEqual(r["move"], plans[0]["move"])
            self.assertAlmostEqual(r["final_position_rad"], target, delta=1e-3)
            # The prediction and the measurement, as the README's figures: within a few percent here.
            self.assertGreater(r["predicted_copper_j"], 0)
            self.assertLess(abs(r["measured_copper_j"] / r["predicted_copper_j"] - 1), 0.1)
            self.assertAlmostEqual(j.axes()["lift"]["position_rad"], target, delta=1e-3)
            moves = j.energy(last=1)["moves"]
            self.assertEqual(moves[-1]["move"], r["move"])

    def test_a_relative_move_without_wait_returns_the_plan_at_once(self):
        with self.client() as j:
            plan = j.move({"left_wheel": 0.5, "right_wheel": -0.5}, duration="auto", relative=True, wait=False)
            self.assertEqual(sorted(a["axis"] for a in plan["axes"]), ["left_wheel", "right_wheel"])
            self.assertGreater(plan["duration_s"], 0)
            # Both ended: the next move of these axes is accepted once they rest.
            end = time.monotonic() + plan["duration_s"] + 10
            while any(j.axes()[a]["phase"] != "holding" for a in ("left_wheel", "right_wheel")):
                self.assertLess(time.monotonic(), end)
                time.sleep(0.05)

    def test_velocity_commands_jog_a_wheel_until_they_stop_coming(self):
        with self.client() as j:
            events = j.watch(period_ms=60000, timeout=20)
            answer = None
            for _ in range(25):  # 0.5 s of commands at 50 Hz
                a = j.velocity({"left_wheel": 2.0})
                answer = answer or a
                time.sleep(0.02)
            self.assertEqual(j.axes()["left_wheel"]["phase"], "jogging")
            move = answer["move"]
            for e in events:
                if e.get("event") == "move" and e.get("move") == move:
                    (r,) = e["records"]
                    break
            events.close()
            self.assertEqual((r["axis"], r["result"], r["reason"]), ("left_wheel", "stopped", "velocity command timed out"))
            self.assertGreater(r["measured_copper_j"], 0)
            with self.assertRaises(ValueError):
                j.velocity({"left_wheel": float("nan")})
            with self.assertRaises(joule.Refused):
                j.velocity({"left_wheel": 1e6})

    def test_a_retarget_takes_over_a_moving_axis(self):
        with self.client() as j:
            start = j.axes()["lift"]["position_rad"]
            first = j.move({"lift": 2.0 if start < 1.0 else 0.0}, duration=6, wait=False)
            time.sleep(1.0)
            records = j.move({"lift": start}, duration=6, replace=True)
            (r,) = records
            self.assertEqual((r["result"], r["timing"]), ("completed", "from-state"))
            old = [m for m in j.energy(last=5)["moves"] if m["move"] == first["move"]]
            self.assertEqual(old[0]["result"], "replaced")

    def test_waypoints_under_a_jerk_limit_run_and_a_refusal_gives_the_timing_that_fits(self):
        # The example robot's lift has a jerk limit (20 rad/s³): the path through the waypoints
        # ramps its acceleration at both ends. Too fast a timing is refused with the shortest that
        # fits the limits; that one runs, one record, timing "waypoints".
        with self.client() as j:
            start = j.axes()["lift"]["position_rad"]
            mid, end = (1.0, 0.4) if start < 1.5 else (start - 0.8, start - 0.4)
            with self.assertRaises(joule.Refused) as refused:
                j.move_through([(0.8, {"lift": mid}), (1.6, {"lift": end})])
            self.assertIn("waypoint", str(refused.exception))
            shortest = refused.exception.minimum_duration_s
            self.assertGreater(shortest, 1.6)
            scale = shortest * 1.001 / 1.6
            (r,) = j.move_through([(0.8 * scale, {"lift": mid}), (1.6 * scale, {"lift": end})])
            self.assertEqual((r["result"], r["timing"]), ("completed", "waypoints"))
            self.assertAlmostEqual(j.axes()["lift"]["position_rad"], end, delta=0.01)
            with self.assertRaises(ValueError):
                j.move_through([(0.8, {"lift": float("nan")})])
            with self.assertRaises(ValueError):
                j.move_through([])

    def test_a_stop_from_another_client_ends_the_wait_with_why(self):
        with self.client() as j, self.client() as other:
            start = j.axes()["lift"]["position_rad"]
            target = 2.0 if start < 1.0 else 0.0
            errors = []

            def mover():
                try:
                    j.move({"lift": target}, duration=6)
                except joule.JouleError as e:
                    errors.append(e)

            t = threading.Thread(target=mover)
            t.start()
            end = time.monotonic() + 10
            while other.axes()["lift"]["phase"] == "holding":
                self.assertLess(time.monotonic(), end)
                time.sleep(0.02)
            time.sleep(0.5)
            other.stop("lift")
            t.join(30)
            self.assertFalse(t.is_alive())
            self.assertEqual(len(errors), 1)
            e = errors[0]
            self.assertIsInstance(e, joule.MoveFailed)
            self.assertEqual(e.records[0]["result"], "stopped")
            self.assertIn("lift", str(e))
            self.assertIn("stopped", str(e))

    def test_refusals_carry_jouleds_reason(self):
        with self.client() as j:
            with self.assertRaises(joule.Refused) as e:
                j.move({"lift": 50.0}, duration=3)
            self.assertIn("position limits", str(e.exception))
            with self.assertRaises(joule.Refused) as e:
                j.move({"lift": 0.0 if j.axes()["lift"]["position_rad"] > 1.5 else 3.0}, duration=0.05)
            self.assertGreater(e.exception.minimum_duration_s, 0.05)
            with self.assertRaises(joule.Refused) as e:
                j.move({"nope": 1.0}, duration=1)
            self.assertIn("unknown axis 'nope'", str(e.exception))
            with self.assertRaises(joule.Refused):
                j.request("no-such-command")

    def test_bad_input_is_refused_before_it_is_sent(self):
        with self.client() as j:
            for bad in [{"lift": float("nan")}, {"lift": float("inf")}, {"lift": "1"}, {}, [1.0], {"lift": True}]:
                with self.assertRaises(ValueError, msg=repr(bad)):
                    j.move(bad, duration=1)
            for duration in [0, -1, float("nan"), "fast"]:
                with self.assertRaises(ValueError, msg=repr(duration)):
                    j.move({"lift": 1.0}, duration=duration)
            with self.assertRaises(ValueError):
                j.move({"lift": 1.0}, duration=2, limits={"jerk": -4})
            with self.assertRaises(ValueError):
                j.energy(last=-1)
            with self.assertRaises(ValueError):
                list(j.watch(period_ms=0))
            self.assertEqual(j.axes()["lift"]["enable"], "enabled")  # the connection lives on

    def test_watch_yields_status_and_the_moves_event(self):
        with self.client() as j:
            target = 0.3 if j.axes()["lift"]["position_rad"] > 0.6 else 0.9
            plan = j.move({"lift": target}, duration=2, wait=False)
            kinds, move_event = set(), None
            for e in j.watch(period_ms=50, timeout=15):
                kinds.add(e["event"])
                if e["event"] == "move" and e["move"] == plan["move"]:
                    move_event = e
                    break
            self.assertIn("status", kinds, move_event)
            self.assertIsNotNone(move_event)
            self.assertEqual(move_event["records"][0]["result"], "completed")

    def test_zz_watch_raises_when_jouled_goes_away(self):
        # Last (zz): it stops jouled.
        with self.client() as j:
            got = []
            with self.assertRaises(joule.Disconnected):
                for e in j.watch(period_ms=50):
                    got.append(e)
                    if len(got) == 3:
                        self.proc.send_signal(signal.SIGTERM)
        self.assertEqual(self.proc.wait(30), 0)
        self.assertGreaterEqual(len(got), 3)
        with self.assertRaises(joule.ConnectionFailed) as e:
            joule.Client(self.sock, timeout=1)
        self.assertIn("is it running", str(e.exception))


class FakeServer:
    """A socket that answers as `behaviour` says: silent, garbage then an answer, or hang up."""

    def __init__(self, directory, behaviour):
        self.path = os.path.join(directory, "fake.sock")
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind(self.path)
        self.listener.listen(1)
        self.behaviour = behaviour
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        conn, _ = self.listener.accept()
        with conn:
            f = conn.makefile("rb")
            line = f.readline()
            self.behaviour(conn, line)

    def close(self):
        self.listener.close()


class AgainstAFakeServer(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="joule-python-fake-")

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def test_silence_is_a_timeout(self):
        server = FakeServer(self.dir, lambda conn, line: time.sleep(3))
        with joule.Client(server.path, timeout=0.3) as j:
            start = time.monotonic()
            with self.assertRaises(joule.Timeout):
                j.status()
            self.assertLess(time.monotonic() - start, 2.5)
        server.close()

    def test_garbage_and_foreign_answers_are_skipped(self):
        def answer(conn, line):
            conn.sendall(b"not json\n[1,2]\n{\"event\":\"status\"}\n{\"id\":99,\"ok\":false}\n"
                         b"{\"id\":1,\"ok\":true,\"axes\":[]}\n")
            time.sleep(0.5)

        server = FakeServer(self.dir, answer)
        with joule.Client(server.path, timeout=2) as j:
            self.assertEqual(j.status()["axes"], [])
        server.close()

    def test_a_hang_up_is_disconnected(self):
        server = FakeServer(self.dir, lambda conn, line: None)
        with joule.Client(server.path, timeout=2) as j:
            with self.assertRaises(joule.Disconnected):
                j.status()
        server.close()

    def test_a_path_that_is_not_a_socket_says_so(self):
        path = os.path.join(self.dir, "plain")
        open(path, "w").close()
        with self.assertRaises(joule.ConnectionFailed) as e:
            joule.Client(path)
        self.assertIn("not a socket", str(e.exception))
        with self.assertRaises(joule.ConnectionFailed) as e:
            joule.Client(os.path.join(self.dir, "missing.sock"))
        self.assertIn("is it running", str(e.exception))


if __name__ == "__main__":
    unittest.main(verbosity=2)
