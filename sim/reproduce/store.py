"""Campaign results on disk: a tidy CSV per table, JSON summaries, traces.

``DIR/<table>.csv``         one row per flight (columns of ``campaign.run_flight``
                            plus ``git_commit``)
``DIR/<table>_summary.json`` the summary table (``tables.summarise``)
``DIR/<table>_traces.npz``  histories of the seed-0 flights, keys
                            ``<trajectory>|<law>|<preset>|<p_th>|<field>``; events as JSON
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pandas as pd

__all__ = ["ResultsError", "Trace", "from_results", "load_rows", "load_traces", "save_table"]

Trace = dict[str, Any]
T = TypeVar("T")


class ResultsError(Exception):
    """A result file under OUT is not what ``sim reproduce`` writes (what it feeds, a
    report block or a figure, cannot be made from it)."""


def from_results(what: str, out: Path, make: Callable[[], T]) -> T:
    """``make()``, which reads results under ``out``: a missing file stays
    ``FileNotFoundError``; any other failure is a :class:`ResultsError` saying ``what``
    (e.g. "the 'power' block cannot be made") and why."""
    try:
        return make()
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unreadable file: say what, and why
        raise ResultsError(f"{out}: {what} from its results ({type(exc).__name__}: {exc})"
                           ) from exc  # fmt: skip


def _atomic_write(path: Path, write: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def save_table(out: Path, table: str, rows: list[dict[str, Any]], summary: pd.DataFrame) -> None:
    """Write the CSV, the summary JSON and the traces of ``table`` under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    traces: dict[str, np.ndarray] = {}
    flat = []
    for row in rows:
        row = dict(row)
        trace = row.pop("trace", None)
        flat.append(row)
        if trace is not None:
            key = f"{row['trajectory']}|{row['law']}|{row['preset']}|{row['p_th']:.2f}"
            for name, value in trace.items():
                traces[f"{key}|{name}"] = (
                    np.array(json.dumps(value)) if name == "events" else np.asarray(value)
                )
    frame = pd.DataFrame(flat)
    _atomic_write(out / f"{table}.csv", lambda p: frame.to_csv(p, index=False, float_format="%.6g"))
    records = json.loads(summary.to_json(orient="records", double_precision=6))
    _atomic_write(
        out / f"{table}_summary.json", lambda p: p.write_text(json.dumps(records, indent=1) + "\n")
    )
    if traces:
        _atomic_write(out / f"{table}_traces.npz", lambda p: _savez(p, traces))


def _savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


def load_rows(out: Path, table: str) -> pd.DataFrame:
    """The CSV of ``table``; ``FileNotFoundError`` if it was never run."""
    return pd.read_csv(out / f"{table}.csv")


def load_traces(out: Path, table: str) -> dict[tuple[str, str, str, str], Trace]:
    """Traces by (trajectory, law, preset, p_th as '0.65')."""
    traces: dict[tuple[str, str, str, str], Trace] = {}
    with np.load(out / f"{table}_traces.npz") as data:
        for name in data.files:
            traj, law, preset, p_th, field = name.split("|")
            value = data[name]
            item = json.loads(str(value)) if field == "events" else value
            traces.setdefault((traj, law, preset, p_th), {})[field] = item
    return traces
