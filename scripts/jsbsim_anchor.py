#!/usr/bin/env python3
"""JSBSim anchor for sim-bridge's open-loop frame rate.

Flies JSBSim's F-16 (the `f16` aircraft shipped with the jsbsim Python wheel) trimmed at the
paper's condition -- 238.9 m/s at 3048 m (sim-bridge's PAPER_SPEED_MPS / PAPER_ALTITUDE_M,
here in JSBSim's units: 783.79 ft/s true airspeed at 10 000 ft) -- with a 5 ms frame
(`fdm.set_dt(0.005)`), then times N frames of `fdm.run()` and prints one JSON line:

    {"jsbsim_version": ..., "frames_per_s": ..., "dt_s": 0.005, "frames": N, ...}

Exit 2 with {"error": ...} when the jsbsim module is not importable (pip install jsbsim).
Usage: jsbsim_anchor.py [--frames N] [--repeats R]  (the best of R timed runs, each from the
trim, is reported).
"""
import argparse
import json
import os
import sys
import time

PAPER_SPEED_MPS = 238.9  # sim-bridge/src/cli.rs
PAPER_ALTITUDE_M = 3048.0  # sim-bridge/src/cli.rs (10 000 ft)
FT = 0.3048
DT_S = 0.005


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20_000, help="frames per timed run (default 20000 = 100 s)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs from the trim; the best is reported (default 5)")
    args = ap.parse_args()
    if args.frames < 1 or args.repeats < 1:
        print(json.dumps({"error": "--frames and --repeats must be >= 1"}))
        return 1
    try:
        import jsbsim  # noqa: PLC0415
    except Exception as e:  # ImportError, or a broken binary wheel
        print(json.dumps({"error": f"the jsbsim Python module is not importable: {e}"}))
        return 2

    # JSBSim prints its banner and model loading messages to stdout unless told not to.
    try:
        jsbsim.FGJSBBase().debug_lvl = 0
    except Exception:
        pass
    # Start-up and loading may still write to the C stdout: keep the JSON line the only output.
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)

    def quiet(f):
        sys.stdout.flush()
        os.dup2(devnull, 1)
        try:
            return f()
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)

    def load():
        fdm = jsbsim.FGFDMExec(None)  # the aircraft shipped in the wheel (its default root dir)
        fdm.set_debug_level(0)
        if not fdm.load_model("f16"):
            raise RuntimeError("cannot load the f16 aircraft")
        fdm.set_dt(DT_S)
        return fdm

    def trim(fdm):
        """Back to the paper's condition, engine running, trimmed; True when the trim converged."""
        fdm["ic/h-sl-ft"] = PAPER_ALTITUDE_M / FT
        fdm["ic/vt-fps"] = PAPER_SPEED_MPS / FT
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/psi-true-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        fdm["ic/beta-deg"] = 0.0
        if not fdm.run_ic():
            raise RuntimeError("run_ic failed")
        fdm["propulsion/set-running"] = -1  # engine running (else the trim glides down)
        try:
            fdm["simulation/do_simple_trim"] = 1  # full trim, longitudinal (mode 1)
            return True
        except Exception:  # JSBSim raises TrimFailureError when it does not converge
            return False

    try:
        fdm = quiet(load)
        trimmed = quiet(lambda: trim(fdm))
    except Exception as e:
        print(json.dumps({"error": f"JSBSim set-up failed: {e}"}))
        return 1

    state0 = {
        "vt_mps": fdm["velocities/vt-fps"] * FT,
        "alt_m": fdm["position/h-sl-ft"] * FT,
        "alpha_deg": fdm["aero/alpha-deg"],
        "throttle": fdm["fcs/throttle-cmd-norm"],
        "pitch_trim_cmd_norm": fdm["fcs/pitch-trim-cmd-norm"],
    }
    # Each timed run starts from the trim: JSBSim's open-loop F-16 holds the condition for a
    # few hundred seconds (then its phugoid takes it down), so the default run is 100 s.
    best = float("inf")
    worst_alt_dev_m = 0.0
    for r in range(args.repeats):
        if r > 0:
            quiet(lambda: trim(fdm))
        run = fdm.run
        t0 = time.perf_counter()
        for _ in range(args.frames):
            run()
        best = min(best, time.perf_counter() - t0)
        dev = abs(fdm["position/h-sl-ft"] * FT - PAPER_ALTITUDE_M)
        worst_alt_dev_m = max(worst_alt_dev_m, dev)
    os.close(devnull)
    os.close(saved)
    out = {
        "jsbsim_version": jsbsim.__version__,
        "aircraft": "f16",
        "frames_per_s": args.frames / best,
        "ns_per_frame": best / args.frames * 1e9,
        "real_time_factor": args.frames * DT_S / best,
        "dt_s": DT_S,
        "frames": args.frames,
        "repeats": args.repeats,
        "trimmed": trimmed,
        "initial": state0,
        "worst_altitude_deviation_m": worst_alt_dev_m,
        "final": {
            "vt_mps": fdm["velocities/vt-fps"] * FT,
            "alt_m": fdm["position/h-sl-ft"] * FT,
            "alpha_deg": fdm["aero/alpha-deg"],
        },
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
