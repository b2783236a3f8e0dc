"""Several processes as one run (jaxsmc.distributed): where a process stands, the pre-flight
check, bad input, the launcher, and (slow) results, attacks and gradients equal to one process's,
and a process killed mid-run."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from jaxsmc.cli import main
from jaxsmc.distributed import Cluster, DistributedError, check_address, rendezvous, resolve
from jaxsmc.distributed.launch import free_port
from jaxsmc.robust.attack import METHODS
from jaxsmc.sim.config import ConfigError

HERE = Path(__file__).parent
JAXSMC = [sys.executable, "-m", "jaxsmc.cli"]


def _env(**over):
    """This environment without any cluster's variables, plus ``over``."""
    keep = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("JAX_COORDINATOR", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID", "SLURM_", "OMPI_"))
    }
    return {**keep, "PYTHONUNBUFFERED": "1", **{k: str(v) for k, v in over.items()}}


def _run(cmd, env, timeout=300):
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def _member(port, i, n=2):
    """The environment of process ``i`` of ``n`` (one CPU device) of a run on 127.0.0.1:``port``."""
    return _env(
        JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}",
        JAX_NUM_PROCESSES=n,
        JAX_PROCESS_ID=i,
        JAX_NUM_CPU_DEVICES=1,
    )


# --- where a process stands ------------------------------------------------------------------


def test_resolve_flags_then_jax_then_slurm_then_ompi():
    env = {
        "JAX_COORDINATOR_ADDRESS": "node001:1234",
        "JAX_NUM_PROCESSES": "4",
        "JAX_PROCESS_ID": "3",
        "SLURM_NTASKS": "8",
        "SLURM_PROCID": "5",
        "OMPI_COMM_WORLD_SIZE": "16",
        "OMPI_COMM_WORLD_RANK": "9",
    }
    assert resolve(env=env) == Cluster("node001:1234", 4, 3, 300, "JAX_* environment")
    assert resolve("h:1", 2, 1, timeout=7, env=env) == Cluster("h:1", 2, 1, 7, "flags")
    slurm = {k: v for k, v in env.items() if not k.startswith("JAX_")}
    # the address left to JAX's own SLURM detection
    assert resolve(env=slurm) == Cluster(None, 8, 5, 300, "SLURM")
    ompi = {k: v for k, v in slurm.items() if not k.startswith("SLURM_")}
    assert resolve(env=ompi) == Cluster(None, 16, 9, 300, "Open MPI")
    assert resolve(env=ompi).process_id == 9
    assert Cluster("[::1]:80", 2, 0).host_port == ("::1", 80)


@pytest.mark.parametrize(
    "kw, env, match",
    [
        ({"num_processes": 2, "process_id": 2}, {"JAX_COORDINATOR_ADDRESS": "h:1"}, "out of range 0..1"),
        ({"num_processes": 2, "process_id": -1}, {"JAX_COORDINATOR_ADDRESS": "h:1"}, "out of range"),
        ({"num_processes": 0, "process_id": 0}, {"JAX_COORDINATOR_ADDRESS": "h:1"}, "at least 1"),
        ({}, {"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2"}, "process id not given"),
        ({}, {"JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"}, "JAX_NUM_PROCESSES must be an integer"),
        ({"num_processes": 2, "process_id": 0}, {}, "coordinator's address is not given"),
        ({"coordinator": "h", "num_processes": 2, "process_id": 0}, {}, "expected HOST:PORT"),
        ({"num_processes": 2, "process_id": 0}, {"JAX_COORDINATOR_ADDRESS": "h:99999"}, "JAX_COORDINATOR"),
        ({"coordinator": "h:1", "num_processes": 2, "process_id": 0, "timeout": 0}, {}, "--dist-timeout"),
    ],
)
def test_resolve_rejects(kw, env, match):
    with pytest.raises(ConfigError, match=match):
        resolve(**kw, env=env)


@pytest.mark.parametrize("a", ["h:1", "node-01.cluster:65535", "10.0.0.1:1234", "[fe80::1]:80"])
def test_check_address_accepts(a):
    assert check_address(a) == a


