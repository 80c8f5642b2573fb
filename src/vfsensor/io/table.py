"""Tables on disk, CSV or Parquet (the suffix decides), read and written in chunks.

Reading: CSV is cut into blocks of whole lines (4 MiB) that PyArrow parses (numbers as
float64, no quoting, so one line is one row); a block PyArrow refuses is parsed again line by
line in Python, which either reads it (blank lines, quoted numbers) or names the line and
column that is not a number. Parquet is read by record batches. Both are re-cut into chunks
of the rows asked for, so memory is a chunk or two whatever the file's length.

Writing goes to a temporary file in the target's folder that replaces the target only when
the table is complete; an output that is one of the run's inputs is refused. The temporary
file's name carries the writer's process id, so that the next run to the same target removes
what a killed run (SIGKILL, a power cut) left behind (``remove_stale``).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import os
import re
import shutil
import tempfile
import warnings
from collections import Counter
from collections.abc import Generator, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, BinaryIO, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfsensor.errors import InputError, LogFormatError, OutputError, VfsensorWarning

if TYPE_CHECKING:  # PyArrow is imported where it is used, so that `vfsensor --help` does not load it
    import pyarrow as pa
    import pyarrow.parquet as pq

Array = NDArray[np.float64]
Format = Literal["csv", "parquet"]

MAX_LINE = 1 << 20  # [bytes]: longer lines cannot be rows of numbers (and would be read whole)
_NULLS = ["", "nan", "NaN", "NAN", "-nan"]


def is_table(path: str | Path) -> bool:
    """Whether ``path`` names a table (``*.csv``, ``*.parquet``, ``*.pq``), by its suffix."""
    return Path(path).suffix.lower() in (".csv", ".parquet", ".pq")


def table_format(path: str | Path) -> Format:
    """``"parquet"`` for ``*.parquet``/``*.pq``, ``"csv"`` for ``*.csv``; InputError otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix in (".parquet", ".pq"):
        return "parquet"
    if suffix == ".csv":
        return "csv"
    raise InputError(f"{path}: a table must end in .csv or .parquet, got {suffix or 'no suffix'!r}")


def _cell(raw: bytes) -> str:
    text = raw.decode("utf-8", errors="replace")
    return repr(text if len(text) <= 40 else text[:40] + "...")


@dataclass
class Chunk:
    """Consecutive rows of a table.

    Attributes:
        columns: the columns read, by name, each (N,) float64 (empty cells NaN), or object
            arrays of str (None for empty cells) for text columns.
        lines: (N,) the file line of each row (CSV) or its 1-based row (Parquet).
        unreadable: (N,) True for rows that could not be parsed (only when tolerated; their
            values are NaN), or None when every row parsed.
    """

    columns: dict[str, NDArray[Any]]
    lines: NDArray[np.int64]
    unreadable: NDArray[np.bool_] | None = None

    def __len__(self) -> int:
        return len(self.lines)

    def rows(self, which: slice) -> Chunk:
        """The rows ``which`` of this chunk."""
        return Chunk({k: v[which] for k, v in self.columns.items()}, self.lines[which],
                     None if self.unreadable is None else self.unreadable[which])


