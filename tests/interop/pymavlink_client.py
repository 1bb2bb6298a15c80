#!/usr/bin/env python3
"""Ground-station interop checks against a running cfbs daemon, with real pymavlink.

Run by tests/gcs_interop.rs (which starts the daemon and a real-time sim-bridge):

    pymavlink_client.py <check> <port> [args...]
    pymavlink_client.py tlog <file.tlog>

Each check connects to the daemon's udpin port on 127.0.0.1, prints what it saw and exits 0
on success, 1 with a reason otherwise.
"""
import json
import math
import os
import struct
import sys
import time
import zlib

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
    if param_set(m, "CFBS_NN_INPUT", 0.0) != 1.0:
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


# --- QGroundControl's connect sequence (src/Vehicle/InitialConnectStateMachine, with its timeouts) ---

QGC_ACK_TIMEOUT = 3.0  # Vehicle::requestMessage: 3 tries x 3 s for the COMMAND_ACK
QGC_MSG_TIMEOUT = 1.0  # then 1 s for the message itself
QGC_PARAM_TIMEOUT = 5.0  # ParameterManager: 5 s, 4 retries
QGC_MISSION_TIMEOUT = 1.5  # PlanManager: 1.5 s per try, 7 tries
QGC_FTP_TIMEOUT = 1.0  # FTPManager: per request


class Gcs:
    """A ground station that sends its HEARTBEAT at 1 Hz while it waits, and counts retries."""

    def __init__(self, m):
        self.m = m
        self.retries = 0
        self.last_hb = 0.0
        self.log = []

    def recv(self, types, timeout, cond=lambda x: True):
        deadline = time.time() + timeout
        while time.time() < deadline:
            if time.time() - self.last_hb >= 1.0:
                self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.last_hb = time.time()
            x = self.m.recv_match(type=types, blocking=True, timeout=0.05)
            if x is not None and x.get_srcSystem() == 1 and cond(x):
                return x
        return None

    def retry(self, what, tries, send, types, timeout, cond=lambda x: True):
        for attempt in range(tries):
            if attempt:
                self.retries += 1
                self.log.append("retry %s" % what)
            send()
            x = self.recv(types, timeout, cond)
            if x is not None:
                return x
        fail("%s: no answer after %d tries" % (what, tries))

    def request_message(self, msg_id, name, param2=0):
        """Vehicle::requestMessage: ACK (3 x 3 s), then the message (1 s); the messages that came
        with the ACK count too."""
        seen = []

        def is_ack_or_msg(x):
            if x.get_type() == name:
                seen.append(x)
                return False
            return x.get_type() == "COMMAND_ACK" and x.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE

        ack = self.retry("REQUEST_MESSAGE %s" % name,
                         3,
                         lambda: self.m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                              msg_id, param2, 0, 0, 0, 0, 0),
                         ["COMMAND_ACK", name], QGC_ACK_TIMEOUT, is_ack_or_msg)
        if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
            fail("REQUEST_MESSAGE %s answered %d, not ACCEPTED" % (name, ack.result))
        if seen:
            fail("%s arrived before its COMMAND_ACK" % name)
        x = self.recv(name, QGC_MSG_TIMEOUT)
        if x is None:
            fail("no %s within %.1f s of its ACK" % (name, QGC_MSG_TIMEOUT))
        return x

    def ftp(self, payload):
        self.m.mav.file_transfer_protocol_send(0, 1, 1, payload)

    def ftp_get(self, path):
        """FTPManager::download: OpenFileRO, BurstReadFile until EOF, gaps by ReadFile, Terminate."""
        seq = [0]

        def op(opcode, session=0, size=0, offset=0, data=b""):
            hdr = struct.pack("<HBBBBBBI", seq[0], session, opcode, size, 0, 0, 0, offset)
            seq[0] = (seq[0] + 1) % 65536
            return list(bytearray(hdr + data + bytes(251 - 12 - len(data))))

        def reply(x):
            return struct.unpack("<HBBBBBBI", bytes(x.payload[:12])), bytes(x.payload[12:])

        def send_and_wait(what, payload, req_opcode):
            def mine(x):
                (_, _, opcode, _, req, _, _, _), _ = reply(x)
                return req == req_opcode

            return self.retry(what, 3, lambda: self.ftp(payload), "FILE_TRANSFER_PROTOCOL", QGC_FTP_TIMEOUT, mine)

        name = path.encode()
        x = send_and_wait("FTP open " + path, op(4, size=len(name), data=name), 4)
        (_, session, opcode, size, _, _, _, _), data = reply(x)
        if opcode != 128:
            fail("FTP open %s: NAK %d" % (path, data[0]))
        total = struct.unpack("<I", data[:4])[0]
        buf = bytearray(total)
        have = set()
        offset = 0
        while offset < total:
            self.ftp(op(15, session=session, size=239, offset=offset))
            while True:
                x = self.recv("FILE_TRANSFER_PROTOCOL", QGC_FTP_TIMEOUT)
                if x is None:
                    self.retries += 1
                    self.log.append("retry FTP burst at %d" % offset)
                    break
                (_, _, opcode, size, req, burst_complete, _, ofs), data = reply(x)
                if req != 15:
                    continue
                if opcode != 128:
                    offset = total if data[0] == 6 else fail("FTP burst NAK %d" % data[0])
                    break
                buf[ofs:ofs + size] = data[:size]
                have.update(range(ofs, ofs + size))
                offset = max(offset, ofs + size)
                if burst_complete:
                    break
        if len(have) != total:
            fail("FTP %s: %d of %d bytes" % (path, len(have), total))
        send_and_wait("FTP terminate", op(1, session=session), 1)
        return bytes(buf)


