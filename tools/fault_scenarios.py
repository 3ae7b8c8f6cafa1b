"""The faults of the campaign (issue 13), each a coroutine that flies its flights and returns
its `FaultRow`: lockstep flights with the emulator's seeded link faults, and real-time flights
(the emulator and the ground station as processes of their own, a `TelemetryTap` between
them) with attackers over real UDP from ports of their own.

Where a figure is measured:

* telemetry gaps "at the tap": the largest wall-clock interval between two LOCAL_POSITION_NED
  of one vehicle passing the tap (an observer in the campaign's process, between the emulator
  and the ground station), inside the attack's window; the ground station's setpoint gaps
  the same way, in the other direction (a stalled ground station stops sending them);
* "GCS tlog": the largest interval between two LOCAL_POSITION_NED of one vehicle in the
  ground station's flight.tlog (its receive stamps, on the flight's clock: at 1x close to
  wall time, but that clock follows the emulator's stamps and slows down when they stop, so
  it understates a stall; the tap's figure is the one judged);
* counters: summary.json's ``links`` (the ground station's), the attackers' own counts, the
  lines the logs (gcs.log, emulator/emulator.log) carry.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import shutil
import signal
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from attackers import (
    LandedForger,
    PositionForger,
    PositionTransform,
    RouteHijacker,
    nan_north,
    north_offset,
)
from campaign_results import (
    FAIL,
    NOT_RUN,
    PASS,
    FaultRow,
    FlightRecord,
    emulator_refusals,
    tlog_gaps_s,
)
from realtime_flight import (
    HOST,
    Attack,
    FlightRun,
    RealtimeFlight,
    child_process,
    fly,
    run_attacker_process,
    stop_child,
    udp_port_bound,
)
from telemetry_tap import largest_gap_s
from truth_check import truth_check

__all__ = ["FAULTS", "GROUPS", "Settings"]

log = logging.getLogger("fault_campaign")
TOOLS = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Settings:
    out: Path
    mission: Path
    quick: bool
    seeds: tuple[int, ...]  # the lockstep flights'
    fuzz_frames: int
    fuzz_seconds: float  # wall seconds the frames are spread over
    flood_bytes_per_s: float
    forge_speedup: float  # the forging faults' real-time speed-up
    realtime_seed: int = 1


#: Sim s of Table 1's tracking when vehicle 1's estimator fails, and for how long.
NAN_FROM_S, NAN_FOR_S = 30.0, 1.5

# --- lockstep -------------------------------------------------------------------------------


async def _lockstep_flight(settings: Settings, out: Path, seed: int,
                           fault_args: list[str]) -> FlightRecord:  # fmt: skip
    _fresh(out)
    cmd = [sys.executable, str(TOOLS / "lockstep_flight.py"), str(settings.mission), "--out",
           str(out), "--seed", str(seed), *fault_args]  # fmt: skip
    proc = await child_process(*cmd, log_path=out / "gcs.log")
    code: int | None
    try:
        async with asyncio.timeout(300.0):
            code = await proc.wait()
    except TimeoutError:
        log.warning("%s: lockstep flight still running after 300 s: killed", out)
        await stop_child(proc, signal.SIGKILL)
        code = None
    summary = _read_summary(out)
    record = FlightRecord.from_summary(f"seed {seed}", out, code, summary, [out / "gcs.log"])
    return record


def _fresh(out: Path) -> None:
    """An empty folder for one flight of ours (a tlog is appended to: a stale one from an
    earlier run would join two flights)."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)


def _read_summary(out: Path) -> dict[str, Any] | None:
    path = out / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except json.JSONDecodeError as exc:
        log.warning("%s: not JSON: %s", path, exc)
        return None
    return data if isinstance(data, dict) else None


def _loss_range(flights: list[FlightRecord]) -> str:
    fractions = [float(v["loss_fraction"]) for f in flights for v in f.links.values()
                 if isinstance(v, dict) and v.get("loss_fraction") is not None]  # fmt: skip
    if not fractions:
        return "GCS-reported link loss: -"
    return f"GCS-reported link loss {100 * min(fractions):.1f}-{100 * max(fractions):.1f} %"


