"""Every command and subcommand answers --help with its examples (a help text is never parsed as
markup: `levr render --help` once crashed on `[/FOVY]`)."""

from __future__ import annotations

import typer
from typer.testing import CliRunner

from levr_log.cli import app


def _commands(group: typer.Typer, prefix: tuple[str, ...] = ()):
    for c in group.registered_commands:
        yield (*prefix, c.name or c.callback.__name__.replace("_", "-"))
    for g in group.registered_groups:
        yield (*prefix, g.name)
        yield from _commands(g.typer_instance, (*prefix, g.name))


def test_every_command_has_help_with_an_example():
    runner = CliRunner()
    names = list(_commands(app))
    assert len(names) >= 15 and ("embodiments", "check") in names
    for name in names:
        r = runner.invoke(app, [*name, "--help"])
        assert r.exit_code == 0, f"levr {' '.join(name)} --help: {r.output[-500:]} {r.exception!r}"
        assert "Example" in r.output, f"levr {' '.join(name)} --help has no example"
