"""The tlog writer produces files pymavlink's own reader (and mavlogdump.py) accept."""

import subprocess
import sys
from pathlib import Path

from pymavlink import mavutil  # allowed in tests only: proves format compatibility
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.messages import gcs_heartbeat
from nsf_gcs.mavlink.tlog import TlogWriter


def frames(n: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, 1, 1)
    out = []
    for i in range(n):
        out.append(mavlink.MAVLink_local_position_ned_message(i, float(i), 0, 0, 0, 0, 0).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def test_round_trip_through_mavutil(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    t0 = 1_700_000_000.0
    with TlogWriter(path) as tlog:
        for i, f in enumerate(frames(5)):
            tlog.write(f, wall_time_s=t0 + i * 0.1)
        tlog.write(gcs_heartbeat().pack(mavlink.MAVLink(None, 255, 190)), wall_time_s=t0 + 1)
    conn = mavutil.mavlink_connection(str(path))
    got = []
    while (m := conn.recv_match()) is not None:
        got.append(m)
    conn.close()
    assert [m.get_type() for m in got] == ["LOCAL_POSITION_NED"] * 5 + ["HEARTBEAT"]
    assert [m.x for m in got[:5]] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert abs(got[2]._timestamp - (t0 + 0.2)) < 1e-5
    assert got[5].get_srcSystem() == 255


def test_mavlogdump_reads_it(tmp_path: Path) -> None:
    path = tmp_path / "dump.tlog"
    with TlogWriter(path) as tlog:
        for f in frames(3):
            tlog.write(f)
    # The tool as a module of pymavlink: its script lies in the venv that installed pymavlink.
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                          "LOCAL_POSITION_NED", str(path)],
                         capture_output=True, text=True, timeout=60, check=True).stdout  # fmt: skip
    assert out.count("LOCAL_POSITION_NED") == 3


def test_buffered_until_due_then_flushed(tmp_path: Path) -> None:
    now = [0.0]
    path = tmp_path / "buf.tlog"
    tlog = TlogWriter(path, flush_interval_s=0.5, monotonic=lambda: now[0])
    f = frames(1)[0]
    tlog.write(f, wall_time_s=1.0)
    assert path.stat().st_size == 0  # buffered
    now[0] = 0.4
    assert not tlog.flush_if_due()
    now[0] = 0.6
    assert tlog.flush_if_due()
    assert path.stat().st_size == 8 + len(f)  # visible to another reader without close()
    tlog.close()
    assert tlog.closed


def test_big_buffer_flushes_by_size(tmp_path: Path) -> None:
    path = tmp_path / "size.tlog"
    tlog = TlogWriter(path, max_buffer_bytes=100, monotonic=lambda: 0.0)
    for f in frames(4):
        tlog.write(f)
    assert path.stat().st_size >= 100
    tlog.close()


def test_records_of_one_wall_time_share_its_stamp_and_others_get_their_own(
        tmp_path: Path) -> None:  # fmt: skip
    path = tmp_path / "stamps.tlog"
    times = [1_700_000_000.25, 1_700_000_000.25, 1_700_000_000.5, 1_700_000_000.25]
    fs = frames(len(times))
    with TlogWriter(path) as tlog:
        for t, f in zip(times, fs, strict=True):
            tlog.write(f, wall_time_s=t)
    expected = b"".join(int(t * 1e6).to_bytes(8, "big") + f for t, f in zip(times, fs,
                                                                             strict=True))
    assert path.read_bytes() == expected
