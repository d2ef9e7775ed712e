#!/usr/bin/python3
"""LinuxCNC display program of blade_cam's simulator proof (runs under Debian's python3).

Started by ``linuxcnc`` as ``[DISPLAY] DISPLAY``: resets the estop, turns the machine on,
homes, opens the program named in the environment (BLADE_CAM_SIM_PROGRAM), runs it to the
end and writes a JSON status (BLADE_CAM_SIM_STATUS). A HAL sampler records the joint and
axis positions every servo period; ``halsampler`` drains it to BLADE_CAM_SIM_SAMPLES.
Exiting ends the LinuxCNC session.
"""

import json
import os
import subprocess
import sys
import time

import linuxcnc

program = os.environ["BLADE_CAM_SIM_PROGRAM"]
status_path = os.environ["BLADE_CAM_SIM_STATUS"]
samples_path = os.environ["BLADE_CAM_SIM_SAMPLES"]
timeout_s = float(os.environ.get("BLADE_CAM_SIM_TIMEOUT", "600"))
feed_override = float(os.environ.get("BLADE_CAM_SIM_FEED_OVERRIDE", "1"))

result = {"ok": False, "stage": "start", "errors": []}


def finish():
    """Write the status file and end (LinuxCNC then shuts down)."""
    with open(status_path, "w") as f:
        json.dump(result, f)
    sys.exit(0)


def realtime_alive():
    """Whether the realtime process (rtapi_app, set-uid root) still runs."""
    probe = subprocess.run(["pgrep", "-x", "rtapi_app"], stdout=subprocess.DEVNULL)
    return probe.returncode == 0


def wait(predicate, what, limit=30.0):
    """Poll the status until ``predicate`` holds; give up (and finish) after ``limit`` s."""
    s = linuxcnc.stat()
    t0 = time.time()
    checked = t0
    while time.time() - t0 < limit:
        if time.time() - checked > 2.0:
            checked = time.time()
            if not realtime_alive():
                result["errors"].append(f"LinuxCNC's realtime process ended during {what}")
                finish()
        try:
            s.poll()
        except linuxcnc.error:  # a status buffer caught mid-update: read it again
            time.sleep(0.01)
            continue
        if predicate(s):
            return s
        drain_errors()
        time.sleep(0.005)
    result["stage"] = what
    result["errors"].append(f"timed out waiting for {what}")
    finish()


error_channel = None


def drain_errors():
    """Collect the operator / NML errors LinuxCNC reported."""
    while True:
        e = error_channel.poll()
        if not e:
            return
        kind, text = e
        if kind in (linuxcnc.NML_ERROR, linuxcnc.OPERATOR_ERROR):
            result["errors"].append(text)


try:
    t_start = time.time()
    while True:
        try:
            s = linuxcnc.stat()
            s.poll()
            break
        except linuxcnc.error:
            if time.time() - t_start > 30:
                raise
            time.sleep(0.1)
    c = linuxcnc.command()
    error_channel = linuxcnc.error_channel()
    c.state(linuxcnc.STATE_ESTOP_RESET)
    wait(lambda s: s.task_state == linuxcnc.STATE_ESTOP_RESET, "estop reset")
    c.state(linuxcnc.STATE_ON)
    wait(lambda s: s.task_state == linuxcnc.STATE_ON, "machine on")
    c.mode(linuxcnc.MODE_MANUAL)
    c.home(-1)
    wait(lambda s: all(s.homed[: s.joints]), "homing")
    c.mode(linuxcnc.MODE_AUTO)
    wait(lambda s: s.task_mode == linuxcnc.MODE_AUTO, "auto mode")
    sampler = subprocess.Popen(["halsampler", "-c", "0", samples_path], stdout=subprocess.DEVNULL)
    time.sleep(0.2)
    c.program_open(program)
    c.feedrate(feed_override)
    c.auto(linuxcnc.AUTO_RUN, 0)
    result["stage"] = "running"
    wait(lambda s: s.interp_state != linuxcnc.INTERP_IDLE, "program start", 10.0)
    s = wait(
        lambda s: s.interp_state == linuxcnc.INTERP_IDLE and s.queue == 0,
        "program end",
        timeout_s,
    )
    time.sleep(0.2)
    drain_errors()
    result["joint_position"] = list(s.joint_actual_position[: s.joints])
    result["position"] = list(s.position[:9])
    sampler.terminate()
    sampler.wait(10)
    result["ok"] = not result["errors"]
    result["stage"] = "done"
except Exception as exc:  # report anything to the caller, then end the session
    result["errors"].append(f"{type(exc).__name__}: {exc}")
finish()