def check_qgc(port, expected_file, schemas_dir):
    """Replays QGroundControl's connect sequence; every step must be answered at the first try."""
    import jsonschema

    m = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, dialect="cfbs", source_system=255, source_component=190
    )
    g = Gcs(m)
    hb = g.recv("HEARTBEAT", TIMEOUT, lambda x: x.get_srcComponent() == 1)
    if hb is None:
        fail("no HEARTBEAT from component 1")
    t0 = time.time()
    steps = []

    def step(name):
        steps.append("%s %.3f s" % (name, time.time() - t0))

    av = g.request_message(148, "AUTOPILOT_VERSION")
    step("AUTOPILOT_VERSION")
    caps = av.capabilities
    pv = g.request_message(300, "PROTOCOL_VERSION")
    if (pv.version, pv.min_version, pv.max_version) != (200, 100, 200):
        fail("PROTOCOL_VERSION %s" % pv)
    step("PROTOCOL_VERSION")
    modes = [g.request_message(435, "AVAILABLE_MODES")]
    while len(modes) < modes[0].number_modes:
        x = g.recv("AVAILABLE_MODES", QGC_MSG_TIMEOUT)
        if x is None:
            fail("AVAILABLE_MODES: %d of %d" % (len(modes), modes[0].number_modes))
        modes.append(x)
    names = sorted(x.mode_name for x in modes)
    step("AVAILABLE_MODES %s" % names)
    cm = g.request_message(397, "COMPONENT_METADATA")
    if not caps & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_FTP:
        fail("COMPONENT_METADATA without the FTP capability")
    general_bytes = g.ftp_get(cm.uri[len("mftp://"):])
    if zlib.crc32(general_bytes) != cm.file_crc:
        fail("general metadata CRC %#x, COMPONENT_METADATA says %#x" % (zlib.crc32(general_bytes), cm.file_crc))
    general = json.loads(general_bytes)
    jsonschema.validate(general, json.load(open(os.path.join(schemas_dir, "general.schema.json"))))
    ptype = [t for t in general["metadataTypes"] if t["type"] == 1]
    if not ptype:
        fail("no parameter metadata in %s" % general)
    pbytes = g.ftp_get(ptype[0]["uri"][len("mftp://"):])
    if zlib.crc32(pbytes) != ptype[0]["fileCrc"]:
        fail("parameter metadata CRC differs from the general file's")
    pmeta = json.loads(pbytes)
    jsonschema.validate(pmeta, json.load(open(os.path.join(schemas_dir, "parameter.schema.json"))))
    step("component metadata (%d + %d bytes over FTP)" % (len(general_bytes), len(pbytes)))
    # COMPONENT_INFORMATION (deprecated) still answered, for QGC 4.x.
    ci = g.request_message(395, "COMPONENT_INFORMATION")
    if ci.general_metadata_uri != cm.uri or ci.general_metadata_file_crc != cm.file_crc:
        fail("COMPONENT_INFORMATION differs from COMPONENT_METADATA")

    # Parameters: to component 0, as QGC does for non-ArduPilot vehicles.
    got = {}
    count = [None]

    def param(x):
        count[0] = x.param_count
        got[x.param_index] = x
        return len(got) == count[0]

    g.retry("PARAM_REQUEST_LIST", 4, lambda: m.mav.param_request_list_send(1, 0), "PARAM_VALUE",
            QGC_PARAM_TIMEOUT, param)
    step("parameters (%d)" % len(got))
    # Plan: the mission list always; fence and rally only with their capability bits.
    mc = g.retry("MISSION_REQUEST_LIST", 7, lambda: m.mav.mission_request_list_send(1, 1, 0),
                 ["MISSION_COUNT", "MISSION_ACK"], QGC_MISSION_TIMEOUT)
    if mc.get_type() != "MISSION_COUNT" or mc.count != 0:
        fail("mission list answered %s" % mc)
    m.mav.mission_ack_send(1, 1, mavutil.mavlink.MAV_MISSION_ACCEPTED, 0)
    for bit, t in [(mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE, 1),
                   (mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, 2)]:
        if caps & bit:
            fail("capability %#x claimed" % bit)
    elapsed = time.time() - t0
    step("plan loaded")
    print("\n".join(steps))
    # The parameter metadata says what `cfbs params list --json` says.
    expected = json.load(open(expected_file))
    rows = pmeta["parameters"]
    if [r["name"] for r in rows] != [e["name"] for e in expected]:
        fail("parameter metadata names differ from cfbs params list")
    for r, e in zip(rows, expected):
        mine = (r["default"], r["min"], r["max"], r.get("units", ""), r["shortDesc"])
        theirs = (e["default"], e["min"], e["max"], e["unit"], e["doc"])
        if mine != theirs:
            fail("%s: metadata %s, cfbs params list %s" % (r["name"], mine, theirs))
    if g.retries:
        fail("%d retries: %s" % (g.retries, g.log))
    print("QGC connect: heartbeat to parameters and plan loaded in %.3f s, %d retries" % (elapsed, g.retries))
    print("OK")


