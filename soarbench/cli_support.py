"""What a command of the ``soarbench`` CLI shares, the core's and a plug-in's alike.

Plug-in commands join the CLI through the entry-point group ``soarbench.commands``
(:data:`COMMANDS_GROUP`): each entry point names a callable that receives the root ``typer.Typer``
and registers its commands on it (``app.command()(function)``, or into a sub-group with
:func:`command_group`). ``baselines`` (``soarbench train td3``, ``... correction``) and ``optimal``
(``soarbench optimal``) register this way, exactly as a user's package would. A plug-in module should
import only this module and typer when it is loaded (every ``soarbench`` invocation loads it) and
its heavy dependencies inside the command.

Bad input gets one line naming the field and what is allowed, and exit code 2, no traceback (:func:`fail`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NoReturn

import typer
from rich.console import Console

if TYPE_CHECKING:
    from soarbench.suites import Suite

COMMANDS_GROUP = "soarbench.commands"

# piped output (files, tests) gets wide lines instead of rich's 80-column default
console = Console(width=None if sys.stdout.isatty() else 200)


def fail(message: str) -> NoReturn:
    """Print one clear line and exit with code 2."""
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)  # one line, never wrapped
    raise typer.Exit(code=2)


def command_group(app: typer.Typer, name: str, help: str) -> typer.Typer:
    """The sub-command group ``name`` of ``app`` (``soarbench train ...``), created with ``help`` if it is new.

    So several plug-ins (and the core) can add commands to one group; the first to create it gives its help.
    """
    for info in app.registered_groups:
        if info.name == name and info.typer_instance is not None:
            return info.typer_instance
    group = typer.Typer(no_args_is_help=True, help=help)
    app.add_typer(group, name=name)
    return group


def load_suites(names: str) -> list[Suite]:
    """The suites of ``--suite`` (comma separated names or files), each split into its parts; bad ones: :func:`fail`."""
    from soarbench.suites import SuiteError, load_suite

    suites: list[Suite] = []
    for name in [n.strip() for n in names.split(",") if n.strip()]:
        try:
            suite = load_suite(name)
        except SuiteError as error:
            fail(str(error))
        # every scenario flies once per part: a sub-suite's scenarios under the sub-suite's name (paper is
        # flown as paper-t2 ... paper-t6, each record naming its table), the others under the suite's name
        suites.extend(suite.parts())
    if not suites:
        fail("--suite must name at least one suite (soarbench list suites)")
    return suites


def open_store(path: str, create: bool) -> Any:
    """The results store of ``--results`` (a :class:`soarbench.harness.store.ResultStore`); a bad path: :func:`fail`.

    ``create`` False (``results``, ``export``): a path where no store exists is refused, nothing is created
    (``soarbench results /`` makes no ``/results.sqlite``). Opening checks every row (checksum, status), so
    ``run`` refuses a damaged store exactly as ``results`` does, before it flies or writes anything.
    """
    from soarbench.harness.store import ResultStore

    if not path.strip():
        fail("--results must name a results store (a folder or a .sqlite file), got ''")
    try:
        return ResultStore(path, create=create)
    except ValueError as error:
        fail(str(error))


def training_output(out: str | None, train: Callable[[], str]) -> str:
    """Run a training command; its bad options and unwritable output become one line and exit 2."""
    try:
        return train()
    except ValueError as error:
        fail(str(error))
    except OSError as error:
        fail(f"cannot write {out!r}: {error.strerror or error}")