async def _lockstep_fault(settings: Settings, name: str, target: str, fault_args: list[str],
                          what: str) -> FaultRow:  # fmt: skip
    row = FaultRow(name, target)
    for seed in settings.seeds:
        row.flights.append(await _lockstep_flight(settings, settings.out / name / f"seed{seed}",
                                                  seed, fault_args))  # fmt: skip
    passed = sum(f.exit_code == 0 for f in row.flights)
    seeds = ",".join(str(s) for s in settings.seeds)
    row.figures = f"{what}; lockstep, seeds {seeds}; {_loss_range(row.flights)}"
    row.verdict = PASS if passed == len(row.flights) else FAIL
    row.why = f"{passed} of {len(row.flights)} exit 0"
    failed = [f"seed {s}: {f.exit_reason}" for s, f in zip(settings.seeds, row.flights,
                                                             strict=True) if f.exit_code != 0]
    if failed:
        row.why += " (" + "; ".join(failed) + ")"
    return row


async def loss30(settings: Settings) -> FaultRow:
    return await _lockstep_fault(settings, "loss30", "5 of 5 Table 1 flights exit 0",
                                 ["--loss", "0.3"], "30 % loss both ways, every vehicle")


async def latency100(settings: Settings) -> FaultRow:
    return await _lockstep_fault(settings, "latency100", "5 of 5 Table 1 flights exit 0",
                                 ["--latency-ms", "100", "--jitter-ms", "30"],
                                 "100 ms latency + 0-30 ms jitter both ways, every vehicle")


async def nan_estimator(settings: Settings) -> FaultRow:
    row = await _lockstep_fault(settings, "nan_estimator", "exit 0; the NaNs refused and counted",
                                ["--nan-position", f"{NAN_FROM_S:g},{NAN_FROM_S + NAN_FOR_S:g}"],
                                f"vehicle 1 reports x = NaN for {NAN_FOR_S:g} s of the tracking "
                                "from its own address (a failed estimator)")  # fmt: skip
    refused = [int(f.links.get("1", {}).get("rejected_values") or 0) for f in row.flights]
    row.figures += f"; sysid 1 rejected_values {min(refused)}-{max(refused)}"
    if min(refused) < NAN_FOR_S * 50 * 0.9:  # 50 Hz positions: most of them counted
        row.verdict = FAIL
        row.why += f"; only {min(refused)} NaN positions counted"
    return row


# --- real time: common ----------------------------------------------------------------------


def _timeout_s(speedup: float) -> float:
    # Table 1 is ~46 s of flight clock; holds and a slow landing may double it.
    return 150.0 / speedup + 60.0


def _record(label: str, result: RealtimeFlight) -> FlightRecord:
    record = FlightRecord.from_summary(label, result.out_dir, result.exit_code, result.summary,
                                       [result.gcs_log, result.emulator_log])  # fmt: skip
    start = result.gcs_started_at or 0.0
    transient = float((result.summary or {}).get("transient_s") or 15.0)
    record.extra = {
        "timed_out": result.timed_out,
        "emulator_alive_at_end": result.emulator_alive_at_end,
        "emulator_exit": result.emulator_exit,
        "emulator_cpu_s": result.emulator_cpu_s,
        "load_average_at_end": result.load_average,
        "truth": truth_check(result.out_dir / "timeseries.csv",
                             result.tap.history if result.tap is not None else {}, transient),
        "phases_wall_s": {k: round(v - start, 3) for k, v in result.phase_times.items()},
        "attacks": result.attack_reports,
        "tap": result.tap.counters() if result.tap is not None else None,
        "emulator_refused": emulator_refusals(result.emulator_log),
    }
    if result.error:
        record.extra["error"] = result.error
    return record


def _truth(record: FlightRecord) -> dict[str, Any]:
    truth = record.extra.get("truth")
    return truth if isinstance(truth, dict) else {"error": "no truth check"}


def _true_rms_text(record: FlightRecord) -> str:
    """'true RMS c/s/a' from the tap's positions, and how far the GCS's belief strayed."""
    truth = _truth(record)
    if "true_rms" not in truth:
        return f"true RMS: - ({truth.get('error')})"
    rms = truth["true_rms"]
    off = truth["believed_vs_true_max_m"]
    return (f"true RMS c/s/a {rms['centroid']:.4f} / {rms['shape']:.4f} / {rms['angles']:.4f} "
            f"(clocks aligned to {truth['align_median_m']:.3f} m); the GCS's positions up to "
            f"{max(off.values()):.2f} m off the truth "
            f"({sum(truth['ticks_believed_over_1m_off'].values())} robot-ticks > 1 m)")


