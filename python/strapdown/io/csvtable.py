"""A CSV file as a table of numbers read in chunks: the one CSV reader under every
command (io/csvfile.py's CsvStream maps its columns to a Recording's, the Allan
stream picks its channels from it).

The head (the `# key: value` lines, io/header.py; the column names) is read on
opening. chunks(usecols) then yields the numbers of the chosen columns with the
file line of every row, so that every message can name a row the way an editor
shows it: 1-based, the header, comment and blank lines counted.

    tab = CsvTable("log.csv", chunk=8192)
    tab.names, tab.meta                      # column names, typed header lines
    for data, lines in tab.chunks([0, 1, 2]):
        ...                                  # data (n, 3) float, lines (n,) int
"""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import header

NAN_TEXT = {"", "nan", "-nan", "na", "n/a", "null", "none"}
_ODD = frozenset(" \t\r\f\v#")  # a line starting so may be blank or a comment


def check_text(path: Path) -> None:
    """Refuses a binary file up front, so its bytes never reach an error message.
    NUL bytes or a high share of bytes that are not UTF-8 mean binary; a Latin-1
    '°' in a header is a few bytes, not a share."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    bad = len(head.decode("utf-8", errors="replace").encode("utf-8")) - len(head)  # ~2 per bad byte
    if b"\0" in head or bad > 0.1 * len(head):
        raise InputError(f"{path.name}: binary data, not a text (CSV) file")


def meta_line(line: str, meta: dict) -> None:
    """A '# key: value' line (io/header.py) into `meta`; other comment lines are ignored."""
    m = re.match(r"#\s*([A-Za-z_][\w ]*?)\s*[:=]\s*(.*)$", line.strip())
    if m:
        meta[m.group(1).strip().lower().replace(" ", "_")] = m.group(2).strip()


def sniff(line: str) -> str | None:
    """The delimiter of a line: the most frequent of , ; tab, else None (whitespace)."""
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    d = max(counts, key=counts.get)
    return d if counts[d] else None


def split(line: str, delim: str | None) -> list[str]:
    if delim is None:
        return line.split()
    return next(csv.reader([line], delimiter=delim))


def is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return s.strip().lower() in NAN_TEXT - {""}


def _blocks(path: Path, size: int):
    """(lines, file line number of the first) in blocks of about `size` bytes, decoded:
    UTF-8 (a BOM dropped), else Latin-1 (e.g. 'Gyroscope X (\xb0/s)' from a Windows
    logger)."""
    try:
        fh = open(path, "rb")
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    with fh:
        first, line = True, 1
        while True:
            raw = fh.readlines(size)
            if not raw:
                return
            b = b"".join(raw)
            if first and b.startswith(b"\xef\xbb\xbf"):
                b = b[3:]
            first = False
            try:
                lines = b.decode("utf-8").splitlines()
            except UnicodeDecodeError:
                lines = b.decode("latin-1").splitlines()
            yield lines, line
            line += len(lines)


def _data_only(lines: list[str], line0: int) -> tuple[list[str], np.ndarray]:
    """The data lines of a block (blank and '#' lines dropped) and their file lines."""
    if not any(not s or s[0] in _ODD for s in lines):  # the usual block: all data
        return lines, np.arange(line0, line0 + len(lines))
    keep = [i for i, s in enumerate(lines) if (x := s.strip()) and x[0] != "#"]
    return [lines[i] for i in keep], line0 + np.asarray(keep, dtype=np.int64)


class CsvTable:
    """A CSV file's head and its data rows in chunks of `chunk` rows.

    Attributes: path, src (file name), size (bytes), meta (typed header lines),
    delim, names (the column names, or '0'.. '{n-1}' without a header row),
    has_header, warnings (a truncated last row, once read)."""

    def __init__(self, path, chunk: int):
        path = Path(path)
        self.path, self.src, self._chunk = path, path.name, int(chunk)
        check_text(path)
        self.size = path.stat().st_size
        self.warnings: list[str] = []
        self._blocks = _blocks(path, min(max(128 * self._chunk, 1 << 16), 1 << 22))
        meta, first = {}, None
        for lines, line0 in self._blocks:
            for i, raw in enumerate(lines):
                s = raw.strip()
                if s and not s.startswith("#"):
                    first = (raw, line0 + i, lines[i + 1:], line0 + i + 1)
                    break
                if s:
                    meta_line(s, meta)
            if first is not None:
                break
        if first is None:
            raise InputError(f"{self.src}: empty file (no header, no data)")
        self.meta = header.parse(meta, self.src)
        head, head_line, rest, rest_line = first
        self.delim = sniff(head)
        cells = [c.strip() for c in split(head, self.delim)]
        self.has_header = not all(is_number(c) for c in cells)
        self.names = cells if self.has_header else [str(i) for i in range(len(cells))]
        pending = [([], np.empty(0, np.int64))] if self.has_header else \
            [([head], np.array([head_line], np.int64))]
        pending.append(_data_only(rest, rest_line))
        self._rows = self._row_chunks(pending)
        self._first = next(self._rows)
        if not self._first[0]:
            raise InputError(f"{self.src}: no data rows (only a header)")
        self.row_bytes = sum(len(x) + 1 for x in self._first[0]) / len(self._first[0])

    def _row_chunks(self, pending):
        # (data lines, their file lines, is_last) in chunks of self._chunk rows; one
        # chunk is read ahead to know the last
        def parts():
            yield from pending
            for lines, line0 in self._blocks:
                yield _data_only(lines, line0)

        buf, nums, have, ready = [], [], 0, None
        for lines, num in parts():
            i = 0
            while i < len(lines):
                take = self._chunk - have
                buf += lines[i:i + take]
                nums.append(num[i:i + take])
                i += take
                have = len(buf)
                if have == self._chunk:
                    if ready is not None:
                        yield ready + (False,)
                    ready, buf, nums, have = (buf, np.concatenate(nums)), [], [], 0
        if ready is not None and buf:
            yield ready + (False,)
            ready = None
        if ready is None:
            ready = (buf, np.concatenate(nums) if nums else np.empty(0, np.int64))
        yield ready + (True,)

    def head_rows(self, usecols, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The first `n` data rows of the chosen columns (the first chunk's), not consumed."""
        lines, num, last = self._first
        return parse_rows(lines[:n], num[:n], self.delim, usecols, len(self.names), self.src,
                          last and n >= len(lines), [])

    def chunks(self, usecols):
        """(data (n, len(usecols)) float, file lines (n,) int) per chunk, in order;
        empty cells and nan/NA/null text read as NaN. A truncated last row is dropped
        with a warning (self.warnings); any other short row or a cell that is not a
        number is an InputError naming its line and column."""
        if self._first is None:
            raise InputError(f"{self.src}: the stream was read already")
        first, self._first = self._first, None
        for lines, num, last in _chain(first, self._rows):
            if not lines:
                break
            data, num = parse_rows(lines, num, self.delim, usecols, len(self.names), self.src,
                                   last, self.warnings)
            yield data, num