@pytest.mark.parametrize("a", ["h", ":80", "h:0", "h:65536", "h:x", "h:80:1", "http://h:80", "fe80::1:80"])
def test_check_address_rejects(a):
    with pytest.raises(ConfigError, match="HOST:PORT"):
        check_address(a)


# --- the pre-flight check ----------------------------------------------------------------------


def _together(clusters):
    """Run :func:`rendezvous` for every cluster at once (threads); the error (or None) of each."""
    errors = [None] * len(clusters)

    def one(i, c):
        try:
            rendezvous(c)
        except (ConfigError, DistributedError) as err:
            errors[i] = err

    ts = [threading.Thread(target=one, args=(i, c)) for i, c in enumerate(clusters)]
    for t in ts:
        t.start()
        time.sleep(0.05)
    for t in ts:
        t.join(30)
    return errors


def test_rendezvous_lets_a_consistent_start_through():
    a = f"127.0.0.1:{free_port()}"
    assert _together([Cluster(a, 3, i, 10) for i in (0, 2, 1)]) == [None, None, None]


def test_rendezvous_count_mismatch_is_bad_input_on_both_sides():
    a = f"127.0.0.1:{free_port()}"
    errs = _together([Cluster(a, 2, 0, 10), Cluster(a, 3, 1, 10)])
    assert all(isinstance(e, ConfigError) for e in errs), errs
    assert all("started for 3 processes, the coordinator" in str(e) and "for 2" in str(e) for e in errs)
    errs = _together([Cluster(a, 3, 0, 10), Cluster(a, 3, 1, 10), Cluster(a, 3, 1, 10)])
    assert all(isinstance(e, ConfigError) and "process id 1 is taken twice" in str(e) for e in errs), errs


def test_rendezvous_missing_process_and_unreachable_coordinator_time_out():
    a = f"127.0.0.1:{free_port()}"
    t = time.monotonic()
    (err,) = _together([Cluster(a, 3, 0, 1)])
    assert isinstance(err, DistributedError) and "process(es) 1, 2 of 3 did not connect" in str(err)
    (err,) = _together([Cluster(a, 2, 1, 1)])
    assert isinstance(err, DistributedError) and "could not be reached within 1 s" in str(err)
    assert time.monotonic() - t < 10


# --- bad input on the command line --------------------------------------------------------------


