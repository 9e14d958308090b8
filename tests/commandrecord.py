"""Meta-check of the test suite: every built-in command is really run by some test.

While the tests run, ``$CARDIOMESH_RECORD_COMMANDS`` names a file to which every
command that finishes without an error appends its path (``cardiomesh_cli.registry``
writes it, in-process, in subprocesses and for pipeline steps alike; ``--help`` and
usage errors are not runs).  When the whole suite has run, the session fails (exit
status 1) and lists the commands no test ran.

It is a session-end hook rather than a test ordered last because only at the very end
is everything recorded, whatever order the tests run in; a partial run (a few files,
``-k``, ``-x`` stopping early, ``--lf``) cannot tell, so it is not checked and says so.
The sample files the session makes before the first test do not count as runs.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

RECORD_ENV = "CARDIOMESH_RECORD_COMMANDS"
BUILTIN_PREFIX = "cardiomesh_plugins."


def builtin_commands() -> list[str]:
    from cardiomesh_cli.registry import discover

    return sorted(r.name for r in discover(None) if r.value.startswith(BUILTIN_PREFIX))


def never_run(record: Path, commands: list[str]) -> list[str]:
    ran = set(record.read_text(encoding="utf-8").split()) if record.exists() else set()
    return [c for c in commands if c not in ran]


class CommandRecord:
    """The pytest plugin (registered by ``conftest.pytest_configure``)."""

    def __init__(self, config, tests_dir: Path):
        self.config = config
        self.tests_dir = tests_dir
        fd, name = tempfile.mkstemp(prefix="cardiomesh-commands-run-", suffix=".txt")
        os.close(fd)
        self.record = Path(name)
        self.outer = os.environ.pop(RECORD_ENV, None)  # not recorded while the session sets up
        self.deselected = 0
        self.verdict: tuple[str, list[str]] | None = None

    @pytest.hookimpl(trylast=True)
    def pytest_sessionstart(self, session):
        # after the conftest has made the sample data: only the tests' runs count
        os.environ[RECORD_ENV] = str(self.record)

    def pytest_deselected(self, items):
        self.deselected += len(items)

    def _partial(self, session) -> str | None:
        opt = self.config.option
        if getattr(opt, "collectonly", False):
            return "collect only"
        if self.deselected:
            return "tests were deselected"
        if session.shouldstop or session.shouldfail:
            return "the session stopped early"
        wanted = {p.resolve() for p in self.tests_dir.glob("test_*.py")}
        collected = {Path(str(item.fspath)).resolve() for item in session.items}
        if not wanted <= collected:
            return f"{len(wanted - collected)} test file(s) not run"
        if session.testscollected != len(session.items):
            return "tests were deselected"
        return None

    @pytest.hookimpl(tryfirst=True)
    def pytest_sessionfinish(self, session, exitstatus):
        try:
            if exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.TESTS_FAILED):
                reason = self._partial(session)
                if reason is not None:
                    self.verdict = ("partial", [reason])
                else:
                    missing = never_run(self.record, builtin_commands())
                    self.verdict = ("missing" if missing else "ok", missing)
                    if missing and session.exitstatus == pytest.ExitCode.OK:
                        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        finally:
            self.record.unlink(missing_ok=True)
            if self.outer is None:
                os.environ.pop(RECORD_ENV, None)
            else:
                os.environ[RECORD_ENV] = self.outer

    def pytest_terminal_summary(self, terminalreporter):
        if self.verdict is None:
            return
        kind, items = self.verdict
        tr = terminalreporter
        if kind == "missing":
            tr.section("commands never run by a test", sep="=", red=True, bold=True)
            tr.line(f"FAILED: {len(items)} registered command(s) never ran successfully in this session "
                    f"(a test must run each one, e.g. cli('{items[0].replace('.', ' ')}', ...)):", red=True)
            for name in items:
                tr.line(f"  cardiomesh {name.replace('.', ' ')}", red=True)
        elif kind == "ok":
            tr.line("every built-in command was run by some test")
        else:
            tr.line(f"command-run check not made ({items[0]}): it needs the whole suite")
