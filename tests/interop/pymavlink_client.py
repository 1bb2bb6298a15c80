#!/usr/bin/env python3
"""Ground-station interop checks against a running cfbs daemon, with real pymavlink.

Run by tests/gcs_interop.rs (which starts the daemon and a real-time sim-bridge):

    pymavlink_client.py <check> <port> [args...]

Each check connects to the daemon's udpin port on 127.0.0.1, prints what it saw and exits 0
on success, 1 with a reason otherwise.
"""
import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

TIMEOUT = 10.0
STATUSTEXTS = []


def fail(msg):
    print("FAIL: " + msg, flush=True)
    sys.exit(1)


def connect(port, key=None):
    m = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="cfbs", source_system=255, source_component=190
    )
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    # A udpin peer only learns our address from what we send.
    deadline = time.time() + TIMEOUT
    while time.time() < deadline:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.get_srcComponent() == 1:
            return m, hb
    fail("no HEARTBEAT from component 1")


def fetch_params(m):
    m.mav.param_request_list_send(1, 0)
    got = {}
    count = None
    deadline = time.time() + TIMEOUT
    while time.time() < deadline and (count is None or len(got) < count):
        p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if p is None:
            continue
        count = p.param_count
        if p.param_type != mavutil.mavlink.MAV_PARAM_TYPE_REAL32:
            fail("%s has type %d, not REAL32" % (p.param_id, p.param_type))
        got[p.param_index] = (p.param_id, p.param_value)
    if count is None or len(got) != count:
        fail("parameter list incomplete: %d of %s" % (len(got), count))
    return [got[i] for i in range(count)]


def await_param(m, name):
    """The next PARAM_VALUE for `name` (STATUSTEXTs met on the way are kept in STATUSTEXTS)."""
    deadline = time.time() + TIMEOUT
    while time.time() < deadline:
        p = m.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=1.0)
        if p is not None and p.get_type() == "STATUSTEXT":
            STATUSTEXTS.append(p.text)
        elif p is not None and p.param_id == name:
            return p.param_value
    fail("no PARAM_VALUE for %s" % name)


def param_set(m, name, value):
    m.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    return await_param(m, name)


def param_read(m, name):
    m.mav.param_request_read_send(1, 1, name.encode(), -1)
    return await_param(m, name)


def command(m, cmd, params):
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(1, 1, cmd, 0, *p)
    deadline = time.time() + TIMEOUT
    while time.time() < deadline:
        a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if a is not None and a.command == cmd:
            return a.result
    fail("no COMMAND_ACK for command %d" % cmd)


def wait_alpha(m, alpha_deg, within_deg, seconds):
    """Waits until CFBS_STATUS shows the measured alpha within `within_deg` of `alpha_deg`."""
    deadline = time.time() + seconds
    last = None
    while time.time() < deadline:
        s = m.recv_match(type="CFBS_STATUS", blocking=True, timeout=1.0)
        if s is None:
            continue
        last = math.degrees(s.x1[0])
        if abs(math.degrees(s.x1_cmd[0]) - alpha_deg) < 1e-3 and abs(last - alpha_deg) < within_deg:
            return last
    fail("alpha did not reach %.2f deg (last %s)" % (alpha_deg, last))


