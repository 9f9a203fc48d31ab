"""The hardware loop's timing against the real-time emulator, beside what the machine allows.

Measured in one run, on loopback:

1. the baseline: a bare Python loop that sleeps then spins to absolute deadlines (no work), at
   500 Hz (5000 steps) and 1 kHz (10000 steps): jitter p99 / max and overruns; and a UDP echo
   process: the round trip p50 / p99;
2. ``HilLoop`` against ``dipcontrol emulate`` (its own process, real time): balancing (LQR on
   filtered differences) at 500 Hz and 1 kHz, and the swing-up (TVLQR + EKF) at 500 Hz:
   jitter, read-to-write latency, compute (the controller's and the filter's) and overruns;
3. the fault latencies: the board stops answering -> the loop's fault (goal: within 3 periods
   of the first missed reading), and the loop process SIGKILLed -> the board's watchdog (goal:
   within 50 ms of the last command; the board's own clock).

Goals (issue 20): 500 Hz p99 jitter <= 0.1 ms and <= 1 overrun per 1000 steps; stretch 1 kHz
p99 <= 0.3 ms. ``python benchmarks/bench_hil.py [--seconds S] [--params PRESET] [--fifo N | --rt N]
[--only balance500,swingup] [--repeat K]``.

``--rt N`` is what ``dipcontrol hil --rt N`` and ``dipcontrol emulate --rt N`` do
(:mod:`dipcontrol.hardware.realtime`: SCHED_FIFO N, memory locked, the loop on the last core and
the emulator on the first), taken by this process after the swing-up's plan; ``--only`` runs just
those loop runs (no baseline, no fault latencies), each ``--repeat`` times (issue 25's goal:
500 Hz balance for 30 s and the swing-up, three in a row, with their overruns).

``--params`` balances another plant (``cartpole``, ``triple``: N links, N + 1 encoder channels);
the swing-up rows are the double's (skipped with it). Without ``--fifo`` everything runs at the
default scheduling; with it, this process and the child processes ask for ``SCHED_FIFO``
priority N (root, or ``CAP_SYS_NICE``). The scheduling policy each process actually got is read
back from the kernel and printed (and written to ``--json``), so a refused request is reported as
what it was, not as a real-time run.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomli_w

SRC = Path(__file__).resolve().parents[1] / "src"
sys.path.insert(0, str(SRC))

from dipcontrol.hardware import protocol as wire  # noqa: E402
from dipcontrol.hardware.emulator import hanging  # noqa: E402
from dipcontrol.hardware.scenario import HilScenario  # noqa: E402
from dipcontrol.hardware.transport import UdpTransport  # noqa: E402
from dipcontrol.workflows.hil import build_controller_for, outcome, run_hil, simulate_like  # noqa: E402

ENV = {**os.environ, "PYTHONPATH": str(SRC)}
PREFIX: list[str] = []  # ["chrt", "-f", "N"] with --fifo N: the emulator at that priority too
EMULATE_FLAGS: list[str] = []  # ["--rt", "N"] with --rt N
ECHO = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    data, addr = s.recvfrom(2048)
    s.sendto(data, addr)
"""
BALANCE = {
    "x0": [0.0, 0.0, 0.03, 0.0, 0.03, 0.0],
    "device": {"zero_on_arm": False},
    "hil": {"start": "upright", "velocity_tau": 0.01},
    "controller": {"preset": "paper-q1"},
}
SWINGUP = {"hil": {"start": "hanging"}, "swingup": {"T": 2.0}, "limits": {"x_limit": 0.55}}
N_LINKS = {"cartpole": 1, "triple": 3}  # --params presets other than the double's


def scheduling(pid: int = 0) -> str:
    """The scheduling policy process ``pid`` (0: this one) runs under, as the kernel says."""
    policy = os.sched_getscheduler(pid)
    if policy == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(pid).sched_priority}"
    return "default (SCHED_OTHER)" if policy == os.SCHED_OTHER else f"policy {policy}"


def balance_tables(preset: str | None) -> dict:
    """The balancing scenario of the double (1.7 deg on each link), or of ``preset``'s N links
    (0.6 deg on each)."""
    if preset is None:
        return BALANCE
    n = N_LINKS[preset]
    drive = 100.0 if n == 3 else 20.0  # the triple's LQR asks up to ~60 N on noisy encoders
    return {
        **BALANCE,
        "params": {"preset": preset},
        "x0": [0.0, 0.0] + [0.01, 0.0] * n,
        "device": {**BALANCE["device"], "command_limit": drive},
        "limits": {"u_max": drive},
    }


