"""`tipdrake campaign`: bad input is refused before anything is written, a campaign resumes
where it stopped, and the local and Ray engines give the same rows for the same seed."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tipdrake.campaign import store
from tipdrake.cli import main

# Two catalogue-box trials under the MPC controller (short cycles); seed 2 draws both
# feasible, so both run in Drake.
SMALL = ["--seed", "2", "--objects", "box", "--jobs", "1"]
TIMING = {"wall_s"}  # the only columns that may differ between two runs of one trial


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n", "0"], "--n must be a positive number of trials, got 0"),
        (["--n", "2", "--objects", "box,teapot"], "--objects 'box,teapot': expected random"),
        (["--n", "2", "--jobs", "0"], "--jobs must be positive, got 0"),
        (["--n", "2", "--address", "auto"], "--address is for --engine ray"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(extra, message, tmp_path, capsys):
    out = tmp_path / "campaign"
    assert main(["campaign", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_another_campaigns_directory_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "c"
    store.open_campaign(out, {"seed": 9, "objects": "box", "faults": False, "n": 2})
    before = (out / store.MANIFEST).read_text()
    assert main(["campaign", "--n", "2", *SMALL, "--out", str(out)]) == 2
    assert "holds a campaign with other settings (seed)" in capsys.readouterr().err
    assert (out / store.MANIFEST).read_text() == before


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    """Trial 0 alone, then resumed to two trials: the rerun runs trial 1 only."""
    out = tmp_path_factory.mktemp("local") / "c"
    assert main(["campaign", "--n", "1", *SMALL, "--out", str(out)]) == 0
    first = (out / store.ROWS_DIR / "000000.parquet").stat().st_mtime_ns
    assert main(["campaign", "--n", "2", *SMALL, "--out", str(out), "--json"]) == 0
    assert (out / store.ROWS_DIR / "000000.parquet").stat().st_mtime_ns == first
    return out


@pytest.mark.slow
def test_a_small_campaign_resumes_and_reports(local_campaign, capsys):
    rows = store.read_results(local_campaign)
    assert [r["index"] for r in rows] == [0, 1]
    for r in rows:
        assert r["status"] == "ok" and not r["toppled"], r["reason"]
        assert abs(r["mass_err"]) < 0.05 and abs(r["z_c_err"]) < 0.05
        assert r["margin_deg"] > 0 and r["wall_s"] > 0
    report = (local_campaign / "report.md").read_text()
    assert "**Toppled: 0** of 2" in report
    assert (local_campaign / "errors.png").is_file()


@pytest.mark.slow
def test_ray_gives_the_local_engines_rows(local_campaign, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    argv = ["campaign", "--n", "2", *SMALL[:-2], "--engine", "ray", "--jobs", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    local = store.read_results(local_campaign)
    remote = store.read_results(out)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert json.dumps(strip(remote), sort_keys=True, default=str) == json.dumps(
        strip(local), sort_keys=True, default=str
    )


def _spawned_workers(pid: int) -> set[int]:
    """The pool workers among a process's children (Linux /proc)."""
    children = Path(f"/proc/{pid}/task/{pid}/children")
    workers = set()
    for child in children.read_text().split() if children.exists() else []:
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                workers.add(int(child))
        except OSError:
            continue  # it exited meanwhile
    return workers


def _alive(pid: int) -> bool:
    # /proc shows a zombie (exited, not yet reaped) as state Z
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc (Linux)")
def test_sigterm_stops_the_pool_workers_and_keeps_the_table_readable(tmp_path):
    """`kill PID` reaches the command alone, not its process group as Ctrl-C does: the
    command must stop its own workers, which would otherwise run on at full CPU."""
    out = tmp_path / "c"
    args = ["campaign", "--n", "4", "--seed", "2", "--objects", "box", "--jobs", "2"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tipdrake.cli", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while len(workers := _spawned_workers(proc.pid)) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "no workers started"
            time.sleep(0.1)
        time.sleep(5.0)  # into their trials (importing Drake takes about 2 s)
        finished = store.finished(out)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143
    assert err.strip().splitlines()[-1] == "tipdrake campaign: terminated"
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)
    assert store.finished(out) == finished  # the running trials were stopped, not awaited
    written = sorted((out / store.ROWS_DIR).iterdir())  # no temporary, no half-written row
    assert all(p.stem.isdigit() and p.suffix == ".parquet" for p in written)
    assert all(pq.read_table(p).num_rows == 1 for p in written)


def test_a_command_run_from_a_thread_leaves_sigterm_to_the_process(tmp_path):
    """Only the main thread may set a signal handler: a command run from another thread
    (the hardware tests run egm-sim so) must work and leave SIGTERM as it was."""
    before = signal.getsignal(signal.SIGTERM)
    result = {}
    missing = str(tmp_path / "no_such.csv")
    thread = threading.Thread(target=lambda: result.setdefault("rc", main(["estimate", missing])))
    thread.start()
    thread.join(60)
    assert result["rc"] == 2
    assert signal.getsignal(signal.SIGTERM) is before
    assert main(["estimate", missing]) == 2  # and from the main thread, restored after
    assert signal.getsignal(signal.SIGTERM) is before