class TableReader:
    """A CSV or Parquet table opened for reading in chunks; the header is read on opening.

    Args:
        path: the file (.csv or .parquet).

    Attributes:
        names: the column names in file order; unit: "line" (CSV) or "row" (Parquet), how
            ``Chunk.lines`` counts.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.format = table_format(self.path)
        if not self.path.is_file():
            what = "a folder, not a file" if self.path.is_dir() else "no such file"
            raise LogFormatError(f"cannot read {self.path}: {what}")
        self.unit = "line" if self.format == "csv" else "row"
        self.names: list[str]
        if self.format == "csv":
            self._read_csv_header()
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq  # not for CSV: with pyarrow.fs it costs ~10 ms at start-up

            try:
                self._parquet = pq.ParquetFile(self.path, pre_buffer=False, buffer_size=1 << 20)
            except (pa.ArrowException, OSError) as exc:
                raise LogFormatError(f"cannot read {self.path}: not a Parquet file ({_first_line(exc)})") from None
            self.names = list(self._parquet.schema_arrow.names)
        if not self.names:
            raise LogFormatError(f"{self.path}: no columns")
        dup = sorted(n for n, k in Counter(self.names).items() if k > 1)  # (linear: tables may be wide)
        if dup:
            raise LogFormatError(f"{self.path}: duplicate column names {', '.join(dup)}")

    def close(self) -> None:
        """Release the file (a Parquet reader's threads and buffers); the reader is done."""
        parquet = getattr(self, "_parquet", None)
        if parquet is not None:
            self._parquet = None
            with contextlib.suppress(Exception):
                parquet.close()

    def __enter__(self) -> TableReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read_csv_header(self) -> None:
        try:
            with self.path.open("rb") as fh:
                head = fh.read(MAX_LINE + 4)
        except OSError as exc:
            raise LogFormatError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        line = 1
        pos = 3 if head.startswith(b"\xef\xbb\xbf") else 0  # a UTF-8 byte order mark
        while True:  # leading blank lines
            end = head.find(b"\n", pos)
            if end < 0 and len(head) > MAX_LINE:
                raise LogFormatError(f"{self.path}: line {line} is longer than {MAX_LINE} bytes: not a CSV header")
            text = head[pos:] if end < 0 else head[pos:end]
            if text.strip() or end < 0:
                break
            pos, line = end + 1, line + 1
        if not text.strip():
            raise LogFormatError(f"{self.path}: empty file, expected a CSV header line")
        try:
            header = next(csv.reader([text.decode("utf-8").rstrip("\r")]))
        except (UnicodeDecodeError, csv.Error) as exc:
            raise LogFormatError(f"{self.path}: line {line}: not a CSV header ({exc})") from None
        self.names = [h.strip() for h in header]
        if any(not h for h in self.names):
            raise LogFormatError(f"{self.path}: line {line}: empty column name in the header")
        self._header_line = line
        self._data_offset = pos + len(text) + (0 if end < 0 else 1)

    def chunks(self, chunk_rows: int = 65536, columns: Sequence[str] | None = None,
               tolerate: bool = False, text: Sequence[str] = ()) -> Generator[Chunk, None, None]:
        """The table's rows in chunks of ``chunk_rows`` (the last one: the rest).

        Args:
            chunk_rows: rows per chunk.
            columns: the columns to convert (default all); all must exist.
            tolerate: keep unparseable rows (NaN, marked ``unreadable``) instead of raising.
            text: columns read as text (object arrays of str, None for empty cells), not numbers.
        """
        if chunk_rows < 1:
            raise InputError(f"chunk_rows must be >= 1, got {chunk_rows}")
        wanted = list(self.names if columns is None else columns)
        text = [c for c in text if c in wanted]
        if self.format == "parquet":
            parts = self._parquet_chunks(chunk_rows, wanted, text)
        else:
            parts = self._csv_chunks(wanted, tolerate, text)
        held: list[Chunk] = []
        count = 0
        try:
            for part in parts:  # re-cut to exactly chunk_rows (the last chunk: the rest)
                held.append(part)
                count += len(part)
                while count >= chunk_rows:
                    whole = _join(held)
                    yield whole.rows(slice(0, chunk_rows))
                    held, count = [whole.rows(slice(chunk_rows, None))], count - chunk_rows
            if count:
                yield _join(held)
        finally:  # the file and PyArrow's reader released as soon as the consumer stops
            parts.close()

    def _parquet_chunks(self, chunk_rows: int, wanted: list[str], text: list[str]) -> Generator[Chunk, None, None]:
        import pyarrow as pa
        schema = self._parquet.schema_arrow
        for name in wanted:
            typ = schema.field(name).type
            numeric = pa.types.is_floating(typ) or pa.types.is_integer(typ) or pa.types.is_boolean(typ)
            if not (name in text or numeric or pa.types.is_string(typ) or pa.types.is_large_string(typ)):
                raise LogFormatError(f"{self.path}: column {name!r} holds {typ}, expected numbers")
        row = 1
        batches = self._parquet.iter_batches(batch_size=chunk_rows, columns=wanted)
        try:
            for batch in batches:
                cols = {name: _text(batch.column(name)) if name in text
                        else self._numbers(batch.column(name), name, row) for name in wanted}
                n = batch.num_rows
                yield Chunk(cols, np.arange(row, row + n))
                row += n
        except (pa.ArrowException, OSError) as exc:
            raise LogFormatError(f"{self.path}: unreadable Parquet data after row {row - 1}: "
                                 f"{_first_line(exc)}") from None
        finally:  # stop PyArrow's reader (and its threads) now, not at the interpreter's exit
            batches.close()
            self.close()

    def _numbers(self, column: Any, name: str, row: int) -> Array:
        """A Parquet column as float64; text cells must be numbers (a column whose first
        chunk was empty is written as text: see TableWriter)."""
        import pyarrow as pa

        if not pa.types.is_string(column.type) and not pa.types.is_large_string(column.type):
            return np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float64)
        out = np.full(len(column), np.nan)
        for i, v in enumerate(column.to_pylist()):
            if v is None or not v.strip():
                continue
            try:
                out[i] = float(v)
            except ValueError:
                raise LogFormatError(f"{self.path}: row {row + i}, column {name!r}: {_cell(v.encode())} "
                                     "is not a number") from None
        return out

    def _csv_chunks(self, wanted: list[str], tolerate: bool, text: list[str]) -> Generator[Chunk, None, None]:
        import pyarrow as pa
        import pyarrow.csv as pacsv
        read = pacsv.ReadOptions(column_names=self.names, block_size=1 << 22)
        parse = pacsv.ParseOptions(quote_char=False, ignore_empty_lines=True)
        types = {w: pa.string() if w in text else pa.float64() for w in wanted}
        convert = pacsv.ConvertOptions(column_types=types, include_columns=wanted,
                                       null_values=_NULLS, strings_can_be_null=True, quoted_strings_can_be_null=True)
        position = {name: i for i, name in enumerate(self.names)}
        index = [position[w] for w in wanted]
        try:
            fh: BinaryIO = self.path.open("rb")
        except OSError as exc:
            raise LogFormatError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        with fh:
            fh.seek(self._data_offset)
            line = self._header_line + 1
            try:
                for block in _blocks(fh):
                    rows = block.count(b"\n") + 1  # lines in the block
                    try:  # without quoting, one row is one line (blank lines skipped: numbered below)
                        table = pacsv.read_csv(io.BytesIO(block), read, parse, convert)
                        numbers = np.arange(line, line + rows)
                        if table.num_rows != rows:
                            numbers = numbers[[bool(raw.strip()) for raw in block.split(b"\n")]]
                        if len(numbers) != table.num_rows:  # (a line of spaces, say): the exact parse
                            raise ValueError("blank lines")
                        chunk = Chunk({w: _text(table.column(w)) if w in text
                                       else np.asarray(table.column(w).to_numpy(), dtype=np.float64) for w in wanted},
                                      numbers)
                    except (pa.ArrowException, ValueError):
                        chunk = self._parse_block(block, line, wanted, index, tolerate, text)
                    line += rows
                    yield chunk
            except _LongLineError:
                raise LogFormatError(f"{self.path}: line {line} is longer than {MAX_LINE} bytes: "
                                     "not a row of numbers") from None

    def _parse_block(self, block: bytes, line: int, wanted: list[str], index: list[int],
                     tolerate: bool, text: list[str]) -> Chunk:
        """The slow, exact parse of a block PyArrow refused: reads it or names the bad cell."""
        width = len(self.names)
        textual = set(text)
        is_text = [w in textual for w in wanted]
        values: list[list[Any]] = []
        lines: list[int] = []
        bad: list[bool] = []
        for k, raw in enumerate(block.split(b"\n")):
            if not raw.strip():
                continue  # blank line
            fields = raw.rstrip(b"\r").split(b",")
            row: list[Any] = [None if t else np.nan for t in is_text]
            ok = len(fields) == width
            if not ok and not tolerate:
                raise LogFormatError(f"{self.path}: line {line + k} has {len(fields)} fields, "
                                     f"the header has {width}")
            for j, i in enumerate(index if ok else ()):
                cell = fields[i].strip()
                if len(cell) > 1 and cell[0] == cell[-1] == ord('"'):  # a quoted number; a lone quote is an error
                    cell = cell[1:-1].strip()
                if is_text[j]:
                    row[j] = cell.decode("utf-8", errors="replace") if cell else None
                    continue
                if cell.lower() in (b"", b"nan", b"-nan"):
                    continue
                try:
                    row[j] = float(cell)
                except ValueError:
                    if not tolerate:
                        raise LogFormatError(f"{self.path}: line {line + k}, column {wanted[j]!r}: "
                                             f"{_cell(cell)} is not a number") from None
                    ok = False
                    row = [None if t else np.nan for t in is_text]
                    break
            values.append(row)
            lines.append(line + k)
            bad.append(not ok)
        cols = {w: np.array([r[j] for r in values], dtype=object if is_text[j] else np.float64)
                for j, w in enumerate(wanted)}
        return Chunk(cols, np.array(lines, dtype=np.int64), np.array(bad) if any(bad) else None)