@pytest.mark.parametrize("command", [["evaluate", "--scenarios", "8"], ["attack"]])
@pytest.mark.parametrize(
    "args, match",
    [
        (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"], "out of range 0..1"),
        (["--coordinator", "localhost", "--num-processes", "2", "--process-id", "0"], "expected HOST:PORT"),
        (["--num-processes", "2", "--process-id", "0"], "coordinator's address is not given"),
    ],
)
def test_cli_bad_cluster_is_one_line_exit_2(tmp_path, capsys, monkeypatch, command, args, match):
    for k in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        monkeypatch.delenv(k, raising=False)
    out = tmp_path / "e"
    assert main([*command, "--distributed", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"jaxsmc {command[0]}: error: ") and match in err
    assert not out.exists()


def test_cli_options_without_distributed(tmp_path, capsys):
    assert main(["evaluate", "--scenarios", "8", "--num-processes", "2", "--out", str(tmp_path / "e")]) == 2
    assert "need --distributed" in capsys.readouterr().err


def test_cli_count_mismatch_is_one_line_exit_2_on_every_process(tmp_path):
    port = free_port()
    common = ["evaluate", "--scenarios", "8", "--distributed", "--dist-timeout", "30"]
    procs = [
        subprocess.Popen(
            [*JAXSMC, *common, "--out", str(tmp_path / f"e{i}")],
            env=_member(port, i, n),
            stderr=subprocess.PIPE,
            text=True,
        )
        for i, n in ((0, 2), (1, 3))
    ]
    errs = [p.communicate(timeout=60)[1] for p in procs]
    assert [p.returncode for p in procs] == [2, 2], errs
    for e in errs:
        assert e.count("\n") == 1 and "process 1 was started for 3 processes" in e, e
    assert not any((tmp_path / f"e{i}").exists() for i in (0, 1))


def test_cli_unreachable_coordinator_exits_within_the_timeout(tmp_path):
    t = time.monotonic()
    p = _run(
        [*JAXSMC, "evaluate", "--scenarios", "8", "--distributed", "--dist-timeout", "2"]
        + ["--out", str(tmp_path / "e")],
        _env(JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{free_port()}", JAX_NUM_PROCESSES=2, JAX_PROCESS_ID=1),
        timeout=60,
    )
    assert p.returncode == 1 and p.stderr.count("\n") == 1, p.stderr
    assert "could not be reached within 2 s" in p.stderr
    assert time.monotonic() - t < 30 and not (tmp_path / "e").exists()


# --- the launcher -------------------------------------------------------------------------------


def test_launch_refuses_a_command_that_does_not_distribute(capsys):
    assert main(["launch", "-n", "2", "--", "simulate", "--out", "x"]) == 2
    assert "'simulate' does not run on several processes" in capsys.readouterr().err


def test_launch_takes_attack(monkeypatch):
    import jaxsmc.distributed.launch as L

    seen = []
    monkeypatch.setattr(L, "launch", lambda argv, n, **kw: seen.append((argv, n)) or 0)
    assert main(["launch", "-n", "2", "--", "attack", "--budget", "8", "--out", "x"]) == 0
    assert seen == [(["attack", "--budget", "8", "--out", "x"], 2)]


def test_core_shares_cut_the_cores_into_equal_consecutive_shares():
    from jaxsmc.distributed.launch import core_shares

    assert core_shares(2, [0, 1]) == [(0,), (1,)]
    assert core_shares(2, [0, 1, 2, 3, 4]) == [(0, 1), (2, 3)]
    assert core_shares(3, [4, 5, 6, 7, 8, 9]) == [(4, 5), (6, 7), (8, 9)]
    assert core_shares(3, [0, 1]) is None


def test_launch_binds_each_process_to_its_share_of_the_cores(tmp_path):
    import io

    from jaxsmc.distributed.launch import core_shares, launch

    shares = core_shares(2)
    if shares is None:
        pytest.skip("needs 2 cores and a platform that binds processes to cores")
    fake = tmp_path / "python"
    show = "import os; print(sorted(os.sched_getaffinity(0)))"
    fake.write_text(f"#!/bin/sh\nexec {sys.executable} -c '{show}'\n")
    fake.chmod(0o755)
    out = io.BytesIO()
    assert launch(["evaluate"], 2, python=str(fake), out=out) == 0
    lines = sorted(out.getvalue().decode().splitlines())
    assert lines == [f"[{i}] {list(s)}" for i, s in enumerate(shares)]


def test_launch_stops_and_reports_a_failing_process(tmp_path):
    p = _run(
        [*JAXSMC, "launch", "-n", "2", "--", "evaluate", "--scenarios", "8", "--family", "nonesuch"]
        + ["--out", str(tmp_path / "e")],
        _env(),
        timeout=120,
    )
    assert p.returncode == 2, p.stdout + p.stderr
    assert "[0] jaxsmc evaluate: error:" in p.stdout or "[1] jaxsmc evaluate: error:" in p.stdout
    assert "jaxsmc launch: process" in p.stderr and "exited with code 2" in p.stderr
    assert not (tmp_path / "e").exists()


# --- the same numbers as one process (slow) ------------------------------------------------------

EVAL = ["evaluate", "--scenarios", "512", "--set", "sim.T=0.25", "--replays", "0", "--dist-timeout", "120"]


@pytest.mark.slow
def test_two_processes_evaluate_like_one_process_with_two_devices(tmp_path):
    one = _run(
        [*JAXSMC, *[a for a in EVAL if a not in ("--dist-timeout", "120")], "--out", str(tmp_path / "one")],
        _env(JAX_NUM_CPU_DEVICES=2),
        timeout=300,
    )
    assert one.returncode == 0, one.stderr
    two = _run(
        [*JAXSMC, "launch", "-n", "2", "--", *EVAL, "--out", str(tmp_path / "two")],
        _env(),
        timeout=300,
    )
    assert two.returncode == 0, two.stdout + two.stderr
    assert "on 2 cpu device(s)" in one.stdout and "[0] evaluating 512" in two.stdout
    s1, s2 = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("one", "two"))
    assert s1["n"] == 512 and s1 == s2
    r1, r2 = (np.load(tmp_path / d / "results.npz") for d in ("one", "two"))
    assert set(r1.files) == set(r2.files)
    for k in r1.files:
        np.testing.assert_array_equal(r1[k], r2[k], err_msg=k)
    # only process 0 wrote, and everything it wrote is complete
    assert not list((tmp_path / "two").rglob(".*.tmp"))


ATTACK = ["attack", "--x64", "--set", "sim.T=0.25", "--K", "2", "--J", "1", "--starts", "4", "--budget", "8"]
ATTACK += ["--keep", "4", "--popsize", "4", "--no-figures"]


@pytest.mark.slow
def test_two_processes_attack_like_one_process_with_two_devices(tmp_path):
    one = _run([*JAXSMC, *ATTACK, "--out", str(tmp_path / "one")], _env(JAX_NUM_CPU_DEVICES=2))
    assert one.returncode == 0, one.stderr
    # each process its own --out: process 1 must write nothing, not even to its own
    port = free_port()
    procs = [
        subprocess.Popen(
            [*JAXSMC, *ATTACK, "--distributed", "--dist-timeout", "120", "--out", str(tmp_path / f"two{i}")],
            env=_member(port, i),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert "2 cpu device(s)" in one.stdout and "2 cpu device(s)" in outs[0][0]
    assert "attacking" not in outs[1][0]  # process 1 prints nothing of its own (gloo may)
    assert not (tmp_path / "two1").exists()
    a, b = tmp_path / "one", tmp_path / "two0"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert len([f for f in files if f.parent.name == "worst"]) == 12
    # the worst scenarios of every method, their re-scored costs included, byte for byte
    for f in files:
        if f.parent.name == "worst" or f.name == "attack.json":
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
    s1, s2 = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert s1["scale"] == s2["scale"] and s1["methods"].keys() == s2["methods"].keys() == {*METHODS}
    for m in METHODS:
        assert s1["methods"][m]["worst"] == s2["methods"][m]["worst"], m
    h1, h2 = (list(csv.DictReader((d / "history.csv").read_text().splitlines())) for d in (a, b))
    assert len(h1) == 6 and [{**r, "seconds": 0} for r in h1] == [{**r, "seconds": 0} for r in h2]


@pytest.mark.slow
def test_two_processes_gradient_equals_one_process_gradient(tmp_path):
    worker = [sys.executable, str(HERE / "distributed_worker.py")]
    one = _run(
        [*worker, str(tmp_path / "one.json"), "512", "0.1"],
        _env(JAX_NUM_CPU_DEVICES=2),
        timeout=300,
    )
    assert one.returncode == 0, one.stderr
    port = free_port()
    procs = [
        subprocess.Popen(
            [*worker, str(tmp_path / "two.json"), "512", "0.1"],
            env=_member(port, i),
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    g1, g2 = (json.loads((tmp_path / f).read_text()) for f in ("one.json", "two.json"))
    assert (g1["processes"], g1["devices"], g2["processes"], g2["devices"]) == (1, 2, 2, 2)
    assert g1["value"] == g2["value"] and g1["grad"].keys() == g2["grad"].keys()
    for k in g1["grad"]:
        np.testing.assert_array_equal(g1["grad"][k], g2["grad"][k], err_msg=k)
    assert any(np.any(np.asarray(v) != 0) for v in g1["grad"].values())


def _kill_when(args, ready, victim=1):
    """Start ``jaxsmc *args`` as 2 processes (timeout 20 s), SIGKILL process ``victim`` once
    ``ready()``; returns the processes and the time of the kill."""
    port = free_port()
    procs = [
        subprocess.Popen(
            [*JAXSMC, *args, "--distributed", "--dist-timeout", "20"],
            env=_member(port, i),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    deadline = time.monotonic() + 240
    while not ready() and time.monotonic() < deadline:
        assert procs[0].poll() is None, procs[0].communicate()[1]
        time.sleep(0.1)
    procs[victim].send_signal(signal.SIGKILL)
    return procs, time.monotonic()


@pytest.mark.slow
def test_a_killed_process_stops_the_other_and_a_rerun_continues(tmp_path):
    out = tmp_path / "e"
    args = ["evaluate", "--scenarios", "4096", "--chunk", "256", "--set", "sim.T=1", "--replays", "0"]
    procs, t_kill = _kill_when([*args, "--out", str(out)], lambda: (out / "chunks/chunk_00001.npz").exists())
    err = procs[0].communicate(timeout=120)[1]
    assert procs[0].returncode not in (0, None), err
    assert time.monotonic() - t_kill < 40, "not within the timeout"
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert any("another process is gone" in ln for ln in lines), err
    # nothing half-written: no results, no temporary files, every chunk kept whole
    assert not (out / "results.npz").exists() and not (out / "summary.json").exists()
    assert not list(out.rglob(".*.tmp"))
    kept = sorted((out / "chunks").glob("chunk_*.npz"))
    assert 2 <= len(kept) < 16
    for f in kept:
        assert np.load(f)["rmse"].shape[-1] == 256
    # the same evaluation again (here in one process) continues from the finished chunks
    again = _run([*JAXSMC, *args, "--out", str(out)], _env(), timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {len(kept)} chunk(s)" in again.stdout
    assert json.loads((out / "summary.json").read_text())["n"] == 4096


@pytest.mark.slow
def test_losing_process_0_is_one_line_and_exit_1_on_the_survivor(tmp_path):
    out = tmp_path / "e"
    args = ["evaluate", "--scenarios", "4096", "--chunk", "256", "--set", "sim.T=1", "--replays", "0"]
    procs, t_kill = _kill_when(
        [*args, "--out", str(out)], lambda: (out / "chunks/chunk_00001.npz").exists(), victim=0
    )
    err = procs[1].communicate(timeout=120)[1]
    assert procs[1].returncode == 1, err
    assert time.monotonic() - t_kill < 10, "the survivor did not stop at once"
    lines = [ln for ln in err.splitlines() if not ln.startswith("chunks [")]  # progress lines
    assert len(lines) == 1, err  # no log of the runtime
    assert lines[0] == (
        "jaxsmc evaluate: error: process 1 of 2: the run stopped, process 0 (the coordinator) is "
        "gone; run the same command again to continue"
    )
    assert not (out / "results.npz").exists() and not list(out.rglob(".*.tmp"))


def test_link_tells_gone_left_and_bye_apart(monkeypatch):
    """The link's watcher (jaxsmc.distributed.link): end of file is process 0 gone, ``left`` its
    leaving on an error (after the grace period), ``bye`` a normal end (nothing called)."""
    from jaxsmc.distributed import link

    monkeypatch.setattr(link, "GRACE", 0.05)
    for word, want in ((None, "is gone"), (b"left", "stopped on an error"), (b"bye", None)):
        a, b = socket.socketpair()
        got = []
        t = link.watch(b, got.append)
        if word is not None:
            a.sendall(word)
        a.close()
        t.join(5)
        assert not t.is_alive()
        assert got == [] if want is None else (len(got) == 1 and want in got[0]), (word, got)


def test_process_0_leaving_waits_for_the_others(monkeypatch):
    from jaxsmc.distributed import link

    a, b = socket.socketpair()
    monkeypatch.setattr(link, "_peers", [a])
    t0 = time.monotonic()
    threading.Timer(0.3, b.close).start()  # the other process ends 0.3 s after being told
    link.leaving()
    assert 0.25 < time.monotonic() - t0 < link.WAIT
    monkeypatch.setattr(link, "_peers", [socket.socketpair()[0]])  # one that never ends
    monkeypatch.setattr(link, "WAIT", 0.2)
    t0 = time.monotonic()
    link.leaving()
    assert time.monotonic() - t0 < 1.0


_ABORT = """
import os, sys
sys.stderr.write("chunks [#   ] 1/4\\n")
sys.stderr.write("W1220 03:15:22.026814    8027 preemption_sync_manager.cc:147] Failed to retrieve\\n")
sys.stderr.write("Additional GRPC error information from remote target coordination_service\\n")
sys.stderr.write({mine!r})
sys.stderr.write("F1220 03:15:22.026887    8027 client.h:80] Terminating process because the JAX "
    "distributed service detected fatal errors. absl::Status: UNAVAILABLE: Failed to send RPC to "
    "coordination service. Either the leader task was preempted/died/restarted unexpectedly. More\\n")
sys.stderr.flush()
os.{end}
"""


@pytest.mark.parametrize(
    "mine,end,code,want",
    [
        (
            "",
            "abort()",
            1,
            "jaxsmc evaluate: error: process 1 of 2: the run stopped, the distributed "
            "runtime ended this process (UNAVAILABLE: Failed to send RPC to coordination service. Either "
            "the leader task was preempted/died/restarted unexpectedly); run the same command again",
        ),
        ("jaxsmc evaluate: error: mine\n", "abort()", 1, "jaxsmc evaluate: error: mine"),
        ("jaxsmc evaluate: error: mine\n", "_exit(2)", 2, "jaxsmc evaluate: error: mine"),
    ],
)
def test_supervisor_turns_a_runtime_abort_into_one_line(capfd, mine, end, code, want):
    """The parent of a distributed command (jaxsmc.distributed.supervise) keeps the runtime's log
    back: the child's own error line, else one line of the runtime's status; exit code 1."""
    from jaxsmc.distributed import supervise

    child = [sys.executable, "-c", _ABORT.format(mine=mine, end=end)]
    argv = ["evaluate", "--distributed", "--coordinator", "h:1", "--num-processes", "2", "--process-id", "1"]
    assert supervise.run(argv, "jaxsmc evaluate", "run the same command again", cmd=child) == code
    err = capfd.readouterr().err.splitlines()
    assert err == ["chunks [#   ] 1/4", want]


def test_supervisor_passes_a_normal_run_through(capfd):
    from jaxsmc.distributed import supervise

    child = [
        sys.executable,
        "-c",
        "import sys; print('out'); sys.stderr.write('\\rA\\rB\\nW1220 01:02:03.4 9 x.cc:1] w\\n')",
    ]
    assert supervise.run(["evaluate"], "jaxsmc evaluate", "again", cmd=child) == 0
    got = capfd.readouterr()
    assert got.out == "out\n" and got.err == "\rA\rB\nW1220 01:02:03.4 9 x.cc:1] w\n"


@pytest.mark.slow
def test_a_killed_process_stops_a_distributed_attack_and_resume_continues(tmp_path):
    out = tmp_path / "a"
    args = ["attack", "--set", "sim.T=0.5", "--starts", "64", "--budget", "4096", "--no-figures"]
    args += ["--method", "gradient,random", "--out", str(out)]
    procs, t_kill = _kill_when(args, (out / "attack_state.npz").exists)  # gradient done
    err = procs[0].communicate(timeout=120)[1]
    assert procs[0].returncode == 1, err
    assert time.monotonic() - t_kill < 40, "not within the timeout"
    line = next(ln for ln in err.splitlines() if "error" in ln)
    assert "another process is gone" in line and line.endswith("continue with the same command and --resume")
    # nothing half-written: the finished method's state, no exported scenarios, no temporary files
    assert not (out / "worst").exists() and not (out / "summary.json").exists()
    assert not list(out.rglob(".*.tmp"))
    again = _run([*JAXSMC, *args, "--resume"], _env(), timeout=600)
    assert again.returncode == 0, again.stderr
    steps = [ln.split(":")[0].strip() for ln in again.stderr.splitlines() if "/4096 rollouts" in ln]
    assert steps and set(steps) == {"random"}  # the finished gradient search is not run again
    summary = json.loads((out / "summary.json").read_text())["methods"]
    assert set(summary) == {"gradient", "random"} and len(list((out / "worst").glob("*.toml"))) == 10