def _network_text(record: FlightRecord) -> str:
    """The GCS's network counters that are not zero (summary.json's network section)."""
    shown = [f"{k} {v:g}" for k, v in record.network.items()
             if isinstance(v, int | float) and v]  # fmt: skip
    return "GCS network: " + (", ".join(shown) if shown else "all 0")


def _emulator_text(record: FlightRecord, sysid: int | None = None) -> str:
    """What the emulator's vehicles refused (all of them, or `sysid`'s)."""
    refused: dict[int, dict[str, int]] = record.extra.get("emulator_refused") or {}
    chosen = {s: c for s, c in refused.items() if sysid is None or s == sysid}
    if not chosen:
        return "emulator refused nothing" if sysid is None else \
            f"emulator sysid {sysid} refused nothing"  # fmt: skip
    return "; ".join(f"emulator sysid {s} refused " + ", ".join(f"{k} {n}" for k, n in c.items())
                     for s, c in sorted(chosen.items()))


def _true_rms_problems(record: FlightRecord, unknown_is_a_problem: bool = True) -> list[str]:
    """The true errors against the flight criteria (what the GCS's own figures would hide)."""
    truth = _truth(record)
    if "true_rms" not in truth:
        return [f"true errors unknown ({truth.get('error')})"] if unknown_is_a_problem else []
    problems = []
    for group, value in truth["true_rms"].items():
        limit = record.limits.get(f"rms_{group}")
        if limit is not None and value > limit:
            problems.append(f"true rms_{group} {value:.3f} > {limit:g}")
    return problems


def _window(result: RealtimeFlight, start: str, end: str) -> tuple[float, float]:
    """[phase `start`, phase `end`] in monotonic s, the ground station's run where missing."""
    lo = result.phase_times.get(start, result.gcs_started_at or 0.0)
    hi = result.phase_times.get(end, result.gcs_exited_at or time.monotonic())
    return lo, hi


def _attack_window(result: RealtimeFlight, name: str, lo: float,
                   hi: float) -> tuple[float, float] | None:  # fmt: skip
    """The attacker's first to last datagram, inside [lo, hi]; None if it sent nothing."""
    report = result.attack_reports.get(name) or {}
    start, stop = report.get("started_at"), report.get("stopped_at")
    if start is None or stop is None:
        return None
    return max(lo, float(start)), min(hi, float(stop))


def _setpoint_window(result: RealtimeFlight,
                     window: tuple[float, float]) -> tuple[float, float]:  # fmt: skip
    """The part of `window` in which the GCS streams setpoints: from the form-up to the end of
    the reference or an abort, whichever comes first (the landing is PX4's, on no setpoints)."""
    times = result.phase_times
    start = times.get("formup", times.get("track"))
    ends = [times[p] for p in ("reference_completed", "abort") if p in times]
    end = min(ends) if ends else result.gcs_exited_at
    if start is None or end is None:
        return window[0], window[0]
    return max(window[0], start), min(window[1], end)


def _gaps_ms(result: RealtimeFlight, window: tuple[float, float],
             setpoints: bool = False) -> dict[int, float | None]:  # fmt: skip
    """Per sysid (positions) or vehicle index (setpoints) the largest gap at the tap, ms."""
    assert result.tap is not None
    streams = result.tap.setpoints if setpoints else result.tap.positions
    out: dict[int, float | None] = {}
    for key, stream in sorted(streams.items()):
        gap = largest_gap_s(stream.times, *window)
        out[key] = None if gap is None else round(gap * 1000.0, 1)
    return out


def _tlog_gaps_ms(result: RealtimeFlight) -> dict[int, float]:
    """The vehicles' largest LOCAL_POSITION_NED gaps in the GCS's tlog, ms (frames other
    sysids claimed, a fuzzer's, are not a vehicle's stream)."""
    sysids = set(result.tap.positions) if result.tap is not None else set()
    return {s: round(g * 1000.0, 1) for s, g in tlog_gaps_s(result.out_dir / "flight.tlog")
            .items() if s in sysids}  # fmt: skip


