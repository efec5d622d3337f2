"""Safe files: atomic replacement, refusal to overwrite inputs, one reader.

Every file this project writes goes through :func:`replace_atomic` (or
:func:`write_text` / :func:`write_bytes` on top of it): the content is
written to a temporary file of the same directory, flushed, fsynced and
renamed over the target with :func:`os.replace`, then the directory is
fsynced. A kill or a full disk at any moment leaves either the old file
or the new one, never a torn one, and a failed run leaves an existing
output untouched.

Every JSON file this project reads goes through :func:`read_json`, which
turns each way a file can be unreadable (missing, a directory, not UTF-8,
invalid or too deeply nested JSON, NaN literals, numbers beyond the
double range) into one :class:`~robust_region.exceptions.FormatError`
naming the file and the problem; :func:`read_points` does the same for
``.npy`` arrays of points (refusing ``.npz`` archives, empty arrays and
complex, object or other non-real dtypes rather than converting them).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .exceptions import FormatError, OutputError

#: Suffix of the temporary files of atomic writes; a file with it in a
#: results directory is a leftover of a killed write.
TEMPORARY_SUFFIX: str = ".partial"


def replace_atomic(
    path: str | os.PathLike[str],
    write: Callable[[Path], object],
    *,
    durable: bool = True,
) -> Path:
    """Replace a file atomically (and durably).

    Args:
        path: The file to create or replace (its directory must exist).
        write: Writes the whole content into the temporary file it is
            given (a path in the same directory).
        durable: Also fsync the file and its directory, so that the new
            content survives a power loss. False keeps the atomicity
            against kills of the process (the rename is atomic) and
            spares two fsyncs (about 4 ms each here): for the many result
            files of a batch, whose resume re-checks every file anyway.

    Returns:
        ``path`` as a :class:`~pathlib.Path`, exactly as given.

    Raises:
        InvalidInputError: If the directory does not exist, ``path`` is a
            directory, or the file cannot be written (permissions, full
            disk); the old file, if any, is left as it was.
    """
    target = Path(path)
    directory = target.parent
    temporary = _temporary_beside(target)
    try:
        write(temporary)
        if durable:
            with open(temporary, "rb+") as stream:
                os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)  # mkstemp makes it 0600
        os.replace(temporary, target)
    except OSError as exn:
        temporary.unlink(missing_ok=True)
        raise OutputError(
            str(target), f"cannot write it: {exn.strerror or exn}"
        ) from exn
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    if durable:
        fsync_directory(directory)
    return target


def _temporary_beside(target: Path) -> Path:
    """A new empty temporary file in the folder of ``target``.

    Raises:
        OutputError: ``target`` is a directory, its folder does not exist
            or cannot be written.
    """
    if target.is_dir():
        raise OutputError(str(target), "is a directory")
    directory = target.parent
    if not directory.is_dir():
        raise OutputError(
            str(target), f"its folder {str(directory)!r} does not exist"
        )
    try:
        handle, name = tempfile.mkstemp(
            dir=directory, prefix=f".{target.name}.", suffix=TEMPORARY_SUFFIX
        )
    except OSError as exn:
        raise OutputError(
            str(target), f"cannot write there: {exn.strerror}"
        ) from exn
    os.close(handle)
    return Path(name)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Replace ``path`` atomically by ``text`` (UTF-8)."""
    return replace_atomic(
        path, lambda temporary: temporary.write_text(text, encoding="utf-8")
    )


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace ``path`` atomically by ``data``."""
    return replace_atomic(path, lambda temporary: temporary.write_bytes(data))


def write_json(
    path: str | os.PathLike[str], document: Any, *, indent: int | None = 1
) -> Path:
    """Replace ``path`` atomically by a strict JSON document.

    Raises:
        InvalidInputError: ``document`` holds NaN or infinities (not
            JSON), or the file cannot be written.
    """
    try:
        text = json.dumps(document, indent=indent, allow_nan=False)
    except ValueError as exn:
        raise OutputError(str(path), f"not strict JSON ({exn})") from exn
    return write_text(path, text + "\n")


def fsync_directory(path: str | os.PathLike[str]) -> None:
    """Make a rename in a directory durable (no-op off POSIX)."""
    if os.name != "posix":  # pragma: no cover
        return
    handle = os.open(path, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def remove_temporaries(directory: str | os.PathLike[str]) -> int:
    """Remove the temporary files that killed writes left in a directory.

    Returns:
        The number of files removed.
    """
    count = 0
    for temporary in Path(directory).glob(f".*{TEMPORARY_SUFFIX}"):
        temporary.unlink(missing_ok=True)
        count += 1
    return count


def refuse_same_file(
    output: str | os.PathLike[str],
    inputs: Iterable[str | os.PathLike[str] | None],
) -> None:
    """Refuse an output path that is one of the inputs, before any work.

    Two paths are the same file when they resolve to the same path or
    (for existing files) :func:`os.path.samefile` says so (hard links).

    Raises:
        InvalidInputError: Naming the output and the input it would
            overwrite.
    """
    out = Path(output)
    for source in inputs:
        if source is None:
            continue
        path = Path(source)
        same = out.resolve() == path.resolve()
        if not same and out.exists() and path.exists():
            try:
                same = os.path.samefile(out, path)
            except OSError:
                same = False
        if same:
            raise OutputError(
                str(out),
                f"is the input file {str(path)!r}; it would be overwritten",
            )


def read_text(path: str | os.PathLike[str]) -> str:
    """The UTF-8 text of a file.

    Raises:
        FormatError: Naming the file: missing, a directory, unreadable or
            not UTF-8.
    """
    source = Path(path)
    if source.is_dir():
        raise FormatError(str(source), "is a directory, not a file")
    try:
        data = source.read_bytes()
    except OSError as exn:
        raise FormatError(
            str(source), f"cannot read it: {exn.strerror or exn}"
        ) from exn
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exn:
        raise FormatError(
            str(source), f"not UTF-8 text (byte {exn.start})"
        ) from exn


def parse_json(text: str, source: str = "<string>") -> Any:
    """Decode strict JSON, with every failure as one :class:`FormatError`.

    Refuses NaN/Infinity literals, nesting too deep for the decoder and
    integers beyond the double range (which no number of this project can
    be).

    Args:
        text: The JSON text.
        source: What to name in errors (a file path, ``"line 3"``...).

    Raises:
        FormatError: Naming ``source`` and the problem.
    """

    def constant(name: str) -> Any:
        raise FormatError(source, f"{name} is not a JSON number")

    def integer(digits: str) -> int:
        value = int(digits)
        try:
            float(value)
        except OverflowError:
            raise FormatError(
                source,
                f"integer {digits[:12]}... ({len(digits)} digits) is beyond "
                "the double range",
            ) from None
        return value

    def real(digits: str) -> float:
        value = float(digits)
        if not math.isfinite(value):
            raise FormatError(
                source, f"number {digits} is beyond the double range"
            )
        return value

    try:
        return json.loads(
            text, parse_constant=constant, parse_int=integer, parse_float=real
        )
    except FormatError:
        raise
    except OverflowError as exn:
        raise FormatError(source, f"number out of range ({exn})") from exn
    except RecursionError as exn:
        raise FormatError(source, "JSON nested too deeply") from exn
    except ValueError as exn:  # json.JSONDecodeError, int digit limits
        raise FormatError(source, f"invalid JSON: {exn}") from exn


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a strict JSON file (see :func:`parse_json`).

    Raises:
        FormatError: Naming the file and the problem.
    """
    return parse_json(read_text(path), str(path))