# --- every request in a tlog answered ---

def check_tlog(path):
    """Reads a cfbs tlog: every ground-station request must be followed by its answer.
    Prints one line per request type: sent, answered."""
    log = mavutil.mavlink_connection(path, dialect="cfbs")
    pending = {}
    table = {}
    # The first HOME_POSITION sent once a ground station was talking (the daemon logs what it
    # broadcasts before anyone listens too); a request more than 0.5 s later (a round trip on
    # the slowest link we test) was sent after the answer arrived.
    client_seen = False
    home_at = None
    get_home_after_home = 0

    def ask(kind, key):
        sent, answered = table.get(kind, (0, 0))
        table[kind] = (sent + 1, answered)
        pending.setdefault((kind, key), 0)
        pending[(kind, key)] += 1

    def answer(kind, key):
        k = (kind, key)
        if pending.get(k, 0) > 0:
            n = pending.pop(k)
            sent, answered = table[kind]
            table[kind] = (sent, answered + n)

    while True:
        x = log.recv_match()
        if x is None:
            break
        t = x.get_type()
        ours = x.get_srcSystem() == 1
        if not ours and x.get_srcSystem() == 255:
            client_seen = True
            if t in ("COMMAND_LONG", "COMMAND_INT"):
                ask("COMMAND %d" % x.command, x.command)
                if (x.command == mavutil.mavlink.MAV_CMD_GET_HOME_POSITION and home_at is not None
                        and x._timestamp > home_at + 0.5):
                    get_home_after_home += 1
            elif t == "PARAM_REQUEST_LIST":
                ask(t, None)
            elif t in ("PARAM_REQUEST_READ", "PARAM_SET"):
                ask(t, x.param_id)
            elif t == "MISSION_REQUEST_LIST":
                ask(t, x.mission_type)
            elif t == "FILE_TRANSFER_PROTOCOL":
                ask("FTP", (struct.unpack("<H", bytes(x.payload[:2]))[0] + 1) % 65536)
            elif t == "TIMESYNC" and x.tc1 == 0:
                ask(t, x.ts1)
        elif ours:
            if t == "COMMAND_ACK":
                answer("COMMAND %d" % x.command, x.command)
            elif t == "PARAM_VALUE":
                answer("PARAM_REQUEST_LIST", None)
                answer("PARAM_REQUEST_READ", x.param_id)
                answer("PARAM_SET", x.param_id)
            elif t in ("MISSION_COUNT", "MISSION_ACK"):
                answer("MISSION_REQUEST_LIST", x.mission_type)
            elif t == "FILE_TRANSFER_PROTOCOL":
                answer("FTP", struct.unpack("<H", bytes(x.payload[:2]))[0])
            elif t == "TIMESYNC":
                answer("TIMESYNC", x.ts1)
            elif t == "HOME_POSITION" and client_seen and home_at is None:
                home_at = x._timestamp
    for kind in sorted(table):
        print("%-28s sent %5d  answered %5d" % (kind, table[kind][0], table[kind][1]))
    unanswered = {k: v for k, v in table.items() if v[1] < v[0]}
    print("GET_HOME_POSITION after the first HOME_POSITION: %d" % get_home_after_home)
    if unanswered:
        fail("unanswered: %s" % unanswered)
    if get_home_after_home:
        fail("GET_HOME_POSITION sent after HOME_POSITION arrived")
    if not table:
        fail("no requests in %s" % path)
    print("OK")


if __name__ == "__main__":
    if sys.argv[1] == "tlog":
        check_tlog(sys.argv[2])
        sys.exit(0)
    check, port = sys.argv[1], int(sys.argv[2])
    {
        "basic": lambda: check_basic(port, sys.argv[3]),
        "read": lambda: check_read(port, sys.argv[3], sys.argv[4]),
        "two-clients": lambda: check_two_clients(port),
        "signing": lambda: check_signing(port, sys.argv[3]),
        "qgc": lambda: check_qgc(port, sys.argv[3], sys.argv[4]),
    }[check]()