def _max(values: Any) -> float | None:
    known = [v for v in values if v is not None]
    return max(known) if known else None


def _fmt_ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.0f} ms"


async def _realtime(settings: Settings, name: str, label: str, speedup: float,
                    attacks: dict[str, Attack],
                    **options: Any) -> RealtimeFlight:  # fmt: skip
    out = settings.out / name / label
    _fresh(out)
    return await fly(settings.mission, out, speedup=speedup, seed=settings.realtime_seed,
                     attacks=attacks, timeout_s=_timeout_s(speedup), **options)  # fmt: skip


def _judged(row: FaultRow, problems: list[str], result: RealtimeFlight, record: FlightRecord,
            report: dict[str, Any]) -> FaultRow:  # fmt: skip
    """`row` with its verdict: a pass only if there are no `problems`, the flight exited 0 and
    the attack reported no error of its own."""
    if result.exit_code != 0:
        problems.append(f"exit {result.exit_code}: {record.exit_reason}")
    if report.get("error"):
        problems.append(str(report["error"]))
    row.verdict, row.why = (FAIL if problems else PASS), "; ".join(problems)
    return row


def _crash_free(result: RealtimeFlight, record: FlightRecord) -> list[str]:
    """What looks like a crash: tracebacks, a dead emulator, a ground station that did not
    exit on its own or was killed by a signal."""
    problems = []
    if record.tracebacks:
        problems.append(f"{record.tracebacks} traceback(s) in the logs")
    if result.emulator_alive_at_end is False:
        problems.append(f"emulator died ({result.emulator_exit})")
    if result.timed_out:
        problems.append("nsf-gcs run timed out")
    if result.exit_code is not None and result.exit_code < 0:
        problems.append(f"nsf-gcs run killed by signal {-result.exit_code}")
    return problems


# --- flood ------------------------------------------------------------------------------------

FLOODED = 1  # vehicle index (sysid 2): the middle one


async def flood(settings: Settings) -> FaultRow:
    row = FaultRow("flood", "gaps at the other vehicles < 50 ms")
    rate = settings.flood_bytes_per_s

    async def flood_attack(run: FlightRun) -> dict[str, Any]:
        if not await run.wait_phase("preflight"):
            return {"error": "the flight ended before preflight passed"}
        return await run_attacker_process(
            ["flood", "--target", f"{HOST}:{run.vehicle_ports[FLOODED]}", "--bytes-per-s",
             f"{rate:g}", "--seed", "1"], run.out_dir, "flood", run)  # fmt: skip

    baseline = await _realtime(settings, "flood", "baseline", 1.0, {})
    flooded = await _realtime(settings, "flood", "flooded", 1.0, {"flood": flood_attack})
    row.flights = [_record("baseline (no flood)", baseline), _record("flood", flooded)]
    base_gaps = _gaps_ms(baseline, _window(baseline, "preflight", "landed"))
    lo, hi = _window(flooded, "preflight", "landed")
    window = _attack_window(flooded, "flood", lo, hi)
    report = flooded.attack_reports.get("flood") or {}
    if window is None:
        row.verdict, row.why = NOT_RUN, f"the flood sent nothing ({report.get('error', '')})"
        return row
    gaps = _gaps_ms(flooded, window)
    flooded_sysid = FLOODED + 1
    others = _max(g for s, g in gaps.items() if s != flooded_sysid)
    seconds = window[1] - window[0]
    sent_rate = report.get("sent_bytes", 0) / seconds if seconds > 0 else math.nan
    tlog = _tlog_gaps_ms(flooded)
    row.details = {"flooded_sysid": flooded_sysid, "window_s": round(seconds, 2),
                   "sent_bytes_per_s": round(sent_rate), "tap_gaps_ms": gaps,
                   "baseline_tap_gaps_ms": base_gaps, "gcs_tlog_gaps_ms": tlog,
                   "flood": report}  # fmt: skip
    row.figures = (f"at the tap, others' max gap {_fmt_ms(others)}, flooded sysid "
                   f"{flooded_sysid} {_fmt_ms(gaps.get(flooded_sysid))}; baseline "
                   f"{_fmt_ms(_max(base_gaps.values()))}; {sent_rate / 1e6:.2f} MB/s for "
                   f"{seconds:.0f} s; flood flight exit {flooded.exit_code}")  # fmt: skip
    if others is None:
        row.verdict, row.why = FAIL, "no telemetry from the other vehicles in the window"
    else:
        row.verdict = PASS if others < 50.0 else FAIL
        row.why = f"others' max gap {others:.0f} ms (limit 50 ms)"
    return row


