"""Run logs: ``progress.csv`` (OmniSafe column names), TensorBoard events, a terminal progress bar."""

from __future__ import annotations

import csv
import gzip
import io
import math
import os
import sys
import threading
import time

from .checkpoint import atomic_write_text
from .errors import EvosafeError


# Columns renamed since they were first written (old name -> new name). Old files are read under
# the new names, and a resumed old run keeps appending under its file's own header.
RENAMED_COLUMNS = {"lambda_max_value": "lambda_largest", "lambda_clamped_share": "lambda_floored_share"}


def read_rows(path: str) -> list[dict]:
    """The rows of a run's CSV log (``progress.csv``, ``evolution.csv``) as dicts, checked: a
    repeated header, a row with too few or too many fields, or a value that is not a number is a
    one-line :class:`EvosafeError` naming the file and the line (e.g. two writers interleaved).
    A last row cut short (no line end: its write was stopped, by a full disk or a kill) is left
    out with a warning, as a resume rewrites it. Columns of :data:`RENAMED_COLUMNS` are read under
    their new names. A ``.gz`` path is read through gzip (the committed logs of published runs)."""

    try:
        if path.endswith(".gz"):  # a committed log, compressed
            with gzip.open(path, "rt", newline="", encoding="utf-8") as fh:
                text = fh.read()
        else:
            with open(path, newline="", encoding="utf-8") as fh:
                text = fh.read()
        torn = bool(text) and not text.endswith("\n")
        if torn:
            cut = text.rfind("\n") + 1
            if cut == 0:  # only a torn header: nothing was logged
                return []
            text = text[:cut]
        lines = list(csv.reader(io.StringIO(text, newline="")))
        if torn:
            import warnings

            warnings.warn(f"{path}: its last row was cut short (a write stopped by a full disk or a kill); "
                          "it is left out", stacklevel=2)
    except OSError as e:
        raise EvosafeError(f"cannot read {path}: {e.strerror or e}") from None
    except (UnicodeDecodeError, csv.Error, EOFError, gzip.BadGzipFile) as e:
        raise EvosafeError(f"{path} is not a readable CSV file: {e}") from None
    if not lines:
        return []
    header, rows = lines[0], []
    for n, line in enumerate(lines[1:], start=2):
        if line == header:
            raise EvosafeError(f"{path}, line {n}: a second header (two writers on one run?); the file is damaged")
        if len(line) != len(header):
            raise EvosafeError(f"{path}, line {n}: {len(line)} fields where the header has {len(header)}; "
                               "the file is damaged")
        for k, v in zip(header, line):
            if v not in ("", "nan", "inf", "-inf"):
                try:
                    float(v)
                except ValueError:
                    raise EvosafeError(f"{path}, line {n}: {k} is {v!r}, not a number; the file is damaged") from None
        rows.append(dict(zip(header, line)))
    for old, new in RENAMED_COLUMNS.items():
        if old in header and new not in header:
            for row in rows:
                row[new] = row.pop(old)
    return rows


class CSVLog:
    """Append-only CSV whose columns are fixed by its first row; rows past an epoch can be dropped."""

    def __init__(self, path: str):
        self.path = path
        self.columns = None
        if os.path.exists(path):
            with open(path, newline="", encoding="utf-8") as fh:
                header = next(csv.reader(fh), None)
            self.columns = header or None

    def truncate_after(self, column: str, value: float) -> None:
        """Keep only rows whose ``column`` is <= ``value`` (the rows a checkpoint already covers),
        each ``(column, generation)`` once: a row written twice (a log appended by two sessions)
        keeps its first copy, the one the checkpoint's weights followed."""
        if not os.path.exists(self.path):
            return
        keep, seen = [], set()
        for r in read_rows(self.path):
            key = (r[column], r.get("Evo/Generation"))
            if float(r[column]) <= value and key not in seen:
                seen.add(key)
                keep.append(self._own_names(r))
        buf = io.StringIO()
        if self.columns:
            w = csv.DictWriter(buf, fieldnames=self.columns)
            w.writeheader()
            w.writerows(keep)
        atomic_write_text(self.path, buf.getvalue())

    def _own_names(self, row: dict) -> dict:
        """A row read under the new column names, back under this file's (older) header names."""
        return {k: row[k] if k in row else row.get(RENAMED_COLUMNS.get(k), "") for k in self.columns}

    def write(self, row: dict) -> None:
        new = self.columns is None
        if new:
            self.columns = list(row)
        with open(self.path, "a", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=self.columns, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: _fmt(row.get(k, row.get(RENAMED_COLUMNS.get(k), ""))) for k in self.columns})
            fh.flush()