def stats_ms(values: np.ndarray) -> str:
    v = values[np.isfinite(values)] * 1e3
    if v.size == 0:
        return "n/a"
    return f"p50 {np.percentile(v, 50):7.3f}  p99 {np.percentile(v, 99):7.3f}  max {v.max():7.3f} ms"


def bare_loop(rate: float, steps: int, spin: float = 0.0005) -> tuple[np.ndarray, int]:
    """Jitter (s) of a loop with no work, and its overruns."""
    P = 1.0 / rate
    jitter = np.empty(steps)
    overruns = 0
    clock = time.perf_counter
    gc.disable()
    t0 = clock()
    for k in range(steps):
        target = t0 + k * P
        left = target - clock() - spin
        if left > 0:
            time.sleep(left)
        now = clock()
        while now < target:
            now = clock()
        jitter[k] = now - target
        overruns += clock() > target + P
    gc.enable()
    return jitter, overruns


def udp_echo(n: int) -> np.ndarray:
    """Round trips (s) of ``n`` 32-byte datagrams to an echo process."""
    proc = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(("127.0.0.1", port))
        sock.settimeout(1.0)
        out = np.empty(n)
        for i in range(n):
            t = time.perf_counter()
            sock.send(b"x" * 32)
            sock.recv(2048)
            out[i] = time.perf_counter() - t
            time.sleep(0.001)
        return out
    finally:
        proc.kill()
        proc.wait()


class Emulator:
    """``dipcontrol emulate --port 0`` in its own process."""

    def __init__(self, tables: dict, tmp: Path) -> None:
        self.config = tmp / f"scenario-{time.monotonic_ns()}.toml"
        self.config.write_text(tomli_w.dumps(tables), encoding="utf-8")
        cmd = [
            *PREFIX,
            sys.executable,
            "-m",
            "dipcontrol",
            "emulate",
            "--port",
            "0",
            "--config",
            str(self.config),
            *EMULATE_FLAGS,
        ]
        mine = os.sched_getaffinity(0)
        os.sched_setaffinity(0, range(os.cpu_count() or 1))  # the child picks its own core, not the loop's
        try:
            self.proc = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
            )
        finally:
            os.sched_setaffinity(0, mine)
        line = self.proc.stdout.readline()
        if not line.startswith("emulating udp://"):
            self.proc.kill()
            raise RuntimeError(f"the emulator did not start: {line!r} {self.proc.communicate()[1]}")
        self.url = line.split()[1]
        self.port = int(self.url.rsplit(":", 1)[1])
        self.scheduling = scheduling(self.proc.pid)

    def stop(self) -> str:
        self.proc.send_signal(signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=30)
        return out.strip().splitlines()[-1] if out.strip() else ""


def loop_run(tables: dict, rate: float, seconds: float, tmp: Path, label: str, built=None) -> dict:
    tables = {**tables, "hil": {**tables.get("hil", {}), "rate": rate, "duration": seconds}}
    emu = Emulator(tables, tmp)
    try:
        run = run_hil(HilScenario.from_dict(tables), emu.url, tmp / label, plots=False, built=built)
    finally:
        emu_line = emu.stop()
    rec = run.record
    timing = rec.timing()
    print(
        f"{label:<28} {rec.n:6d} steps  jitter {stats_ms(rec.jitter)}"
        f"\n{'':<36}latency {stats_ms(rec.latency)}"
        f"\n{'':<36}compute {stats_ms(rec.compute)}\n{'':<36}overruns {timing['overruns']} "
        f"({timing['overruns_per_1000']:.1f} per 1000), skipped {rec.skipped}; ended: {rec.message}; "
        f"control outcome {run.metrics['outcome']['status']}\n{'':<36}emulator ({emu.scheduling}): {emu_line}"
    )
    return {
        "label": label,
        "rate": rate,
        **timing,
        "message": rec.message,
        "outcome": run.metrics["outcome"],
        "emulator_scheduling": emu.scheduling,
    }