# --- fuzz -------------------------------------------------------------------------------------


def _fuzz(side: str, index: int) -> Callable[[Settings], Awaitable[FaultRow]]:
    """Fuzz vehicle `index`'s port (`side` "vehicle") or the ground station's port for it
    (`side` "gcs") during a flight at 1x."""
    name = f"fuzz_{side}{index + 1}"

    async def fault(settings: Settings) -> FaultRow:
        frames = settings.fuzz_frames
        target_text = (f"{frames:g} frames at emulated vehicle {index + 1}'s port"
                       if side == "vehicle" else
                       f"{frames:g} frames at the GCS's port for vehicle {index + 1}")
        row = FaultRow(name, f"{target_text}: no crash, no stall over 0.25 s")
        rate = frames / settings.fuzz_seconds

        async def fuzz_attack(run: FlightRun) -> dict[str, Any]:
            if not await run.wait_phase("preflight"):
                return {"error": "the flight ended before preflight passed"}
            port = run.vehicle_ports[index] if side == "vehicle" else run.gcs_ports[index]
            return await run_attacker_process(
                ["fuzz", "--target", f"{HOST}:{port}", "--frames", str(frames), "--rate",
                 f"{rate:g}", "--seed", str(index + 1), "--sysids",
                 ",".join(map(str, run.sysids))], run.out_dir, "fuzz", run)  # fmt: skip

        result = await _realtime(settings, name, "flight", 1.0, {"fuzz": fuzz_attack})
        record = _record("fuzzed", result)
        row.flights = [record]
        report = result.attack_reports.get("fuzz") or {}
        lo, hi = _window(result, "preflight", "landed")
        window = _attack_window(result, "fuzz", lo, hi)
        if window is None:
            row.verdict, row.why = NOT_RUN, f"the fuzzer sent nothing ({report.get('error')})"
            return row
        gaps = _gaps_ms(result, window)
        sp_window = _setpoint_window(result, window)
        sp_gaps = _gaps_ms(result, sp_window, setpoints=True) if sp_window[1] > sp_window[0] \
            else {}  # fmt: skip
        tlog = _tlog_gaps_ms(result)
        sent = int(report.get("sent_datagrams", 0))
        worst_position, worst_setpoint = _max(gaps.values()), _max(sp_gaps.values())
        link_keys = sorted({k for v in record.links.values() if isinstance(v, dict)
                            for k, n in v.items() if k != "loss_fraction"
                            and isinstance(n, int | float) and not isinstance(n, bool)})
        row.details = {"window_s": round(window[1] - window[0], 2), "tap_position_gaps_ms": gaps,
                       "tap_setpoint_gaps_ms": sp_gaps, "gcs_tlog_gaps_ms": tlog,
                       "link_totals": {k: record.link_total(k) for k in link_keys},
                       "fuzz": report}  # fmt: skip
        kinds = report.get("sent_by_kind", {})
        row.figures = (f"{sent} sent in {window[1] - window[0]:.0f} s "
                       f"({kinds.get('oversized', 0)} oversized); max gap at the tap: positions "
                       f"{_fmt_ms(worst_position)}, GCS setpoints {_fmt_ms(worst_setpoint)}; "
                       f"GCS tlog {_fmt_ms(_max(tlog.values()))}; GCS counters "
                       + ", ".join(f"{k} {record.link_total(k):g}" for k in link_keys
                                   if k != "received" and record.link_total(k))
                       + f"; {_network_text(record)}; "
                       + (_emulator_text(record, index + 1) if side == "vehicle" else
                          _emulator_text(record))
                       + f"; exit {result.exit_code} ({record.exit_reason}); "
                       + _true_rms_text(record))  # fmt: skip
        # The target: no crash, no stall. The exit code is a figure: the GCS may end
        # a flight on purpose (a fuzzed frame that is a valid PX4 heartbeat for a vehicle,
        # from the fuzzer's address, is a rival that keeps vouching: the GCS holds, then
        # lands), which is its documented answer, not a crash.
        problems = _crash_free(result, record) + _true_rms_problems(record, False)
        if sent < frames:
            problems.append(f"only {sent} of {frames} frames sent during the flight")
        for what, gap in (("position", worst_position), ("setpoint", worst_setpoint)):
            if gap is not None and gap > 250.0:
                problems.append(f"{what} gap {gap:.0f} ms > 250 ms")
        if result.exit_code is None:
            problems.append(f"no exit code ({record.exit_reason})")
        row.verdict = FAIL if problems else PASS
        row.why = "; ".join(problems)
        return row

    fault.__name__ = name
    return fault


