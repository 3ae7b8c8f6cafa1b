"""`nsf-sitl`: config validation (exit 2 with a message naming file/field/allowed), the shipped
vehicle sets, the printed port lines, and a clean stop on SIGTERM (real subprocess)."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from sitl.cli import main
from sitl.config import VehicleSetError, load_vehicle_set, parse_vehicles_spec
from sitl.ports import free_port_block

REPO = Path(__file__).resolve().parents[2]


def run_main(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(args)
    return code, capsys.readouterr().err


def test_shipped_vehicle_sets_are_valid() -> None:
    sets = sorted((REPO / "configs" / "vehicles").glob("set_*.toml"))
    assert {p.name for p in sets} >= {"set_3quad.toml", "set_2quad_1rover.toml",
                                      "set_1quad_2rover.toml"}
    for path in sets:
        cfg = load_vehicle_set(path)
        assert len(cfg.vehicles) == 3


def test_unknown_field_names_file_and_field(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "set_bad.toml"
    bad.write_text('[[vehicles]]\nkind = "quad"\nspeed = 3\n')
    code, err = run_main([str(bad)], capsys)
    assert code == 2
    assert str(bad) in err and "vehicles.0.speed" in err and "Extra inputs" in err


def test_out_of_range_and_wrong_profile(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "set_bad.toml"
    bad.write_text('[[vehicles]]\nkind = "rover"\nprofile = "ardrone2"\n'
                   '[vehicles.faults.uplink]\nloss_rate = 1.5\n')
    code, err = run_main([str(bad)], capsys)
    assert code == 2
    assert "vehicles.0.faults.uplink.loss_rate" in err and "less than or equal to 1" in err
    bad.write_text('[[vehicles]]\nkind = "rover"\nprofile = "ardrone2"\n')
    code, err = run_main([str(bad)], capsys)
    assert code == 2
    assert "vehicles.0" in err and "pioneer3dx" in err  # the allowed rover profiles listed


def test_bad_toml_missing_file_and_bad_spec(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[[vehicles]\n")
    code, err = run_main([str(broken)], capsys)
    assert code == 2 and "not valid TOML" in err
    code, err = run_main([str(tmp_path / "nope.toml")], capsys)
    assert code == 2 and "cannot read" in err
    code, err = run_main(["--vehicles", "quad,plane"], capsys)
    assert code == 2 and "'plane'" in err and "rover" in err
    code, err = run_main(["--vehicles", "rover:ardrone2"], capsys)
    assert code == 2 and "fast_rover" in err
    code, err = run_main(["--vehicles", "quad", "--speedup", "0"], capsys)
    assert code == 2 and "--speedup" in err
    code, err = run_main(["--vehicles", "quad", "--kill", "5@3"], capsys)
    assert code == 2 and "--kill" in err
    code, err = run_main(["--vehicles", "quad", "--outage", "3"], capsys)
    assert code == 2 and "START:END" in err
    code, err = run_main([], capsys)
    assert code == 2 and "--vehicles" in err


def test_bad_parameter_override_exits_2(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "set_params.toml"
    bad.write_text('[[vehicles]]\nkind = "quad"\n[vehicles.params]\nCOM_OF_LOSS_T = -4.0\n')
    code, err = run_main([str(bad)], capsys)
    assert code == 2 and "COM_OF_LOSS_T" in err


def test_vehicles_spec_parsing() -> None:
    vs = parse_vehicles_spec("quad, rover:fast_rover,quad:ardrone2")
    assert [v["kind"] for v in vs] == ["quad", "rover", "quad"]
    assert vs[1]["profile"] == "fast_rover"
    assert vs[2]["position_enu_m"] == (6.0, 0.0, 0.0)
    with pytest.raises(VehicleSetError, match="comma-separated"):
        parse_vehicles_spec("quad,,rover")


def _readline(proc: subprocess.Popen[str], within_s: float) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], within_s)
    if not ready:
        pytest.fail(f"nsf-sitl printed nothing within {within_s} s")
    return proc.stdout.readline()


def test_cli_runs_prints_ports_answers_and_stops_on_sigterm() -> None:
    base = free_port_block(4)
    listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listen.bind(("127.0.0.1", base + 2))  # vehicle 0's remote port
    listen.settimeout(5.0)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "--vehicles", "quad,rover", "--speedup", "5",
         "--base-bind-port", str(base), "--base-remote-port", str(base + 2)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        # Both lines are printed together: the second is already buffered after the first.
        assert proc.stdout is not None
        lines = [_readline(proc, 20.0), proc.stdout.readline()]
        assert f"127.0.0.1:{base}" in lines[0] and f"127.0.0.1:{base + 2}" in lines[0]
        assert "sysid 2 rover" in lines[1]
        data, _addr = listen.recvfrom(4096)
        parser: Any = common.MAVLink(None, 255, 190)
        parser.robust_parsing = True
        msgs = parser.parse_buffer(data) or []
        assert msgs and msgs[0].get_srcSystem() == 1
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert "stopped at sim time" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        listen.close()