def fault_latency(rate: float, tmp: Path, balance: dict) -> dict:
    """The board goes silent 1.5 s in: periods from the first missed reading to the fault."""
    tables = {**balance, "emulator": {"faults": {"silent_at": 1.5}}}
    tables["hil"] = {**balance["hil"], "rate": rate, "duration": 30.0}
    emu = Emulator(tables, tmp)
    try:
        run = run_hil(HilScenario.from_dict(tables), emu.url, tmp / "silent", plots=False)
    finally:
        emu.stop()
    rec = run.record
    valid = np.flatnonzero(np.isfinite(rec.t_device))
    silent_at = tables["emulator"]["faults"]["silent_at"]
    if (
        not rec.message.startswith("stale reading")
        or valid.size == 0
        or rec.t_device[valid[-1]] < silent_at - 0.01
    ):
        print(f"silent board -> loop fault: not measured, the run ended before the silence: {rec.message}")
        return {}
    last = int(valid[-1])
    P = 1.0 / rate
    late = (rec.t[-1] - rec.t[last + 1]) / P
    print(
        f"silent board -> loop fault: {late:.0f} periods after the first missed reading "
        f"({(rec.t[-1] - rec.t[last + 1]) * 1e3:.1f} ms at {rate:g} Hz); {rec.message}"
    )
    return {"periods": late, "ms": (rec.t[-1] - rec.t[last + 1]) * 1e3}