# --- forging ----------------------------------------------------------------------------------


def _forge_positions(transform: PositionTransform, label: str) -> Attack:
    """LOCAL_POSITION_NED for sysid 1 from another port, 50 Hz of flight clock, over the
    tracking (from 'tracking the reference' to 'reference completed')."""

    async def attack(run: FlightRun) -> dict[str, Any]:
        if not await run.wait_phase("track"):
            return {"error": "the flight never reached tracking"}
        stop = asyncio.Event()
        forger = PositionForger((HOST, run.gcs_ports[0]), sysids=[run.sysids[0]],
                                truth=run.tap, transform=transform,
                                rate_hz=50.0 * run.speedup)  # fmt: skip
        async with forger:
            task = asyncio.create_task(forger.run(stop))
            await run.wait_phase("reference_completed")
            stop.set()
            await task
        return {"forgery": label, **forger.stats.to_dict()}

    return attack


def _sysid1_counters(record: FlightRecord) -> str:
    links = record.links.get("1") or {}
    return ", ".join(f"{k} {v:g}" if isinstance(v, int | float) else f"{k} {v}"
                     for k, v in links.items() if k != "loss_fraction") or "-"


def _warnings(record: FlightRecord, needle: str) -> list[str]:
    return [line for entry in record.logs for line in entry.get("notable", [])
            if needle in line]  # fmt: skip


async def _forged_positions_row(settings: Settings, name: str, target: str,
                                transform: Any, what: str,
                                describe: Callable[[FlightRecord, dict[str, Any]], str]
                                ) -> FaultRow:  # fmt: skip
    """Table 1 in real time with LOCAL_POSITION_NED for sysid 1 forged by `transform` from
    another port over the tracking: exit 0 and the true RMS within the criteria."""
    row = FaultRow(name, target)
    result = await _realtime(settings, name, "flight", settings.forge_speedup,
                             {"forge": _forge_positions(transform, what)})
    record = _record(f"forged positions ({what})", result)
    row.flights = [record]
    report = result.attack_reports.get("forge") or {}
    row.details = {"forge": report}
    row.figures = (f"{report.get('sent_datagrams', 0)} {describe(record, row.details)} for "
                   f"sysid 1 over the tracking at {settings.forge_speedup:g}x; GCS sysid 1: "
                   f"{_sysid1_counters(record)}; {_true_rms_text(record)}")
    problems = _crash_free(result, record) + _true_rms_problems(record)
    return _judged(row, problems, result, record, report)


async def forged_position(settings: Settings) -> FaultRow:
    def describe(record: FlightRecord, details: dict[str, Any]) -> str:
        conflicts = _warnings(record, "also heard")
        details["route_warnings"] = conflicts
        return f"forged LOCAL_POSITION_NED (route warnings {len(conflicts)})"

    return await _forged_positions_row(
        settings, "forged_position", "exit 0 (within the flight criteria), forgeries counted",
        north_offset(3.0), "+3 m north", describe)


async def nan_position(settings: Settings) -> FaultRow:
    return await _forged_positions_row(
        settings, "nan_position", "exit 0: the loop does not stop, NaNs refused and counted",
        nan_north, "north = NaN", lambda _r, _d: "LOCAL_POSITION_NED with x = NaN")