def _fmt(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return v


class TensorBoard:
    """The scalars of each epoch as TensorBoard events in ``log_dir``. A write that fails (a full
    disk) is one :class:`EvosafeError` naming the folder, raised in the training thread."""

    def __init__(self, log_dir: str, purge_step: int | None):
        from torch.utils.tensorboard import SummaryWriter

        _quiet_event_writer_threads()
        self.log_dir = log_dir
        self.writer = self._do(lambda: SummaryWriter(log_dir=log_dir, purge_step=purge_step))

    def _do(self, fn):
        try:
            return fn()
        except OSError as e:
            raise EvosafeError(f"cannot write TensorBoard events in {self.log_dir}: {e.strerror or e}") from None

    def write(self, row: dict, step: int) -> None:
        def add():
            for k, v in row.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                    self.writer.add_scalar(k, v, step)
            self.writer.flush()

        self._do(add)

    def close(self) -> None:
        self._do(self.writer.close)


_HOOKED = False


def _quiet_event_writer_threads() -> None:
    """TensorBoard writes its events from a thread of its own; when a write fails (a full disk)
    the thread keeps the error for the training thread, which raises it at its next write
    (:class:`TensorBoard` makes it one line), and then re-raises it itself, which Python prints
    as a traceback. That second report of the same error is left out."""
    global _HOOKED
    if _HOOKED:
        return
    previous = threading.excepthook

    def hook(args):
        if type(args.thread).__name__ == "_AsyncWriterThread" and isinstance(args.exc_value, OSError):
            return
        previous(args)

    threading.excepthook = hook
    _HOOKED = True


class ProgressBar:
    """One self-rewriting line on a terminal; silent when stderr is not a terminal."""

    def __init__(self, total: int, start: int = 0, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.total, self.start, self.t0 = total, start, time.perf_counter()

    def update(self, steps: int, ep_ret: float, ep_cost: float) -> None:
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        rate = (steps - self.start) / el if el > 0 else 0.0
        eta = (self.total - steps) / rate if rate > 0 else float("inf")
        frac = steps / self.total
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--:--:--"
        self.stream.write(
            f"\r[{bar}] {steps:,}/{self.total:,} steps  {rate:,.0f} steps/s  "
            f"EpRet {ep_ret:.2f}  EpCost {ep_cost:.2f}  ETA {eta_s} "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class EpochLogs:
    """Where each epoch's row goes: ``progress.csv``, TensorBoard's events in ``tb/`` (with
    ``tensorboard``; ``purge_step``: a resumed run's step, after which old events are dropped) and
    the progress bar on a terminal (with ``progress``)."""

    def __init__(self, run_dir: str, tensorboard: bool, total: int, start: int, purge_step: int | None,
                 progress: bool):
        self.csv = CSVLog(os.path.join(run_dir, "progress.csv"))
        self.tb = TensorBoard(os.path.join(run_dir, "tb"), purge_step=purge_step) if tensorboard else None
        self.bar = ProgressBar(total, start) if progress else None

    def write(self, row: dict, total_steps: int, budget_used: int) -> None:
        self.csv.write(row)
        if self.tb:
            self.tb.write(row, total_steps)
        if self.bar:
            self.bar.update(budget_used, row["Metrics/EpRet"], row["Metrics/EpCost"])

    def close(self) -> None:
        if self.bar:
            self.bar.close()
        if self.tb:
            self.tb.close()
