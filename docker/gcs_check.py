#!/usr/bin/env python3
"""Ground-station checks of the compose deployment, from the host, with pymavlink.

docker/test.sh runs one phase per call (it restarts and stops containers in between):

  gcs_check.py PORT flight      HEARTBEAT ACTIVE through the published port, then two bank
                                setpoints by MAV_CMD_USER_1 that ATTITUDE.roll must follow
  gcs_check.py PORT param-set NAME VALUE    PARAM_SET answered with PARAM_VALUE = VALUE
  gcs_check.py PORT param-get NAME VALUE    PARAM_REQUEST_READ gives VALUE, vehicle ACTIVE again
  gcs_check.py PORT link-lost   HEARTBEAT system_status CRITICAL or the daemon's
                                "vehicle link lost" STATUSTEXT

Exit 0 when the phase holds, 1 with the reason otherwise. With CFBS_UP_EPOCH set (the wall time
`up` was started), `flight` prints the time from `up` to the first tracked setpoint.
"""

import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

# μ (wind-axis bank) setpoints and how close ATTITUDE.roll must come: at the paper's trim
# (α ≈ 3°, β ≈ 0) roll and μ differ by well under a degree.
BANKS_DEG = (30.0, -20.0)
ROLL_TOLERANCE_DEG = 2.0
HOLD_S = 1.0
TRACK_TIMEOUT_S = 15.0


class Gcs:
    """A ground station dialling in to the daemon's udpin port (it must send first)."""

    def __init__(self, port):
        self.m = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
        )
        self.last_beat = 0.0

    def beat(self):
        now = time.monotonic()
        if now - self.last_beat >= 0.5:
            self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_beat = now

    def recv(self, types, timeout):
        """The next message of `types` from the vehicle (system 1, component 1), or None."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.beat()
            msg = self.m.recv_match(type=types, blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
                return msg
        return None

    def heartbeat(self, status=None, timeout=20.0):
        end = time.monotonic() + timeout
        last = None
        while time.monotonic() < end:
            hb = self.recv("HEARTBEAT", end - time.monotonic())
            if hb is None:
                break
            last = hb
            if status is None or hb.system_status == status:
                return hb
        want = "any" if status is None else mavutil.mavlink.enums["MAV_STATE"][status].name
        got = "nothing" if last is None else mavutil.mavlink.enums["MAV_STATE"][last.system_status].name
        fail(f"no HEARTBEAT with system_status {want} within {timeout:.0f} s (last: {got})")

    def command_user_1(self, mu_deg):
        nan = float("nan")
        for _ in range(3):
            self.m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_USER_1, 0, nan, nan, mu_deg, nan, 0, 0, 0)
            ack = self.recv("COMMAND_ACK", 1.0)
            while ack is not None and ack.command != mavutil.mavlink.MAV_CMD_USER_1:
                ack = self.recv("COMMAND_ACK", 1.0)
            if ack is not None:
                if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
                    fail(f"MAV_CMD_USER_1 mu={mu_deg}: COMMAND_ACK result {ack.result}")
                return
        fail(f"MAV_CMD_USER_1 mu={mu_deg}: no COMMAND_ACK")

    def track(self, mu_deg):
        """Seconds until ATTITUDE.roll is within tolerance of mu_deg (held HOLD_S)."""
        start = time.monotonic()
        inside_since = None
        roll = None
        while time.monotonic() - start < TRACK_TIMEOUT_S:
            att = self.recv("ATTITUDE", 1.0)
            if att is None:
                continue
            roll = math.degrees(att.roll)
            if abs(roll - mu_deg) <= ROLL_TOLERANCE_DEG:
                inside_since = inside_since or time.monotonic()
                if time.monotonic() - inside_since >= HOLD_S:
                    return inside_since - start
            else:
                inside_since = None
        fail(f"roll did not follow the setpoint {mu_deg}° within {TRACK_TIMEOUT_S:.0f} s (last roll {roll})")

    def param(self, name, value=None):
        """PARAM_SET (value given) or PARAM_REQUEST_READ; the PARAM_VALUE for name."""
        for _ in range(3):
            if value is None:
                self.m.mav.param_request_read_send(1, 1, name.encode(), -1)
            else:
                self.m.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                pv = self.recv("PARAM_VALUE", end - time.monotonic())
                if pv is not None and pv.param_id == name:
                    return pv.param_value
        fail(f"no PARAM_VALUE for {name}")


def fail(why):
    print(f"gcs_check: FAIL: {why}", file=sys.stderr)
    sys.exit(1)


def main():
    port, phase, *rest = sys.argv[1:]
    gcs = Gcs(int(port))
    active = mavutil.mavlink.MAV_STATE_ACTIVE
    if phase == "flight":
        gcs.heartbeat(active)
        print("gcs_check: HEARTBEAT ACTIVE (system 1, component 1) through the published port")
        for i, mu in enumerate(BANKS_DEG):
            gcs.command_user_1(mu)
            dt = gcs.track(mu)
            print(f"gcs_check: roll follows mu = {mu:+.0f} deg within {ROLL_TOLERANCE_DEG} deg after {dt:.2f} s")
            if i == 0 and os.environ.get("CFBS_UP_EPOCH"):
                since_up = time.time() - float(os.environ["CFBS_UP_EPOCH"]) - HOLD_S
                print(f"gcs_check: first setpoint tracked {since_up:.1f} s after `up` started")
    elif phase in ("param-set", "param-get"):
        name, want = rest[0], float(rest[1])
        gcs.heartbeat()
        got = gcs.param(name, want if phase == "param-set" else None)
        if abs(got - want) > 1e-5 * max(1.0, abs(want)):
            fail(f"{phase} {name}: PARAM_VALUE {got}, expected {want}")
        print(f"gcs_check: {phase} {name} = {got:g}")
        if phase == "param-get":
            gcs.heartbeat(active)
            print("gcs_check: vehicle ACTIVE again after the restart (the simulator followed)")
    elif phase == "link-lost":
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            msg = gcs.recv(["HEARTBEAT", "STATUSTEXT"], end - time.monotonic())
            if msg is None:
                break
            if msg.get_type() == "HEARTBEAT" and msg.system_status == mavutil.mavlink.MAV_STATE_CRITICAL:
                print("gcs_check: HEARTBEAT system_status CRITICAL with the simulator stopped")
                return
            if msg.get_type() == "STATUSTEXT" and "vehicle link lost" in msg.text:
                print(f"gcs_check: STATUSTEXT {msg.text!r}")
                return
        fail("no CRITICAL HEARTBEAT nor link-lost STATUSTEXT within 15 s of stopping the simulator")
    else:
        fail(f"unknown phase {phase}")


if __name__ == "__main__":
    main()