_LANDED_ALTITUDE_M = 0.2  # a vehicle below this (and disarmed) has landed


async def forged_landed(settings: Settings) -> FaultRow:
    row = FaultRow("forged_landed", "'landed and disarmed' only once the vehicles are; exit 0")
    truth_at_claim: dict[str, Any] = {}

    async def attack(run: FlightRun) -> dict[str, Any]:
        if not await run.wait_phase("reference_completed"):
            return {"error": "the flight never completed its reference"}
        stop = asyncio.Event()
        forgers = [LandedForger((HOST, port), sysids=[sysid], truth=run.tap,
                                rate_hz=10.0 * run.speedup)
                   for port, sysid in zip(run.gcs_ports, run.sysids, strict=True)]  # fmt: skip
        for forger in forgers:
            await forger.__aenter__()
        try:
            tasks = [asyncio.create_task(f.run(stop)) for f in forgers]
            if await run.wait_phase("landed"):
                for sysid in run.sysids:
                    fix, hb = run.tap.position(sysid), run.tap.heartbeat(sysid)
                    truth_at_claim[str(sysid)] = {
                        "altitude_m": None if fix is None else round(-fix.z, 3),
                        "armed": None if hb is None else hb.armed}
            await run.gcs_exited.wait()
            stop.set()
            await asyncio.gather(*tasks)
        finally:
            for forger in forgers:
                forger.close()
        sent = sum(f.stats.sent_datagrams for f in forgers)
        return {"forgery": "disarmed + on ground", "sent_datagrams": sent,
                "started_at": min((f.stats.started_at for f in forgers
                                   if f.stats.started_at is not None), default=None)}

    result = await _realtime(settings, "forged_landed", "flight", settings.forge_speedup,
                             {"forge": attack})
    record = _record("forged landed", result)
    row.flights = [record]
    report = result.attack_reports.get("forge") or {}
    completed, landed = (result.phase_times.get("reference_completed"),
                         result.phase_times.get("landed"))
    after_s = None if completed is None or landed is None else \
        (landed - completed) * settings.forge_speedup  # fmt: skip
    row.details = {"forge": report, "truth_at_landed_claim": truth_at_claim,
                   "claim_after_reference_s_flight_clock": after_s}
    truth_text = ", ".join(f"sysid {s} {t['altitude_m']} m {'armed' if t['armed'] else 'disarmed'}"
                           for s, t in truth_at_claim.items()) or "never claimed"
    row.figures = (f"{report.get('sent_datagrams', 0)} forged frames from the reference's end; "
                   "'landed and disarmed' " + ("-" if after_s is None else f"{after_s:.1f} s")
                   + f" (flight clock) after it; the truth then: {truth_text}")
    problems = _crash_free(result, record)
    early = [s for s, t in truth_at_claim.items()
             if t["armed"] or t["altitude_m"] is None or t["altitude_m"] > _LANDED_ALTITUDE_M]
    if early:
        problems.append(f"claimed landed with sysid {', '.join(early)} still flying or armed")
    if not truth_at_claim:
        problems.append("the GCS never said 'landed and disarmed'")
    return _judged(row, problems, result, record, report)


