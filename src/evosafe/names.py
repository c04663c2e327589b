"""Names that become folder names, column names and table cells: one rule for all of them.

An experiment's name, its algorithms' names and the constraints' names end up as folders
(``<out>/<algorithm>/<env>/seed-N``), as columns of ``progress.csv``
(``Metrics/EpCost/<constraint>``) and as cells of ``results.csv`` and the Markdown tables. A name
that is not safe in all of them (a NUL byte, a newline, ``/``, ``\\``, ``|``, ``,``) is refused
before anything is written, and so are two names of one file that would share a folder on some
file system (``PPO`` and ``ppo`` on a case-insensitive one), or an environment id whose folder
name another one's maps to. Folders evosafe did not name (another tool's runs) are read when
their names can be table cells (:func:`check_cell`).
"""

from __future__ import annotations

import re

from .errors import EvosafeError

MAX_NAME = 100
_PLAIN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*\Z")
# what a sweep or tune folder holds beside its algorithms' folders
RESERVED = ("configs", "logs", "trials", "best")
_FILE_KINDS = (".md", ".csv", ".png", ".svg", ".pdf", ".yaml", ".yml", ".lock", ".journal", ".json", ".log", ".gz")
# an environment id is a Gymnasium id (namespace/Name-v0) or an entry point (package.module:factory)
_ENV_ID = re.compile(r"[A-Za-z0-9_.][A-Za-z0-9_.:/-]*\Z")  # a leading '.' is the env module's to refuse


def check_name(value, what: str, *, folder: bool = True) -> str:
    """``value`` if it is a plain name: letters, digits and ``. _ + -``, starting with a letter
    or digit, at most :data:`MAX_NAME` characters; with ``folder``, also none of the names a
    sweep folder holds beside its runs (:data:`RESERVED`, or a name ending like a file it writes)."""
    if not isinstance(value, str) or not _PLAIN.match(value) or len(value) > MAX_NAME:
        raise EvosafeError(f"{what} {value!r} is not a plain name: use letters, digits and . _ + - (starting with a "
                           f"letter or digit, at most {MAX_NAME} characters), so that it is the same folder, column "
                           "and table cell everywhere")
    if folder and (value.lower() in RESERVED or value.lower().endswith(_FILE_KINDS)):
        raise EvosafeError(f"{what} {value!r} is a name the sweep folder uses for its own files; choose another")
    return value


def check_distinct(names, what: str, key=str.lower) -> None:
    """Refuse two of ``names`` that would be one folder (equal after ``key``: case folded)."""
    seen = {}
    for n in names:
        k = key(n)
        if k in seen and seen[k] != n:
            raise EvosafeError(f"{what} {seen[k]!r} and {n!r} would share one folder (on a case-insensitive file "
                               "system, or after ':' and '/' become '_'); rename one")
        seen[k] = n


def check_cell(value, what: str) -> str:
    """A name read from a folder evosafe did not name (another tool's runs, e.g. OmniSafe's
    ``CPO-{SafetyPointGoal1-v0}``): any text that stays one cell of results.csv and of a
    Markdown table, so no control character (a NUL, a newline), ``|`` or ``,``."""
    if not isinstance(value, str) or not value or any(ch in value for ch in "|,") or any(
            ord(ch) < 32 or ord(ch) == 127 for ch in value):
        raise EvosafeError(f"{what} {value!r} cannot be a table cell (it holds a control character, '|' or ','); "
                           "rename it")
    return value


def check_env_id(value, what: str = "environment id") -> str:
    """An environment id safe in every file: a Gymnasium id or an entry point, without spaces,
    control characters or a table's separators."""
    if not isinstance(value, str) or not _ENV_ID.match(value) or len(value) > 4 * MAX_NAME:
        raise EvosafeError(f"{what} {value!r} is not an environment id (a Gymnasium id such as ns/Name-v0, or an "
                           "entry point package.module:factory)")
    return value