def _text(column: Any) -> NDArray[Any]:
    """An Arrow text column as an object array of str, None for empty cells."""
    return np.array(column.to_pylist(), dtype=object)


class _LongLineError(Exception):
    """The next line is longer than MAX_LINE."""


def _blocks(fh: BinaryIO, size: int = 1 << 22) -> Iterator[bytes]:
    """Blocks of whole lines of about ``size`` bytes, trailing blank lines dropped; small
    blocks keep memory flat (a chunk is several of them)."""
    carry = b""
    while True:
        data = fh.read(size)
        buf = carry + data
        if not data:
            buf = buf.rstrip()
            if buf:
                if len(buf) > MAX_LINE and b"\n" not in buf:
                    raise _LongLineError
                yield buf
            return
        end = buf.rfind(b"\n")
        if end < 0:
            if len(buf) > MAX_LINE:
                raise _LongLineError
            carry = buf
            continue
        block, carry = buf[:end], buf[end + 1:]
        yield block


def _join(parts: list[Chunk]) -> Chunk:
    if len(parts) == 1:
        return parts[0]
    bad = None
    if any(p.unreadable is not None for p in parts):
        bad = np.concatenate([np.zeros(len(p), bool) if p.unreadable is None else p.unreadable for p in parts])
    return Chunk({k: np.concatenate([p.columns[k] for p in parts]) for k in parts[0].columns},
                 np.concatenate([p.lines for p in parts]), bad)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def read_table(path: str | Path, text: Sequence[str] = ()) -> dict[str, Array]:
    """A whole table (CSV with a header, or Parquet) as named float columns, empty cells NaN;
    the columns named in ``text`` (e.g. an estimate's ``kind``) as object arrays of str (None
    for empty cells). LogFormatError naming the file, line and column of anything else."""
    reader = TableReader(path)
    parts: dict[str, list[Array]] = {name: [] for name in reader.names}
    for chunk in reader.chunks(text=text):
        for name in reader.names:
            parts[name].append(chunk.columns[name])
    if not parts[reader.names[0]]:
        raise LogFormatError(f"{path}: no data rows")
    return {name: np.concatenate(p) for name, p in parts.items()}