def _chain(first, rest):
    yield first
    yield from rest


def parse_rows(lines, num, delim, usecols, ncols, src, last, warnings):
    """Fast path: numpy's C parser on the used columns. On any irregularity, a
    row-by-row parse that names the line and column at fault."""
    try:
        with np.errstate(all="ignore"):
            data = np.loadtxt(lines, delimiter=delim, usecols=usecols, ndmin=2, dtype=float,
                              comments=None)
        return data, num
    except ValueError:
        pass
    out = np.full((len(lines), len(usecols)), np.nan)
    keep = len(lines)
    need = max(usecols) if len(usecols) else -1
    for r, line in enumerate(lines):
        fields = split(line, delim)
        if len(fields) <= need:
            if last and r == len(lines) - 1:
                warnings.append(f"the last row (line {num[r]}) is truncated and was dropped")
                keep = r
                break
            raise InputError(f"{src}: line {num[r]} has {len(fields)} fields, expected {ncols}")
        for j, c in enumerate(usecols):
            s = fields[c].strip()
            try:
                out[r, j] = float(s)
            except ValueError:
                if s.lower() not in NAN_TEXT:
                    raise InputError(f"{src}: line {num[r]}, column {c + 1}: not a number: {s[:30]!r}")
    return out[:keep], num[:keep]
