"""Export of a results store to CSV or Parquet: the episode table or the long trajectory table.

:func:`export_store` reads a :class:`~soarbench.harness.store.ResultStore` through its public reading
methods (one snapshot) and writes a file; the store itself holds only storage. ``soarbench export``
calls it.

Episode table: one row per episode in the order of :meth:`ResultStore.records`; the columns suite,
scenario_name, controller, controller_version, seed, fidelity, scenario_digest, privileged, status,
end_reason, message, soarbench_version, git_commit, [created_at], then ``metric.<name>`` sorted by name
(empty where an episode lacks that metric), then ``scenario`` (its JSON). ``created_at`` is off by
default so that two stores of the same run export byte-identical CSV.

Trajectory table (``trajectories=True``): the episode identity columns, then ``t``, then the other
trajectory columns sorted, one row per sample (1 s apart); a column an episode lacks is empty.

CSV: floats written with ``repr`` (read back exactly), missing values as empty cells, booleans as
``true``/``false``, ``\\n`` line ends on every platform. Parquet (pyarrow): seed int64, privileged
bool, the other identity columns strings, metrics and samples float64.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from soarbench.harness.store import ResultStore

# Column order of the episode export: identity first, provenance next, then metric.<name> sorted.
EPISODE_COLUMNS = (
    "suite", "scenario_name", "controller", "controller_version", "seed", "fidelity", "scenario_digest",
    "privileged", "status", "end_reason", "message", "soarbench_version", "git_commit",
)
TRAJECTORY_KEY_COLUMNS = (
    "suite", "scenario_name", "controller", "controller_version", "seed", "fidelity", "scenario_digest",
)
FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def export_store(store: ResultStore, out_path: str | os.PathLike[str], fmt: str | None = None, *,
                 trajectories: bool = False, suite: str | None = None, controller: str | None = None,
                 created_at: bool = False) -> int:
    """Write the episodes of ``store`` to ``out_path`` as ``fmt`` ("csv" or "parquet"); return rows written.

    ``fmt`` defaults from the suffix (.csv, .parquet, .pq); ``suite``/``controller`` keep only those
    episodes; ``trajectories=True`` writes the trajectory table instead of the episode table
    (module docstring). The file is written beside ``out_path`` and renamed into place, so a failed
    export leaves no partial file; the store itself is never a valid target.

    Raises:
        ValueError: one line naming ``out_path``: unknown format, the store (or its WAL) as target, a
            directory, an unwritable place, parquet without pyarrow.
    """
    out = Path(out_path).expanduser()
    fmt = (fmt or FORMATS.get(out.suffix.lower(), "")).lower()
    if fmt not in ("csv", "parquet"):
        raise ValueError(f"export {out}: unknown format {fmt or out.suffix!r} (allowed: csv, parquet)")
    if out.resolve() == store.path.resolve() or out.name.startswith(store.path.name + "-"):
        raise ValueError(f"export {out}: is the results store itself (or its WAL); choose another file")
    if out.is_dir():
        raise ValueError(f"export {out}: is a directory; give a file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        why = err.strerror or err
        raise ValueError(f"export {out}: cannot create directory {out.parent}: {why}") from None
    if fmt == "parquet":
        _require_pyarrow(out)
    temporary = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        if trajectories:
            written = _export_trajectories(store, temporary, fmt, suite, controller)
        else:
            written = _export_episodes(store, temporary, fmt, suite, controller, created_at)
        os.replace(temporary, out)
    except OSError as err:
        raise ValueError(f"export {out}: cannot write ({err.strerror or err})") from None
    finally:
        temporary.unlink(missing_ok=True)
    return written


def _scenario_json(scenario: Any) -> str:
    """The scenario's JSON as the store keeps it (compact; NaN allowed: a stored scenario may hold one)."""
    return json.dumps(scenario, allow_nan=True, separators=(",", ":"))


def _export_episodes(store: ResultStore, out: Path, fmt: str, suite: str | None, controller: str | None,
                     with_created_at: bool) -> int:
    rows = store.stamped_records(suite, controller, with_trajectories=False)
    metric_names = sorted({name for record, _ in rows for name in record.metrics})
    text_columns = [*EPISODE_COLUMNS, *(["created_at"] if with_created_at else [])]
    metric_columns = [f"metric.{name}" for name in metric_names]
    columns = [*text_columns, *metric_columns, "scenario"]
    table: dict[str, list[Any]] = {name: [] for name in columns}
    for record, stamp in rows:
        for name in EPISODE_COLUMNS:
            table[name].append(getattr(record, name))
        if with_created_at:
            table["created_at"].append(stamp)
        for name in metric_names:
            table[f"metric.{name}"].append(record.metrics.get(name))
        table["scenario"].append(_scenario_json(record.scenario))
    if fmt == "csv":
        _write_csv(out, columns, zip(*(table[name] for name in columns), strict=True))
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = _arrow_schema(pa, text_columns, metric_columns).append(pa.field("scenario", pa.string()))
        pq.write_table(pa.table({name: table[name] for name in columns}, schema=schema), out)
    return len(rows)


def _export_trajectories(store: ResultStore, out: Path, fmt: str, suite: str | None,
                         controller: str | None) -> int:
    records = store.records(suite, controller, with_trajectories=True)
    present = {name for record in records for name in record.trajectory}
    clash = present & set(TRAJECTORY_KEY_COLUMNS)
    if clash:
        raise ValueError(f"export {out}: trajectory columns {sorted(clash)} clash with the key columns")
    data_columns = (["t"] if "t" in present else []) + sorted(present - {"t"})
    columns = [*TRAJECTORY_KEY_COLUMNS, *data_columns]
    written = 0
    if fmt == "csv":
        def samples() -> Iterator[Sequence[Any]]:
            for record in records:
                key = [getattr(record, name) for name in TRAJECTORY_KEY_COLUMNS]
                traj = record.trajectory
                length = len(next(iter(traj.values()))) if traj else 0
                for index in range(length):
                    yield key + [traj[name][index] if name in traj else None for name in data_columns]

        written = _write_csv(out, columns, samples())
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = _arrow_schema(pa, TRAJECTORY_KEY_COLUMNS, data_columns)
        # One row group per episode: the Arrow tables built stay one trajectory long.
        with pq.ParquetWriter(out, schema) as writer:
            for record in records:
                traj = record.trajectory
                length = len(next(iter(traj.values()))) if traj else 0
                if length == 0:
                    continue
                table = {name: [getattr(record, name)] * length for name in TRAJECTORY_KEY_COLUMNS}
                table.update({name: traj.get(name, [None] * length) for name in data_columns})
                writer.write_table(pa.table(table, schema=schema))
                written += length
    return written


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # shortest text that reads back to the same float64
    return str(value)


def _write_csv(out: Path, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> int:
    count = 0
    # newline="" + lineterminator="\n": the same bytes on every platform, diff-friendly.
    with open(out, "w", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_cell(value) for value in row])
            count += 1
    return count


def _require_pyarrow(out: Path) -> None:
    from soarbench.extras import MissingExtra, require

    try:
        require("pyarrow.parquet", "parquet export")
    except MissingExtra as error:
        raise ValueError(f"export {out}: {error}") from None


def _arrow_schema(pa: Any, text_columns: Sequence[str], float_columns: Sequence[str]) -> Any:
    """Arrow schema: seed int64, privileged bool, the other identity columns strings, data float64."""
    special = {"seed": pa.int64(), "privileged": pa.bool_()}
    return pa.schema([pa.field(name, special.get(name, pa.string())) for name in text_columns]
                     + [pa.field(name, pa.float64()) for name in float_columns])