def check_output(path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that :func:`replace_atomic` can write a file.

    Creates and removes a temporary file in the target's directory, so a
    missing folder, a directory given as the output, missing permissions
    or a read-only file system are found before a long computation rather
    than after it.

    Args:
        path: The file to be written later.

    Returns:
        ``path`` as a :class:`~pathlib.Path`, exactly as given.

    Raises:
        InvalidInputError: With the same messages as
            :func:`replace_atomic`.
    """
    target = Path(path)
    _temporary_beside(target).unlink(missing_ok=True)
    return target


def write_npy(path: str | os.PathLike[str], array: npt.ArrayLike) -> Path:
    """Replace ``path`` atomically by a ``.npy`` file of ``array``.

    Unlike :func:`numpy.save` given a file name, the file written is
    exactly ``path``: no ``.npy`` suffix is appended.

    Args:
        path: The file to create or replace.
        array: The array (saved without pickling).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InvalidInputError: As :func:`replace_atomic`.
    """
    data = np.asarray(array)

    def write(temporary: Path) -> None:
        with open(temporary, "wb") as stream:
            np.save(stream, data, allow_pickle=False)

    return replace_atomic(path, write)


#: First bytes of every ``.npy`` file.
_NPY_MAGIC = b"\x93NUMPY"

#: First bytes of a zip archive (``.npz`` files).
_ZIP_MAGIC = b"PK\x03\x04"


def read_points(path: str | os.PathLike[str], columns: int = 3) -> np.ndarray:
    """Read a ``.npy`` file of points (N, ``columns``) of finite reals.

    Integer arrays are converted to float; everything else that is not
    exactly such an array is refused rather than converted: ``.npz``
    archives, pickles and other files, object, string, boolean,
    structured and complex dtypes (whose imaginary part a conversion
    would drop), other shapes, empty arrays and non-finite values.

    Args:
        path: The ``.npy`` file.
        columns: Coordinates per point.

    Returns:
        The points, shape (N, ``columns``), float64 (a new array).

    Raises:
        FormatError: Naming the file and the problem.
    """
    source = Path(path)
    name = str(source)
    if source.is_dir():
        raise FormatError(name, "is a directory, not a file")
    try:
        with open(source, "rb") as stream:
            magic = stream.read(len(_NPY_MAGIC))
            if magic.startswith(_ZIP_MAGIC):
                raise FormatError(
                    name,
                    "is an .npz archive; expected one .npy array (save it "
                    "with numpy.save)",
                )
            if magic != _NPY_MAGIC:
                raise FormatError(name, "not a .npy file")
            stream.seek(0)
            points = np.load(stream, allow_pickle=False)
    except FormatError:
        raise
    except OSError as exn:
        raise FormatError(
            name, f"cannot read it: {exn.strerror or exn}"
        ) from exn
    except ValueError as exn:
        if "allow_pickle" in str(exn):
            raise FormatError(
                name, "holds Python objects (object dtype); expected numbers"
            ) from exn
        raise FormatError(name, f"not a valid .npy file ({exn})") from exn
    except EOFError as exn:
        raise FormatError(name, "not a valid .npy file (truncated)") from exn
    kind = points.dtype.kind
    if kind == "c":
        raise FormatError(
            name,
            f"complex values ({points.dtype}); expected real coordinates",
        )
    if kind not in "iuf":
        raise FormatError(
            name, f"expected real numbers, got dtype {points.dtype}"
        )
    if points.ndim != 2 or points.shape[1] != columns:
        raise FormatError(
            name, f"expected shape (N, {columns}), got {points.shape}"
        )
    if points.shape[0] == 0:
        raise FormatError(name, f"holds no points (shape {points.shape})")
    with np.errstate(over="ignore"):
        values = np.array(points, dtype=np.float64)
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise FormatError(
            name,
            f"{int(bad.any(axis=1).sum())} points with non-finite "
            f"coordinates (the first is row {row})",
        )
    return values


def make_directory(path: str | os.PathLike[str]) -> Path:
    """Create an output directory (and its parents) if it is missing.

    Args:
        path: The directory.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InvalidInputError: ``path`` (or a parent) is a file, or the
            directory cannot be created.
    """
    directory = Path(path)
    if directory.exists() and not directory.is_dir():
        raise OutputError(str(directory), "is a file, not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exn:
        raise OutputError(
            str(directory),
            f"cannot create the directory: {exn.strerror or exn}",
        ) from exn
    return directory
