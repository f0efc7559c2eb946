"""The supervisor with real child processes (small Python scripts): a configuration error is not
retried, a crash is within its budget, and the report the gateway reads says which and why."""

import io
import signal
import sys

import pytest

from fleetsight.common.supervision import read_report
from fleetsight.supervisor.settings import RestartPolicy
from fleetsight.supervisor.supervisor import ChildSpec, LastErrorLine, Supervisor

pytestmark = pytest.mark.timeout(60)
FAST = RestartPolicy(max_restarts=2, window_s=60, backoff_initial_s=0.05, backoff_max_s=0.1)


def child(name: str, script: str) -> ChildSpec:
    return ChildSpec(name, [sys.executable, "-c", script], service=name, instance=name)


def run(specs, tmp_path, policy=FAST):
    out = io.StringIO()
    report_path = tmp_path / "children.json"
    code = Supervisor(specs, policy, out=out, report_path=report_path).run()
    return code, out.getvalue(), read_report(report_path)


CONFIG_ERROR = (
    "import sys; print('12:00:00 INFO fleetsight.run: loading'); "
    "print('fleetsight: error: detector weights /nonexistent.pt: file not found', "
    "file=sys.stderr); sys.exit(2)"
)


def test_a_configuration_error_is_not_restarted(tmp_path):
    code, log, report = run([child("detector", CONFIG_ERROR)], tmp_path)
    assert code == 1  # every child given up
    assert log.count("started detector") == 1 and "restarting in" not in log
    assert (
        "detector cannot run as configured (exit code 2): detector weights /nonexistent.pt: "
        "file not found; not restarting it" in log
    )
    (detector,) = report.children
    assert detector.state == "given_up" and detector.exit_code == 2 and detector.restarts == 0
    assert detector.reason == (
        "cannot run as configured (exit code 2), not restarted: "
        "detector weights /nonexistent.pt: file not found"
    )


def test_a_crash_is_restarted_within_its_budget_then_given_up(tmp_path):
    crash = "import sys; print('Traceback (most recent call last):'); print('  x'); "
    crash += "print('ValueError: boom'); sys.exit(1)"
    code, log, report = run([child("pose", crash)], tmp_path)
    assert code == 1
    assert log.count("started pose") == 3  # the first start and two restarts
    assert log.count("pose exited (exit code 1); restarting") == 2
    assert (
        "restart budget spent (2 in 60 s), leaving it down; its last error: ValueError: boom" in log
    )
    (pose,) = report.children
    assert pose.state == "given_up" and pose.restarts == 2
    assert pose.reason == "gave up after 2 restarts: ValueError: boom"


def test_children_are_told_where_the_report_is_and_it_follows_them(tmp_path):
    report_path = tmp_path / "children.json"
    script = (
        "import os, sys, json, pathlib; path = os.environ['FLEETSIGHT_SUPERVISOR_REPORT']; "
        "children = json.loads(pathlib.Path(path).read_text())['children']; "
        "print('seen', path, [c['state'] for c in children]); sys.exit(2)"
    )
    code, log, report = run([child("tracker", script), child("gateway", CONFIG_ERROR)], tmp_path)
    # While the tracker ran, the report already said so (the gateway: not yet or just started).
    assert f"seen {report_path} ['running', " in log
    assert [c.state for c in report.children] == ["given_up", "given_up"]
    assert report.children[0].last_error is None
    assert report.children[0].reason.endswith("not restarted: no error line in its output")


def test_run_gives_the_signal_handlers_back(tmp_path):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    run([child("detector", CONFIG_ERROR)], tmp_path)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


@pytest.mark.parametrize(
    "lines, expected",
    [
        (
            ["fleetsight: error: invalid config file a.yaml:", "  gateway.port: bad"],
            "invalid config file a.yaml: gateway.port: bad",
        ),
        (
            ["12:00:01 ERROR fleetsight.run: detector stopped: lost", "12:00:02 INFO x: bye"],
            "detector stopped: lost",
        ),
        (
            [
                "12:00:01 ERROR fleetsight.run: detector crashed",
                "Traceback (most recent call last):",
                '  File "x.py", line 1',
                "    raise",
                "RuntimeError: out of memory",
            ],
            "RuntimeError: out of memory",
        ),
        (["ERROR:    [Errno 98] address already in use"], "[Errno 98] address already in use"),
        (["12:00:01 INFO fleetsight.run: fine", "  indented but not an error"], None),
    ],
)
def test_the_last_error_line(lines, expected):
    errors = LastErrorLine()
    for line in lines:
        errors.feed(line)
    assert errors.line == expected


def test_the_supervisor_reads_exit_codes_as_the_command_line_writes_them():
    from fleetsight import cli
    from fleetsight.supervisor import supervisor

    assert supervisor.EXIT_CONFIG == cli.EXIT_CONFIG == 2