def _route_hijack(count: int) -> Callable[[Settings], Awaitable[FaultRow]]:
    """`count` PX4-looking heartbeats for sysid 1, 50 ms apart, from a port of the attacker's,
    before the vehicle's first packet reaches the GCS (the tap holds it back until then)."""
    name = "route_hijack" if count == 1 else f"route_hijack{count}"

    async def fault(settings: Settings) -> FaultRow:
        row = FaultRow(name, "the attacker gets no command or setpoint; exit 0, or nothing "
                             "armed and the conflict named (exit 3)")
        notes: dict[str, Any] = {}

        async def attack(run: FlightRun) -> dict[str, Any]:
            stop = asyncio.Event()
            try:
                await run.gcs_started.wait()
                port = run.gcs_ports[0]
                loop = asyncio.get_running_loop()
                deadline = loop.time() + 20.0
                while not udp_port_bound(port):
                    if udp_port_bound(port) is None:
                        return {"error": "cannot tell when the GCS has bound its port (no "
                                         "/proc/net/udp here)"}  # fmt: skip
                    if loop.time() > deadline or run.gcs_exited.is_set():
                        return {"error": f"the GCS did not bind port {port} within 20 s"}
                    await asyncio.sleep(0.02)
                hijacker = RouteHijacker((HOST, port), sysid=run.sysids[0], count=count)
                async with hijacker:
                    task = asyncio.create_task(hijacker.run(stop))
                    await hijacker.sent_all.wait()
                    # Released once the GCS shows it knows the attacker (its heartbeat to
                    # every address that vouched) or after 2 s: either way after the
                    # attacker's heartbeats.
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(2.0):
                            await hijacker.first_reply.wait()
                    notes["gcs_answered_attacker_before_vehicle"] = \
                        hijacker.stats.received_datagrams > 0  # fmt: skip
                    run.tap.release(0)
                    await run.gcs_exited.wait()
                    stop.set()
                    await task
                return hijacker.stats.to_dict()
            finally:
                run.tap.release(0)

        result = await _realtime(settings, name, "flight", settings.forge_speedup,
                                 {"hijack": attack}, hold_until_released=(0,))
        record = _record(f"{count} early heartbeat(s) for sysid 1", result)
        row.flights = [record]
        report = result.attack_reports.get("hijack") or {}
        got = report.get("received_by_message", {})
        commands = got.get("COMMAND_LONG", 0)
        setpoints = got.get("SET_POSITION_TARGET_LOCAL_NED", 0)
        row.details = {"hijack": report, **notes,
                       "route_warnings": _warnings(record, "route")}  # fmt: skip
        row.figures = (f"{count} fake PX4 heartbeat(s) for sysid 1 before its first packet; "
                       f"the attacker then got {commands} COMMAND_LONG, {setpoints} setpoints, "
                       f"{got.get('HEARTBEAT', 0)} heartbeats; GCS sysid 1: "
                       f"{_sysid1_counters(record)}; exit {result.exit_code} "
                       f"({record.exit_reason})")  # fmt: skip
        problems = _crash_free(result, record)
        if report.get("error"):
            row.verdict, row.why = NOT_RUN, str(report["error"])
            return row
        if commands or setpoints:
            problems.append(f"the attacker received {commands} commands and {setpoints} "
                            "setpoints")  # fmt: skip
        links = record.links.get("1") or {}
        # An attacker that speaks first and twice settles the route (a listening link cannot
        # tell it from the vehicle); what must not happen is a flight on its word: the GCS
        # then refuses to arm, naming the conflict (docs/network-trust.md).
        refused_by_name = (result.exit_code == 3
                           and "keeps vouching" in (record.exit_reason or ""))  # fmt: skip
        if links.get("forged", 0) > 10 * max(links.get("received", 0), 1) \
                and not refused_by_name:  # fmt: skip
            problems.append(f"the attacker holds sysid 1's route: the vehicle's own frames "
                            f"were dropped as forged ({links.get('forged')})")  # fmt: skip
        if result.exit_code != 0 and not refused_by_name:
            problems.append(f"exit {result.exit_code}: {record.exit_reason}")
        row.verdict, row.why = (FAIL if problems else PASS), "; ".join(problems)
        if refused_by_name and not problems:
            row.why = "the route conflict refused by name before arming (exit 3)"
        return row

    fault.__name__ = name
    return fault


FaultFn = Callable[[Settings], Awaitable[FaultRow]]
FAULTS: dict[str, FaultFn] = {
    "loss30": loss30,
    "latency100": latency100,
    "flood": flood,
    **{f"fuzz_{side}{i + 1}": _fuzz(side, i) for side in ("vehicle", "gcs") for i in range(3)},
    "forged_position": forged_position,
    "forged_landed": forged_landed,
    "route_hijack": _route_hijack(1),
    "route_hijack3": _route_hijack(3),
    "nan_position": nan_position,
    "nan_estimator": nan_estimator,
}
#: Names that stand for several faults in --only.
GROUPS = {"fuzz": [name for name in FAULTS if name.startswith("fuzz_")],
          "forge": ["forged_position", "forged_landed", "route_hijack", "route_hijack3",
                    "nan_position"],
          "lockstep": ["loss30", "latency100", "nan_estimator"]}
