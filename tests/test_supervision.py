"""Supervision: the restart rules alone, then real processes that stall (SIGSTOP), crash, fail at
start, finish, and a second robot that asks for an endpoint already taken."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from schemas import Health, decode
from service.config.supervisor import SupervisorSettings
from service.errors import EXIT_CANNOT_START
from service.restart_policy import Child, RestartPolicy
from service.runtime.children import descendants
from tests.conftest import ROOT, session, wait_for, write_config

ONLY_LASER = ("[workers.fusion]\nenabled = false\n[workers.radar]\nenabled = false\n[workers.detect]\nenabled = false\n"
              "[[sensors]]\nname = \"laser0\"\nkind = \"sim_laser\"\n")


def policy(**settings: object) -> RestartPolicy:
    return RestartPolicy(SupervisorSettings.model_validate(settings))


def _crash(p: RestartPolicy, c: Child, times: list[float]) -> list[float]:
    """Start and crash ``c`` at each time (it runs 0.5 s): the back-off after each crash."""
    backoffs = []
    for t in times:
        p.started(c, 100, t)
        p.exited(c, -9, t + 0.5)
        backoffs.append(round(c.next_start - (t + 0.5), 3))
    return backoffs


def test_a_crashing_required_child_backs_off_then_fails_after_too_many_restarts_in_the_window() -> None:
    p = policy(backoff_first_s=0.5, backoff_max_s=2.0, max_restarts=3, restart_window_s=60)
    c = Child("laser0", required=True)
    assert _crash(p, c, [0.0, 1.0, 2.0]) == [0.5, 1.0, 2.0] and c.state == "waiting"
    assert not p.due(c, c.next_start - 0.01) and p.due(c, c.next_start)
    p.started(c, 101, 3.0)
    assert p.exited(c, 1, 3.5) == "failed" and "3 restarts within 60 s" in c.why and "required" in c.why
    assert c.restarts_total == 3 and not p.due(c, 1e9)


def test_a_crash_loop_is_never_given_up_its_back_off_grows_to_the_cap_and_a_stable_run_ends_it() -> None:
    p = policy(backoff_first_s=0.5, backoff_max_s=2.0, crashloop_max_s=20.0, max_restarts=3, restart_window_s=60)
    c = Child("sim")  # not required (the default): a crash loop costs its own data only
    t, backoffs = 0.0, []
    for _ in range(8):
        backoffs += _crash(p, c, [t])
        assert c.state == "waiting" and p.due(c, c.next_start)
        t = c.next_start
    # three short back-offs, then the crash loop's from backoff_max_s, doubling to its cap
    assert backoffs == [0.5, 1.0, 2.0, 2.0, 4.0, 8.0, 16.0, 20.0] and c.crashloop
    assert "crash loop (3+ restarts within 60 s)" in c.why and c.restarts_total == 8
    p.started(c, 102, t)
    assert p.exited(c, -9, t + 31.0) == "waiting" and not c.crashloop  # ran 31 s: stable
    assert c.next_start == pytest.approx(t + 31.5)


def test_restarts_outside_the_window_are_forgotten_and_a_stable_child_starts_from_the_first_back_off() -> None:
    p = policy(backoff_first_s=0.2, max_restarts=1, restart_window_s=10)
    c = Child("laser0")
    p.started(c, 100, 0.0)
    assert p.exited(c, -9, 1.0) == "waiting"
    p.started(c, 101, 50.0)  # ran 40 s: stable
    assert p.exited(c, -9, 90.0) == "waiting" and c.next_start == pytest.approx(90.2)


def test_exit_0_is_finished_and_exit_2_is_failed_without_a_restart() -> None:
    p = policy()
    done, broken = Child("cube0"), Child("radar0")
    p.started(done, 1, 0.0)
    p.started(broken, 2, 0.0)
    assert p.exited(done, 0, 5.0) == "finished" and not p.due(done, 1e9)
    assert p.exited(broken, EXIT_CANNOT_START, 0.3) == "failed" and broken.restarts_total == 0


def test_a_child_is_stalled_when_its_health_goes_quiet_or_never_comes() -> None:
    p = policy(stall_after_s=3.0, start_grace_s=10.0)
    c = Child("laser0")
    p.started(c, 100, 0.0)
    assert not p.stalled(c, 9.0) and p.stalled(c, 10.5)  # never reported
    p.heard(c, 100, 11.0)
    assert not p.stalled(c, 13.9) and p.stalled(c, 14.1)
    p.heard(c, 999, 14.0)  # health of an earlier process of the same name does not count
    assert p.stalled(c, 14.1)


def test_a_child_stopped_by_a_signal_is_as_stalled_after_a_second_not_after_the_stall_limit() -> None:
    p = policy(stall_after_s=3.0, stopped_after_s=1.0)
    c = Child("detect")
    p.started(c, 100, 0.0)
    p.heard(c, 100, 0.5)
    assert not p.stopped(c, True, 1.0) and not p.stopped(c, True, 1.9) and p.stopped(c, True, 2.1)
    assert not p.stopped(c, False, 2.2) and not p.stopped(c, True, 2.3)  # continued meanwhile: counts afresh
    assert not p.stalled(c, 2.3)  # its health is 1.8 s old: the stall limit alone would wait to 3.5 s


def _health_of():  # type: ignore[no-untyped-def]
    """The latest Health of each process, and the subscriber callback that keeps it."""
    latest: dict[str, Health] = {}

    def on_health(smp) -> None:  # type: ignore[no-untyped-def]
        h = decode(smp.payload.to_bytes(), Health).body
        latest[h.process] = h

    return latest, on_health


@pytest.mark.exclusive
def test_a_stopped_child_is_killed_and_restarted_and_its_liveliness_token_comes_back(tmp_path, endpoint, spawn) -> None:
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="stall1", extra=ONLY_LASER + "[supervisor]\nstall_after_s = 2\n")
    spawn("run", "--config", str(cfg), name="run")
    latest, on_health = _health_of()
    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/stall1/health/*", on_health)
        wait_for(lambda: "laser0" in latest and "supervisor" in latest, 30, what="laser0 health")
        alive = {str(r.ok.key_expr) for r in s.liveliness().get("fusewatch/stall1/alive/*", timeout=2) if r.ok}
        assert alive == {"fusewatch/stall1/alive/laser0", "fusewatch/stall1/alive/supervisor"}
        victim = latest["laser0"].pid
        os.kill(victim, signal.SIGSTOP)  # alive to the kernel, silent on the bus
        stopped = time.monotonic()
        wait_for(lambda: latest["laser0"].pid != victim, 10, what="a new laser0 after the stall")
        assert time.monotonic() - stopped < 1.0 + 0.5 + 3.0  # seen stopped (state T) for 1 s, a pass, restart
        wait_for(lambda: latest["supervisor"].info.get("restarts.laser0") == 1, 3, what="the restart counted")
        wait_for(lambda: _gone(victim), 5, what="the stalled process gone")
        alive = {str(r.ok.key_expr) for r in s.liveliness().get("fusewatch/stall1/alive/*", timeout=2) if r.ok}
        assert "fusewatch/stall1/alive/laser0" in alive


def test_a_process_that_keeps_crashing_is_in_a_crash_loop_said_in_health_and_comes_back_the_rest_going_on(
        tmp_path, endpoint, spawn) -> None:
    extra = ONLY_LASER + ("[[sensors]]\nname = \"thermal0\"\nkind = \"sim_thermal\"\n"
                          "[supervisor]\nmax_restarts = 1\nbackoff_max_s = 3\n"
                          "[sim]\none_process = false\n")  # laser0 crashes alone
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="crash1", extra=extra)
    run = spawn("run", "--config", str(cfg), name="run")
    latest, on_health = _health_of()
    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/crash1/health/*", on_health)
        killed: list[int] = []
        for _ in range(2):  # the first crash is restarted at once; the second is one too many within the window
            wait_for(lambda: latest.get("laser0") and latest["laser0"].alive and latest["laser0"].pid not in killed,
                     30, what="health from a laser0 not yet killed")
            killed.append(latest["laser0"].pid)
            os.kill(killed[-1], signal.SIGKILL)
        wait_for(lambda: "laser0-crashloop" in latest["supervisor"].degraded, 10, what="laser0 said in a crash loop")
        sup = latest["supervisor"]
        assert sup.info["state.laser0"] == "waiting" and sup.info["crashloop.laser0"] == 1
        assert 1.0 < float(sup.info["next_start_s.laser0"]) <= 3.0  # the long back-off, from backoff_max_s
        assert "crash loop" in (sup.last_error or "")
        assert sup.info["state.thermal0"] == "running" and run.popen.poll() is None
        alive = {str(r.ok.key_expr) for r in s.liveliness().get("fusewatch/crash1/alive/*", timeout=2) if r.ok}
        assert "fusewatch/crash1/alive/laser0" not in alive and "fusewatch/crash1/alive/thermal0" in alive
        # never given up: it comes back by itself after the back-off
        wait_for(lambda: latest["laser0"].alive and latest["laser0"].pid not in killed, 15, what="laser0 back")
        assert run.popen.poll() is None and sup.info["restarts.laser0"] >= 1


def test_when_the_zygote_children_come_from_dies_the_supervisor_stops_everything_and_exits_1(
        tmp_path, endpoint, spawn) -> None:
    """Without it no child could be restarted nor its exit seen: systemd is left to start afresh."""
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="zyg1", extra=ONLY_LASER)
    run = spawn("run", "--config", str(cfg), name="run")
    latest, on_health = _health_of()
    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/zyg1/health/*", on_health)
        wait_for(lambda: "laser0" in latest, 30, what="laser0 health")
        laser = latest["laser0"].pid
        zygote = int(Path(f"/proc/{laser}/stat").read_text().rsplit(")", 1)[1].split()[1])  # its parent
        assert zygote not in (run.popen.pid, os.getpid())
        os.kill(zygote, signal.SIGKILL)
        assert run.popen.wait(timeout=10) == 1
        wait_for(lambda: _gone(laser), 5, what="laser0 stopped with the rest")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def _cube_files(tmp_path: Path, frames: int) -> Path:
    rx, chirps, samples = 4, 24, 64
    data = np.random.default_rng(0).integers(-100, 100, frames * rx * chirps * samples * 2).astype("<i2")
    data.tofile(tmp_path / "cubes.bin")
    (tmp_path / "cubes.json").write_text(json.dumps({
        "rx": rx, "chirps": chirps, "samples": samples, "carrier_hz": 60e9, "bandwidth_hz": 1e9,
        "sample_rate_hz": 2e6, "chirp_duration_s": 32e-6, "chirp_period_s": 4e-4}))
    return tmp_path / "cubes.bin"


def _cube_sensor(path: Path, loop: bool) -> str:
    return (f"[[sensors]]\nname = \"cube0\"\nkind = \"radar_cube_file\"\npath = \"{path}\"\nrate_hz = 20\n"
            f"loop = {str(loop).lower()}\n")


def test_a_recording_played_to_its_end_is_finished_not_restarted(tmp_path, endpoint, spawn) -> None:
    cubes = _cube_files(tmp_path, 5)
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="fin1", extra=ONLY_LASER + _cube_sensor(cubes, False))
    run = spawn("run", "--config", str(cfg), name="run")
    latest, on_health = _health_of()
    with session(endpoint) as s:
        s.declare_subscriber("fusewatch/fin1/health/*", on_health)
        wait_for(lambda: latest.get("supervisor") and latest["supervisor"].info.get("state.cube0") == "finished", 30,
                 what="cube0 finished")
        time.sleep(1.5)
        sup = latest["supervisor"]
        assert sup.info["restarts.cube0"] == 0 and sup.info["last_exit.cube0"] == 0
        assert not any(d.startswith("cube0") for d in sup.degraded) and run.popen.poll() is None


def test_a_child_that_cannot_start_is_not_restarted_and_a_required_one_stops_the_service(tmp_path, endpoint) -> None:
    cubes = tmp_path / "cubes.bin"
    _cube_files(tmp_path, 1)
    cubes.write_bytes(b"\0" * 100)  # there, readable, and less than one frame
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="bad1",
                       extra=ONLY_LASER + _cube_sensor(cubes, True) + "[supervisor]\nrequired = [\"cube0\"]\n")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "service.cli", "run", "--config", str(cfg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr  # non-zero: systemd's restart policy takes over
    assert time.monotonic() - t0 < 30
    assert f"fusewatch cube0: {cubes}: holds 50 values, less than one frame" in r.stderr
    assert r.stderr.count("started cube0") == 1 and "not restarted" in r.stderr


def test_start_up_errors_are_one_line_and_exit_2(tmp_path, endpoint, spawn) -> None:
    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "service.cli", "run", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)

    # a worker whose input nobody publishes
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="one", extra="[workers.fusion]\nenabled = false\n")
    r = run("--config", str(cfg))
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"{cfg}: workers.detect: reads fused/rgbd0, which only workers.fusion publishes, and it is disabled "
        "(enable it, or disable workers.detect)"]
    # a chirp file that is not there: nothing will make it appear
    ti = write_config(tmp_path / "ti.toml", endpoint, robot="one", extra=(
        "[workers.fusion]\nenabled = false\n[workers.detect]\nenabled = false\n[workers.radar]\nradar = \"ti0\"\n"
        "[[sensors]]\nname = \"ti0\"\nkind = \"ti_mmwave\"\ncli_port = \"/dev/nothere0\"\ndata_port = \"/dev/nothere1\"\n"
        f"cfg_file = \"{tmp_path / 'no.cfg'}\"\n"))
    r = run("--config", str(ti))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"{tmp_path / 'no.cfg'}: (cfg_file): no such file (sensor ti0)"]
    # an endpoint another robot holds
    first = write_config(tmp_path / "first.toml", endpoint, robot="first", extra=ONLY_LASER)
    spawn("run", "--config", str(first), name="first")
    with session(endpoint) as s:
        wait_for(lambda: any(r.ok for r in s.liveliness().get("fusewatch/first/alive/supervisor", timeout=1)), 30,
                 what="the first robot up")
    r = run("--config", str(first), "--robot", "second")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert f"cannot listen on {endpoint}: in use" in lines[0] and "--listen" in lines[0]


def _descendants(pid: int) -> set[int]:
    return set(descendants(pid)) - {pid}


def _described(pids: list[int]) -> list[str]:
    """Each process as ps would show it: pid, state, command line (for a failure's message)."""
    out = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
            cmd = Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")[:120]
        except OSError:
            continue
        out.append(f"{p} {state} {cmd}")
    return out


@pytest.mark.exclusive  # 20 s for a whole service to stop: beside another test's service, once not enough
def test_a_service_a_tool_started_ends_when_the_tool_is_killed(spawn) -> None:
    """`eval --live` starts `fusewatch run`; the tool SIGKILLed (a timeout's end), the service and
    every process of it stop within seconds instead of running on with no parent."""
    tool = spawn("eval", "--sim", "--rig", str(ROOT / "deploy" / "rigs" / "radar-only.toml"), "--live", "--seeds", "1",
                 "--seconds", "120", name="eval")

    def service() -> set[int]:  # the supervisor and its children, once they run
        procs = _descendants(tool.popen.pid)
        return procs if len(procs) >= 3 else set()

    procs = wait_for(service, 60, step=0.2, what="the service eval --live starts, with its children")
    assert isinstance(procs, set)
    time.sleep(2.0)  # every child up
    procs = _descendants(tool.popen.pid)
    log = _log_of(min(procs))  # the supervisor's, the oldest
    os.kill(tool.popen.pid, signal.SIGKILL)  # the tool alone: the kernel tells its child
    _all_end(procs, log)


def _log_of(pid: int) -> Path | None:
    try:
        return Path(os.readlink(f"/proc/{pid}/fd/1"))
    except OSError:
        return None


def _all_end(procs: set[int], log: Path | None, within_s: float = 20.0) -> None:
    """Every process of ``procs`` ends within the time, or the failure says which run on and how
    the supervisor's log ends."""
    from tests.conftest import alive  # a module-level name here would be shadowed by tests' own `alive` sets

    try:
        wait_for(lambda: not [p for p in procs if alive(p)], within_s, step=0.2, what="every process of the service to end")
    except AssertionError as exc:
        tail = log.read_text(errors="replace").splitlines()[-20:] if log and log.is_file() else []
        raise AssertionError(f"{exc}; still running: {_described([p for p in procs if alive(p)])}; "
                             "the supervisor's log ends:\n" + "\n".join(tail)) from None


def test_a_service_whose_tool_is_gone_stops_by_itself_even_without_the_parent_death_signal(tmp_path, endpoint) -> None:
    """The second way a service learns its tool went: a shell (no parent-death signal set) starts
    ``fusewatch run`` as a tool would, its pid in the environment; the shell SIGKILLed, the
    service's parent changes and it stops, every process of it."""
    cfg = write_config(tmp_path / "c.toml", endpoint, robot="tied", extra=ONLY_LASER)
    log = tmp_path / "run.log"
    shell = subprocess.Popen(["sh", "-c", f'export FUSEWATCH_TIED_TO=$$; "{sys.executable}" -m service.cli run '
                              f'--config "{cfg}" > "{log}" 2>&1 & wait'], cwd=ROOT, start_new_session=True)
    try:
        with session(endpoint) as s:
            wait_for(lambda: any(r.ok for r in s.liveliness().get("fusewatch/tied/alive/laser0", timeout=1)), 60,
                     what="the service up, laser0 with it")
        procs = _descendants(shell.pid)
        assert len(procs) >= 3, _described(list(procs))  # supervisor, zygote, laser0
        os.kill(shell.pid, signal.SIGKILL)
        shell.wait()
        _all_end(procs, log)
        assert "the tool that started the service is gone" in log.read_text()
    finally:
        os.killpg(shell.pid, signal.SIGKILL)
