"""Ctrl-C while the dataset's worker processes compile: the command ends within seconds (the workers
are stopped, not waited for) and says how many jobs are stored."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "manet" / "scenario.toml"


def session_processes(sid: int) -> list[int]:
    """Live processes of session ``sid`` (Linux /proc; zombies excluded)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
@pytest.mark.parametrize("how", ["ctrl-c", "kill"])
def test_ctrl_c_during_the_workers_compilation_ends_quickly_and_says_what_was_kept(tmp_path: Path, how: str) -> None:
    """Ctrl-C (SIGINT to the whole group) and ``kill PID`` (SIGTERM to the parent alone, as for a job
    started with ``&``, which ignores SIGINT) both stop the workers and keep what is stored."""
    out = tmp_path / "ds"
    cmd = [sys.executable, "-c", "from strelc.cli import entry; entry()", "dataset", str(SCENARIO), "-n", "6",
           "--out", str(out), "--method", "pso", "--backend", "jax", "--option", "iterations=2",
           "--option", "particles=6", "--workers", "2", "--quiet"]
    # no compile cache: the workers compile for seconds, where the interrupt is meant to land (a warm
    # cache loads their programs in a fraction of a second)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", STRELC_NO_CACHE="1")
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, preexec_fn=as_from_a_terminal)
    try:
        interrupt_and_check(proc, out, how)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def as_from_a_terminal() -> None:
    """The child's SIGINT and SIGTERM as a shell's foreground command gets them (default, unblocked),
    whatever the test process inherited: a child started with SIGINT ignored or blocked (as inside a
    pytest-xdist worker of the full run) never sees Ctrl-C, by POSIX, and the test would measure that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def interrupt_and_check(proc: subprocess.Popen[str], out: Path, how: str = "ctrl-c") -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(session_processes(proc.pid)) < 3:  # the parent and its 2 workers
        time.sleep(0.05)
    assert len(session_processes(proc.pid)) >= 3, "the workers never started"
    time.sleep(1.0)  # into their imports and compilation (jax: seconds)
    assert not list(out.glob("jobs/seed-*.npz")), "too late: a job finished before the interrupt"
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole foreground group
    else:
        os.kill(proc.pid, signal.SIGTERM)  # what `kill PID` does: the parent alone
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=30)
    took = time.monotonic() - t0
    print(f"ended {took:.2f} s after Ctrl-C")  # -s shows it; seconds, where waiting for compilation took 12-30
    assert proc.returncode == (130 if how == "ctrl-c" else 143), err
    assert "strelc dataset: stopped; 0 of 6 jobs are stored in" in err and "run the same command again" in err
    assert "Traceback" not in err
    time.sleep(0.2)
    assert session_processes(proc.pid) == [], "a worker outlived the command"