def watchdog_latency(tmp: Path, balance: dict) -> dict:
    """SIGKILL the loop process: the board's trip time after its last command (board clock)."""
    n = (len(balance["x0"]) - 2) // 2
    tables = {
        **({"params": balance["params"]} if "params" in balance else {}),
        "x0": list(hanging(n)),
        "setpoint": 0.7,
        "controller": {"type": "gain", "K": [30.0, 10.0] + [0.0] * (2 * n)},
        "limits": {"x_limit": 0.65, "stale_periods": 200.0},
        "hil": {"rate": 500.0, "duration": 600.0, "start": "now"},
    }
    emu = Emulator(tables, tmp)
    client = UdpTransport("127.0.0.1", emu.port)

    def info() -> dict:
        for seq in range(1, 1000):
            client.send(wire.Frame(wire.HELLO, 10**6 + seq, 0))
            got = client.receive(0.5)
            if got and got[0].type == wire.INFO:
                return wire.parse_info(got[0].payload)
        raise RuntimeError("the emulator does not answer")

    cmd = [sys.executable, "-m", "dipcontrol", "hil", "--device", emu.url, "--config", str(emu.config)]
    loop = subprocess.Popen([*PREFIX, *cmd, "--out", str(tmp / "killed")], env=ENV, stdout=subprocess.DEVNULL)
    try:
        while info()["commands"] < 1000:
            if loop.poll() is not None:
                print("SIGKILLed loop -> watchdog: not measured, the loop ended by itself first (a fault)")
                return {}
            time.sleep(0.1)
        loop.send_signal(signal.SIGKILL)
        killed = time.perf_counter()
        while info()["watchdog_trips"] == 0:
            if time.perf_counter() - killed > 10:
                raise RuntimeError("the watchdog did not trip within 10 s")
            time.sleep(0.001)
        seen = time.perf_counter() - killed
        i = info()
    finally:
        loop.kill()
        client.close()
        emu.stop()
    ms = (i["t_trip_us"] - i["t_command_us"]) / 1e3
    print(
        f"SIGKILLed loop -> watchdog: tripped {ms:.1f} ms after the last command (board clock; "
        f"timeout {i['watchdog_us'] / 1e3:g} ms); seen by a poller {seen * 1e3:.1f} ms after the kill"
    )
    return {
        "after_last_command_ms": ms,
        "seen_after_kill_ms": seen * 1e3,
        "emulator_scheduling": emu.scheduling,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="running time of each loop run (s)")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument(
        "--fifo",
        type=int,
        metavar="N",
        help="run this process and the emulator at SCHED_FIFO priority N (as a rig's loop would; root)",
    )
    parser.add_argument(
        "--rt",
        type=int,
        metavar="N",
        help="as dipcontrol hil/emulate --rt N (SCHED_FIFO N, mlockall, a core each)",
    )
    parser.add_argument(
        "--only", metavar="RUNS", help="comma-separated loop runs: balance500, balance1000, swingup"
    )
    parser.add_argument("--repeat", type=int, default=1, metavar="K", help="with --only: each run K times")
    parser.add_argument(
        "--params",
        choices=sorted(N_LINKS),
        help="balance this preset's N links instead of the double (the swing-up rows are skipped)",
    )
    args = parser.parse_args()
    balance = balance_tables(args.params)
    swing_seconds = max(args.seconds, 5.0)
    swing = {**SWINGUP, "hil": {**SWINGUP["hil"], "rate": 500.0, "duration": swing_seconds}}
    planned = None
    if args.params is None:
        planned = build_controller_for(HilScenario.from_dict(swing))  # the plan first, at normal priority
    if args.fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        except OSError as exc:
            print(f"--fifo {args.fifo} refused ({exc.strerror}): measuring at the default scheduling")
        else:
            if shutil.which("chrt"):
                PREFIX[:] = ["chrt", "-f", str(args.fifo)]
            else:
                print("no chrt: the emulator and the killed loop run at the default scheduling")
    if args.rt:
        from dipcontrol.hardware.realtime import RealtimeRequest, describe

        print(f"--rt {args.rt}: this process {describe(RealtimeRequest(args.rt, optional=True).apply())}")
        EMULATE_FLAGS[:] = ["--rt", str(args.rt), "--rt-optional"]
    mode = scheduling()
    print(
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; python {sys.version.split()[0]}; "
        f"this process: {mode}; plant {args.params or 'the double'}"
    )
    out: dict = {
        "load": os.getloadavg()[0],
        "scheduling": {"requested": f"SCHED_FIFO {args.fifo}" if args.fifo else "default", "loop": mode},
        "params": args.params or "double",
    }
    if args.only:
        runs = {
            "balance500": (balance, 500.0, args.seconds, "balance LQR 500 Hz", None),
            "balance1000": (balance, 1000.0, args.seconds, "balance LQR 1 kHz", None),
            "swingup": (swing, 500.0, swing_seconds, "swing-up TVLQR+EKF 500 Hz", planned),
        }
        with tempfile.TemporaryDirectory() as name:
            for key in args.only.split(","):
                tables, rate, seconds, label, built = runs[key]
                for k in range(args.repeat):
                    print(f"load average {os.getloadavg()[0]:.2f}")
                    out[f"{key}_{k}"] = loop_run(
                        tables, rate, seconds, Path(name), f"{label} #{k + 1}", built
                    )
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=2, default=float), encoding="utf-8")
        return
    for rate, steps in ((500.0, 5000), (1000.0, 10000)):
        j, over = bare_loop(rate, steps)
        print(f"bare sleep-then-spin {rate:6g} Hz {steps:6d} steps  jitter {stats_ms(j)}  overruns {over}")
        out[f"bare_{rate:g}"] = {
            "p99_ms": float(np.percentile(j, 99) * 1e3),
            "max_ms": float(j.max() * 1e3),
            "overruns": over,
        }
    rtt = udp_echo(2000)
    print(f"UDP echo round trip              {stats_ms(rtt)}")
    out["udp_echo"] = {"p50_ms": float(np.median(rtt) * 1e3), "p99_ms": float(np.percentile(rtt, 99) * 1e3)}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        out["balance_500"] = loop_run(balance, 500.0, args.seconds, tmp, "balance LQR 500 Hz")
        out["balance_1000"] = loop_run(balance, 1000.0, args.seconds, tmp, "balance LQR 1 kHz")
        if planned is not None:
            out["swingup_500"] = loop_run(
                swing, 500.0, swing_seconds, tmp, "swing-up TVLQR+EKF 500 Hz", planned
            )
            sim = outcome(simulate_like(HilScenario.from_dict(swing), planned), planned.x_goal)
            hil = out["swingup_500"]["outcome"]
            for name, o in (("emulator (hil)", hil), ("simulate", sim)):
                nan = float("nan")
                print(
                    f"  swing-up {name:<15} {o['status']:<12} caught at {o.get('t_caught') or nan:.3f} s, "
                    f"max |u| {o.get('max_abs_u', nan):.2f} N, max |x| {o.get('max_abs_x', nan):.3f} m"
                )
            out["swingup_simulate"] = sim
        out["fault"] = fault_latency(500.0, tmp, balance)
        out["watchdog"] = watchdog_latency(tmp, balance)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=float), encoding="utf-8")


if __name__ == "__main__":
    main()
