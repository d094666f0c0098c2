"""``cobench demo``: the web demo starts, says where it is, serves, and stops on a signal."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def test_cobench_demo_prints_its_url_serves_the_pages_and_stops_cleanly(tmp_path: Path) -> None:
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "data")}
    command = [
        sys.executable, "-m", "cobench", "demo", "--headless", "--port", "0",
        "--rosbridge-port", "0", "--mode", "peer",
    ]  # fmt: skip
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        match = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
        assert match, f"no URL in {line!r}"
        url = match.group(1)
        config = json.loads(urllib.request.urlopen(url + "api/config", timeout=10).read())
        assert (config["mode"], config["scenario"], config["human"]) == ("peer", "fig5", "scripted")
        for page in ("", "tasktree", "workbench", "training", "kinect"):
            with urllib.request.urlopen(url + page, timeout=10) as response:
                assert response.status == 200
        assert (tmp_path / "data" / "cobench" / "demo" / "construction.taskdb").exists(), (
            "the manager's database lives in the per-user data directory"
        )
        time.sleep(1.0)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        if process.stdout is not None:
            process.stdout.close()
        if process.stderr is not None:
            process.stderr.close()


def test_cobench_demo_refuses_a_busy_port_with_a_message(tmp_path: Path) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "data")}
        result = subprocess.run(
            [sys.executable, "-m", "cobench", "demo", "--headless", "--port", str(port),
             "--rosbridge-port", "0"],
            capture_output=True, text=True, env=env, timeout=60,
        )  # fmt: skip
    assert result.returncode == 2
    assert "--port" in result.stderr