def check_basic(port, expected_file):
    m, hb = connect(port)
    if hb.type != mavutil.mavlink.MAV_TYPE_FIXED_WING or hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_GENERIC:
        fail("heartbeat type %d autopilot %d" % (hb.type, hb.autopilot))
    if hb.get_srcSystem() != 1:
        fail("system id %d" % hb.get_srcSystem())
    print("heartbeat: fixed wing, generic autopilot, base_mode %d, status %d" % (hb.base_mode, hb.system_status))

    # AUTOPILOT_VERSION on request, with MAVLink 2 and C-cast parameter capabilities.
    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    av = m.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=TIMEOUT)
    if av is None:
        fail("no AUTOPILOT_VERSION")
    caps = av.capabilities
    if not caps & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 or not caps & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
        fail("capabilities %#x" % caps)

    expected = json.load(open(expected_file))
    params = fetch_params(m)
    names = [n for n, _ in params]
    if names != [e["name"] for e in expected]:
        fail("parameter names/order differ from `cfbs params list`:\n%s\n%s" % (names, [e["name"] for e in expected]))
    for (n, v), e in zip(params, expected):
        if abs(v - e["value"]) > 1e-6 * max(1.0, abs(e["value"])):
            fail("%s = %r, cfbs params list says %r" % (n, v, e["value"]))
    print("parameters: %d, equal to cfbs params list" % len(params))

    # A write within range reads back; an out-of-range one is refused, the old value kept.
    if param_set(m, "CFBS_K1_A", 12.5) != 12.5:
        fail("CFBS_K1_A did not take 12.5")
    if param_read(m, "CFBS_K1_A") != 12.5:
        fail("CFBS_K1_A does not read back 12.5")
    refused = param_set(m, "CFBS_K1_A", 1e6)
    if refused != 12.5:
        fail("out-of-range write answered %r, not the old 12.5" % refused)
    if param_set(m, "CFBS_K1_A", float("nan")) != 12.5:
        fail("NaN write not refused")
    if param_set(m, "CFBS_NN_INPUT", 1.0) != 0.0:
        fail("restart-only CFBS_NN_INPUT changed live")
    t = m.recv_match(type="STATUSTEXT", blocking=True, timeout=1.0)
    if t is not None:
        STATUSTEXTS.append(t.text)
    if not any("outside its range" in x for x in STATUSTEXTS) or not any("restart" in x for x in STATUSTEXTS):
        fail("no STATUSTEXT for the refused writes: %s" % STATUSTEXTS)
    print("parameter writes: accepted, read back, refusals kept the old value; statustext %s" % STATUSTEXTS)

    # An unknown command: COMMAND_ACK UNSUPPORTED.
    if command(m, 42424, []) != mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail("unknown command not UNSUPPORTED")
    if command(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE, [1, 0]) != mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail("DO_SET_MODE not UNSUPPORTED")

    # Setpoints: COMMAND_LONG MAV_CMD_USER_1 (deg), then the dialect's CFBS_SETPOINT (rad).
    if command(m, mavutil.mavlink.MAV_CMD_USER_1, [4.0, float("nan"), float("nan"), float("nan")]) != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("USER_1 setpoint not accepted")
    a = wait_alpha(m, 4.0, 0.3, 10.0)
    print("COMMAND_LONG setpoint alpha 4 deg tracked: %.3f deg" % a)
    if command(m, mavutil.mavlink.MAV_CMD_USER_1, [float("inf"), 0, 0, float("nan")]) != mavutil.mavlink.MAV_RESULT_DENIED:
        fail("infinite setpoint not denied")
    m.mav.cfbs_setpoint_send(0, 1, 1, math.radians(2.0), float("nan"), float("nan"), float("nan"))
    a = wait_alpha(m, 2.0, 0.3, 10.0)
    print("CFBS_SETPOINT alpha 2 deg tracked: %.3f deg" % a)

    # Telemetry: ATTITUDE and friends arrive; SET_MESSAGE_INTERVAL changes a rate.
    for t in ["ATTITUDE", "VFR_HUD", "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "SYS_STATUS"]:
        if m.recv_match(type=t, blocking=True, timeout=TIMEOUT) is None:
            fail("no " + t)
    if command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [30, 20000]) != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("SET_MESSAGE_INTERVAL refused")
    m.recv_match(type="ATTITUDE", blocking=True, timeout=TIMEOUT)
    t0 = time.time()
    n = 0
    while time.time() - t0 < 1.0:
        if m.recv_match(type="ATTITUDE", blocking=True, timeout=0.5) is not None:
            n += 1
    if not 35 <= n <= 60:
        fail("ATTITUDE at 50 Hz: %d in 1 s" % n)
    print("ATTITUDE after SET_MESSAGE_INTERVAL 20 ms: %d per second" % n)

    # TIMESYNC is answered.
    m.mav.timesync_send(0, 123456789)
    ts = m.recv_match(type="TIMESYNC", blocking=True, timeout=TIMEOUT)
    if ts is None or ts.ts1 != 123456789 or ts.tc1 == 0:
        fail("TIMESYNC not answered: %s" % ts)

    # Disarm disengages (standby), arm engages again.
    if command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0]) != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("disarm refused")
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=TIMEOUT, condition="HEARTBEAT.system_status==3")
    if hb is None or hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
        fail("disengaged heartbeat not standby/disarmed: %s" % hb)
    command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    print("OK")


def check_read(port, name, value):
    m, _ = connect(port)
    v = param_read(m, name)
    if v != float(value):
        fail("%s = %r, expected %s" % (name, v, value))
    print("%s = %r after restart" % (name, v))
    print("OK")


def check_two_clients(port):
    a, _ = connect(port)
    b, _ = connect(port)
    for c in (a, b):
        if c.recv_match(type="ATTITUDE", blocking=True, timeout=TIMEOUT) is None:
            fail("a client got no ATTITUDE")
        if c.recv_match(type="CFBS_STATUS", blocking=True, timeout=TIMEOUT) is None:
            fail("a client got no CFBS_STATUS")
    print("both clients receive telemetry")
    print("OK")


def check_signing(port, key_hex):
    key = bytes.fromhex(key_hex)
    # Unsigned, with signing on: never admitted as a peer (no telemetry), writes refused.
    unsigned = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="cfbs", source_system=255, source_component=191
    )
    unsigned.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    if unsigned.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0) is not None:
        fail("an unsigned client was admitted as a peer while signing is on")
    unsigned.mav.param_set_send(1, 1, b"CFBS_K1_B", 13.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    p = unsigned.recv_match(type="PARAM_VALUE", blocking=True, timeout=3.0)
    if p is not None and p.param_value == 13.0:
        fail("an unsigned client wrote CFBS_K1_B")
    signed, _ = connect(port, key)
    if param_set(signed, "CFBS_K1_B", 13.0) != 13.0:
        fail("a signed client could not write CFBS_K1_B")
    if signed.mav.signing.goodsig_count == 0:
        fail("no good signatures seen from the daemon")
    if unsigned.recv_match(type="HEARTBEAT", blocking=True, timeout=1.5) is not None:
        fail("an unsigned client receives telemetry while signing is on")
    print("signed write accepted; unsigned refused; daemon frames signed (%d good)" % signed.mav.signing.goodsig_count)
    print("OK")


if __name__ == "__main__":
    check, port = sys.argv[1], int(sys.argv[2])
    {
        "basic": lambda: check_basic(port, sys.argv[3]),
        "read": lambda: check_read(port, sys.argv[3], sys.argv[4]),
        "two-clients": lambda: check_two_clients(port),
        "signing": lambda: check_signing(port, sys.argv[3]),
    }[check]()