def _arrow_column(name: str, value: Any, path: Path) -> pa.Array:
    """One column as an Arrow array: numbers as they are (NaN -> empty), text (str items, None
    for empty) as strings, other Python items (ints with None) as float64."""
    import pyarrow as pa
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise InputError(f"{path}: column {name!r} must be one-dimensional, got shape {arr.shape}")
    if arr.dtype.kind == "b":
        arr = arr.astype(np.int8)  # 0/1: CSV would spell true/false, which a numeric table cannot read
    if arr.dtype.kind in "fiu":  # from its buffers: pa.array would import numpy.ma (~8 ms at start-up)
        arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("="))
        valid = ~np.isnan(arr) if arr.dtype.kind == "f" else None
        bitmap = None if valid is None or valid.all() else pa.py_buffer(np.packbits(valid, bitorder="little"))
        return pa.Array.from_buffers(pa.from_numpy_dtype(arr.dtype), len(arr), [bitmap, pa.py_buffer(arr)])
    if arr.dtype.kind in "US":
        return pa.array(arr.astype(str))
    items = list(arr)
    if any(isinstance(v, str) for v in items) or all(v is None for v in items):
        return pa.array([None if v is None else str(v) for v in items], type=pa.string())
    try:
        return pa.array(np.array([np.nan if v is None else v for v in items], dtype=np.float64), from_pandas=True)
    except (TypeError, ValueError):
        raise InputError(f"{path}: column {name!r} must hold numbers, text or None") from None


