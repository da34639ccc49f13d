"""The built-in scenario suites, beside their TOML files, and :func:`load_suite`.

Every ``*.toml`` file of this package is a built-in suite named by its stem (``paper``: the source
paper's Tables 2-6; ``general``: soarbench's own benchmark), and each sub-suite it declares is a
built-in name too (``paper-t2``, ...): :func:`list_suites`. :func:`load_suite` takes a built-in name or
the path of a user's suite file. The file format and its parser are :mod:`soarbench.suite_file`
(:func:`parse_suite`), the containers :mod:`soarbench.suite` (:class:`Suite`, :class:`SuiteEntry`,
:class:`SubSuite`) and the error :class:`SuiteError` :mod:`soarbench.scenario_checks`; this package
re-exports them, so ``from soarbench.suites import ...`` reaches everything about suites.
"""

from __future__ import annotations

import functools
import importlib.resources
import os
from pathlib import Path
from typing import Any

from soarbench.scenario_checks import SuiteError
from soarbench.suite import SubSuite, Suite, SuiteEntry
from soarbench.suite_file import MAX_SUITE_BYTES, parse_suite

__all__ = ["SubSuite", "Suite", "SuiteEntry", "SuiteError", "list_suites", "load_suite", "parse_suite"]


def _builtin_directory() -> Any:
    return importlib.resources.files(__name__)


@functools.cache
def _builtin_file(stem: str) -> Suite:
    resource = _builtin_directory() / f"{stem}.toml"
    return parse_suite(resource.read_bytes(), source=f"{stem}.toml")


@functools.cache
def _builtin_index() -> dict[str, tuple[str, str]]:
    """Built-in name -> (file stem, sub-suite name or "")."""
    stems = sorted(item.name[: -len(".toml")] for item in _builtin_directory().iterdir()
                   if item.name.endswith(".toml"))
    index: dict[str, tuple[str, str]] = {stem: (stem, "") for stem in stems}
    for stem in stems:
        for sub in (s.name for s in _builtin_file(stem).sub_suites):
            if sub in index:
                raise SuiteError(f"{stem}.toml: sub-suite {sub!r} clashes with built-in suite "
                                 f"{index[sub][0]!r}")
            index[sub] = (stem, sub)
    return index


def list_suites() -> list[str]:
    """Names of the built-in suites and their sub-suites, sorted (e.g. "general", "paper", "paper-t2")."""
    return sorted(_builtin_index())


def load_suite(name_or_path: str | os.PathLike[str], *, sub_suite: str | None = None) -> Suite:
    """A built-in suite by name (:func:`list_suites`), or a suite file by path.

    A string that is a built-in name loads the built-in suite (from the package, through
    ``importlib.resources``); anything else is read as a path to a TOML suite file.

    Args:
        name_or_path: built-in name (e.g. "paper", "paper-t3", "general") or file path.
        sub_suite: keep only that sub-suite of the loaded file (declared in its [suite.sub_suites]).

    Raises:
        SuiteError: unknown name / missing file, or an invalid file (one line naming file, scenario
            and field).
    """
    key = os.fspath(name_or_path)
    if isinstance(name_or_path, str) and key in _builtin_index():
        stem, sub = _builtin_index()[key]
        suite = _builtin_file(stem)
        if sub:
            suite = suite.sub_suite(sub)
    else:
        path = Path(key)
        try:
            if path.is_file() and path.stat().st_size > MAX_SUITE_BYTES:
                raise SuiteError(f"{key}: the suite file is {path.stat().st_size:,} bytes, over the limit of"
                                 f" {MAX_SUITE_BYTES:,}")
            data = path.read_bytes()
        except FileNotFoundError:
            raise SuiteError(f"{key}: no such suite file, and not a built-in suite "
                             f"(built-in: {', '.join(list_suites())})") from None
        except OSError as exc:
            raise SuiteError(f"{key}: cannot read suite file: {exc.strerror or exc}") from None
        suite = parse_suite(data, source=key)
    if sub_suite is not None:
        suite = suite.sub_suite(sub_suite)
    return suite
