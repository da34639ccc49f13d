"""Plug-in commands (entry-point group ``soarbench.commands``): registered as a user's package would, and a
broken plug-in costs one warning line, never the other commands."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import typer

from soarbench import cli, cli_support

# a broken plug-in entry point added to the installed ones, then the real CLI on the arguments given
WITH_BROKEN_PLUG_IN = textwrap.dedent("""
    import importlib.metadata as metadata, sys
    installed = metadata.entry_points
    def entry_points(**selection):
        found = installed(**selection)
        if selection.get("group") == "soarbench.commands":
            return [*found, metadata.EntryPoint("broken", "no_such_soarbench_plugin:register", "soarbench.commands")]
        return found
    metadata.entry_points = entry_points
    from soarbench.cli import main
    sys.argv = ["soarbench", *sys.argv[1:]]
    main()
""")


def soarbench_with_broken_plug_in(*args):
    return subprocess.run([sys.executable, "-c", WITH_BROKEN_PLUG_IN, *args], capture_output=True, text=True,
                          timeout=300, check=False)


def test_the_shipped_plug_ins_register_optimal_and_train():
    (optimal,) = [info.typer_instance for info in cli.app.registered_groups if info.name == "optimal"]
    # soarbench optimal --suite ... is the group's own callback; soarbench optimal export its one command
    assert optimal.registered_callback.callback.__module__ == "soarbench.optimal.commands"
    assert optimal.registered_callback.callback.__name__ == "optimal"
    assert [info.name for info in optimal.registered_commands] == ["export"]
    train = cli_support.command_group(cli.app, "train", "unused: the group exists")
    assert [info.name for info in train.registered_commands] == ["td3", "correction", "sb3"]
    assert train.info.help == "Train the learned baselines (TD3 and its correction module)."


@pytest.mark.slow
def test_a_plug_in_that_cannot_be_imported_is_one_warning_line():
    result = soarbench_with_broken_plug_in("list", "suites")
    assert result.returncode == 0, result.stderr
    assert "paper-t2" in result.stdout.split()
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: ") and "'broken'" in lines[0]
    assert "no_such_soarbench_plugin" in lines[0] and "Traceback" not in result.stderr
    # the working plug-ins still registered their commands
    assert soarbench_with_broken_plug_in("optimal", "-h").returncode == 0
    assert soarbench_with_broken_plug_in("train", "td3", "-h").returncode == 0


def test_a_plug_in_that_raises_while_registering_is_one_warning_line(monkeypatch, capsys):
    class Entry:
        name, value = "raising", "somewhere:register"

        @staticmethod
        def load():
            def register(app: typer.Typer) -> None:
                raise RuntimeError("cannot register\nsecond line")
            return register

    monkeypatch.setattr(cli.importlib.metadata, "entry_points", lambda **selection: [Entry()])
    app = typer.Typer()
    cli._add_plugin_commands(app)
    err = capsys.readouterr().err
    assert err == ("warning: commands of plug-in 'raising' (somewhere:register) not loaded:"
                   " RuntimeError: cannot register second line\n")


def test_plug_in_commands_keep_the_one_line_error_and_exit_2():
    result = soarbench_with_broken_plug_in("train", "td3", "--seeds", "0")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == "error: --seeds must be an integer >= 1, got 0"
