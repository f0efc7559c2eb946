"""`fleetsight run` as a real process: clear errors for bad config and missing routers, clean
stops."""

import signal
import subprocess
import sys
import time

import pytest
from support import REPO, clean_environment, free_port

pytestmark = pytest.mark.timeout(60)


def fleetsight(*arguments, env=None, timeout=30):
    return subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", *arguments],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env or clean_environment(),
        cwd=REPO,
    )


def test_unknown_config_key_is_named(tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text("detector:\n  model:\n    score_treshold: 0.4\n")
    result = fleetsight("run", "detector", "--config", str(config))
    assert result.returncode == 2
    assert "detector.model.score_treshold: unknown key" in result.stderr


def test_unknown_environment_variable_is_named():
    result = fleetsight("run", "detector", env=dict(clean_environment(), FLEETSIGHT_DETECTR__X="1"))
    assert result.returncode == 2 and "FLEETSIGHT_DETECTR__X" in result.stderr


def test_missing_router_is_a_clear_error():
    port = free_port()
    result = fleetsight(
        "run",
        "tracker",
        env=dict(clean_environment(), FLEETSIGHT_ZENOH__CONNECT=f'["tcp/127.0.0.1:{port}"]'),
    )
    assert result.returncode == 1  # not a config mistake: a router may come (fleetsight.cli)
    assert (
        f"cannot open a Zenoh client session (endpoints ['tcp/127.0.0.1:{port}'])" in result.stderr
    )


def test_unknown_camera_is_a_clear_error(tmp_path):
    router_port = free_port()
    environment = dict(
        clean_environment(), FLEETSIGHT_ZENOH__CONNECT=f'["tcp/127.0.0.1:{router_port}"]'
    )
    result = fleetsight("run", "camera", "--camera", "nowhere", env=environment)
    assert result.returncode == 2 and "no camera 'nowhere' in the config" in result.stderr


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_router_stops_cleanly_on_signal(signum):
    port = free_port()
    environment = dict(clean_environment(), FLEETSIGHT_ROUTER__LISTEN=f'["tcp/127.0.0.1:{port}"]')
    process = subprocess.Popen(
        [sys.executable, "-m", "fleetsight.cli", "run", "router"],
        env=environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 20
    line = ""
    while "started" not in line and time.monotonic() < deadline:
        line = process.stdout.readline()
    process.send_signal(signum)
    assert process.wait(timeout=10) == 0
    assert "router" in process.stdout.read() + line