class TableWriter:
    """A table written in chunks, CSV or Parquet by the path's suffix, atomically.

    The rows go to a temporary file in the target's folder, which replaces the target when the
    ``with`` block ends without an exception; on any exception (or interruption) it is removed
    and a previous file at ``path`` stays as it was.

    Args:
        path: the output (.csv or .parquet); its folder is created.
        inputs: the files and folders the run reads: an output that is one of them, or inside
            one of them, is refused (OutputError) before anything is written.
    """

    def __init__(self, path: str | Path, inputs: Sequence[str | Path] = ()) -> None:
        self.path = Path(path)
        self.format = table_format(self.path)
        refuse_overwriting_inputs(self.path, inputs)
        if self.path.is_dir():
            raise OutputError(f"cannot write {self.path}: it is a folder")
        self._names: list[str] | None = None
        self._schema: pa.Schema | None = None
        self._file: Any = None
        self._parquet: pq.ParquetWriter | None = None
        self._tmp: Path | None = None
        self.rows = 0

    def __enter__(self) -> TableWriter:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            remove_stale(self.path)
            fd, name = tempfile.mkstemp(dir=self.path.parent, prefix=temporary_prefix(self.path), suffix=".tmp")
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self._tmp = Path(name)
        self._file = os.fdopen(fd, "wb")
        return self

    def write(self, columns: Mapping[str, ArrayLike]) -> None:
        """Append one chunk: named columns of equal length; the first chunk fixes the names
        (and, for Parquet, the types). NaN and None are written as empty cells (nulls).

        Types: NumPy numbers as they are (booleans as 0/1), str items (None for empty) as
        text, other Python items (ints with None) as float64. A list of only None is text:
        give numeric columns with gaps as float arrays with NaN, so that Parquet keeps them
        numeric even when the first chunk has no value.
        """
        import pyarrow as pa
        if self._file is None:
            raise InputError(f"{self.path}: TableWriter.write outside its 'with' block")
        names = list(columns)
        if self._names is None:
            if not names:
                raise InputError(f"{self.path}: a table needs at least one column")
            self._names = names
        elif names != self._names:
            raise InputError(f"{self.path}: every chunk must have the columns {self._names}, got {names}")
        arrays = [_arrow_column(n, columns[n], self.path) for n in names]
        lengths = {n: len(a) for n, a in zip(names, arrays)}
        if len(set(lengths.values())) > 1:
            raise InputError(f"{self.path}: columns of unequal lengths {lengths}")
        table = pa.table(arrays, names=names)
        try:
            if self.format == "csv":
                self._write_csv(table)
            else:
                self._write_parquet(table)
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.rows += table.num_rows

    def _write_csv(self, table: pa.Table) -> None:
        import pyarrow as pa
        import pyarrow.csv as pacsv
        if self._schema is None:
            self._schema = table.schema
            head = io.StringIO()
            csv.writer(head, lineterminator="\n").writerow(table.column_names)
            self._file.write(head.getvalue().encode())
        try:
            pacsv.write_csv(table, self._file, pacsv.WriteOptions(include_header=False, quoting_style="none"))
        except pa.ArrowInvalid as exc:
            raise InputError(f"{self.path}: text cells cannot hold commas, quotes or line breaks "
                             f"({_first_line(exc)})") from None

    def _write_parquet(self, table: pa.Table) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq
        if self._schema is None:
            self._schema = table.schema
            self._parquet = pq.ParquetWriter(self._file, self._schema)
        elif table.schema != self._schema:
            try:
                table = table.cast(self._schema)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                raise InputError(f"{self.path}: a chunk's column types differ from the first chunk's "
                                 f"({_first_line(exc)})") from None
        assert self._parquet is not None
        self._parquet.write_table(table)

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        tmp, self._tmp = self._tmp, None
        try:
            if kind is not None:
                return  # the temporary file goes (below); the exception goes on
            if self._names is None:
                raise InputError(f"{self.path}: nothing was written (no chunk of columns)")
            if self._parquet is not None:
                self._parquet.close()
                self._parquet = None
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None
            assert tmp is not None
            os.chmod(tmp, _mode(self.path))
            os.replace(tmp, self.path)
            tmp = None
        except OSError as err:
            raise OutputError(f"cannot write {self.path}: {err.strerror or err}") from None
        finally:
            with contextlib.suppress(Exception):
                if self._parquet is not None:
                    self._parquet.close()
            self._parquet = None
            with contextlib.suppress(OSError):
                if self._file is not None:
                    self._file.close()
            self._file = None
            if tmp is not None:
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _mode(path: Path) -> int:
    """The permissions of the file being replaced, or those a new file gets (mkstemp's are 0600)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def temporary_prefix(path: str | Path) -> str:
    """The name prefix of the temporary file or folder an output is written into before it
    replaces ``path``: hidden, and carrying the writer's process id, by which a later run
    tells a dead run's leftover (SIGKILL, a power cut) from a live one's."""
    return f".{Path(path).name}.{os.getpid()}."


def remove_stale(path: str | Path) -> list[Path]:
    """Remove the temporary outputs that runs killed while writing ``path`` left beside it
    (see ``temporary_prefix``: their process is gone), and warn about those whose process
    is still running or cannot be told (an older vfsensor's, named without one). Returns
    the ones removed."""
    path = Path(path)
    pattern = re.compile(re.escape(f".{path.name}.") + r"(?:(\d+)\.)?[A-Za-z0-9_]{8}(?:\.tmp)?$")
    removed: list[Path] = []
    try:
        entries = list(path.parent.iterdir()) if path.parent.is_dir() else []
    except OSError:
        return removed
    for entry in entries:
        match = pattern.match(entry.name)
        if match is None:
            continue
        pid = int(match.group(1)) if match.group(1) else None
        if pid is not None and pid != os.getpid() and not _alive(pid):
            with contextlib.suppress(OSError):
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
                removed.append(entry)
                continue
        if pid != os.getpid():
            owner = f"of process {pid}, still running" if pid is not None else "of an unknown run"
            warnings.warn(f"{entry}: a temporary output for {path.name} {owner}; remove it if no run is writing "
                          f"{path.name}", VfsensorWarning, stacklevel=2)
    if removed:
        warnings.warn(f"removed {len(removed)} temporary output(s) of killed runs beside {path}: "
                      f"{', '.join(e.name for e in removed)}", VfsensorWarning, stacklevel=2)
    return removed


def remove_own(path: str | Path) -> None:
    """Remove the temporary outputs this process left beside ``path``: a signal that lands
    while a writer opens (between creating its temporary file or folder and entering its
    ``with`` block) leaves one that the writer's own clean-up never saw."""
    path = Path(path)
    prefix = temporary_prefix(path)
    with contextlib.suppress(OSError):
        for entry in path.parent.iterdir():
            if entry.name.startswith(prefix):
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (signal 0 checks without sending anything)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError as exc:  # EPERM: it exists, as another user's
        return exc.errno == errno.EPERM
    return True


def refuse_overwriting_inputs(path: str | Path, inputs: Sequence[str | Path]) -> None:
    """OutputError if the output ``path`` is one of ``inputs``, inside an input folder, or a
    folder holding an input (a bag folder replaces what is at its path)."""
    out = Path(path).resolve()
    for given in inputs:
        inp = Path(given).resolve()
        same = out == inp or (out.exists() and inp.exists() and os.path.samefile(out, inp))
        if same:
            raise OutputError(f"output {path} is the input {given}: choose another output path")
        if inp.is_dir() and out.is_relative_to(inp):
            raise OutputError(f"output {path} is inside the input folder {given}: choose another output path")
        if inp.exists() and inp.is_relative_to(out):
            raise OutputError(f"output {path} holds the input {given}: choose another output path")


def write_table(path: str | Path, columns: Mapping[str, ArrayLike], inputs: Sequence[str | Path] = ()) -> None:
    """Write named columns (equal lengths) at once, atomically; see TableWriter."""
    with TableWriter(path, inputs) as writer:
        writer.write(columns)
