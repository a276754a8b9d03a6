"""Reading a robot description file (URDF, MJCF) safely: XML text told from a path, regular
files only (a FIFO, a directory or a device is refused before it is opened, so that no read
blocks), and the limits of size (:data:`MAX_MODEL_BYTES`) and time (:data:`MAX_MODEL_SECONDS`);
both are module attributes a user may assign."""

from __future__ import annotations

import os
import stat
import time

from .. import _convert as cv
from .._errors import ConfigError

__all__ = ["MAX_MODEL_BYTES", "MAX_MODEL_SECONDS"]

#: The largest robot description :meth:`avservo.SerialChain.from_urdf` and
#: :meth:`avservo.SerialChain.from_mjcf` read (bytes, the files an MJCF includes counted
#: together): a robot of a few hundred links is well under 1 MB. Assign another value to change
#: it (``float("inf")``: none).
MAX_MODEL_BYTES = 16 * 2**20

#: The longest a URDF or MJCF may take to read (s, wall time): avservo's own work on the
#: model is checked against it as it goes (MuJoCo's compilation of an MJCF is bounded by
#: :data:`MAX_MODEL_BYTES` instead). Assign another value to change it.
MAX_MODEL_SECONDS = 30.0


_BOM = "\ufeff"


def _looks_like_xml(source: str | bytes) -> bool:
    """XML text, not a path: its first character after an optional UTF-8 byte-order mark and
    white space is ``<`` (no file path of a URDF starts so)."""
    if isinstance(source, (bytes, bytearray)):
        return bytes(source).removeprefix(b"\xef\xbb\xbf").lstrip().startswith(b"<")
    return source.removeprefix(_BOM).lstrip().startswith("<")


class _Deadline:
    """The time limit of reading a model (:data:`MAX_MODEL_SECONDS` from now): ``check()``
    raises a :class:`ConfigError` naming ``what`` once it has passed."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.limit = cv.scalar(
            MAX_MODEL_SECONDS, "avservo.models.files.MAX_MODEL_SECONDS", positive=True, inf_ok=True
        )
        self.end = time.monotonic() + self.limit

    def check(self) -> None:
        if time.monotonic() > self.end:
            raise ConfigError(
                f"invalid {self.what}: reading it took longer than {self.limit:g} s "
                "(avservo.models.files.MAX_MODEL_SECONDS; raise it for a model this large)",
                self.what,
                f"a model read within {self.limit:g} s",
            )


def _size_limit(size: int, what: str, expected: str) -> None:
    """Refuses a model of more than :data:`MAX_MODEL_BYTES` bytes."""
    limit = cv.scalar(MAX_MODEL_BYTES, "avservo.models.files.MAX_MODEL_BYTES", positive=True, inf_ok=True)
    if size > limit:
        raise ConfigError(
            f"invalid {what.lower()}: the model is {size / 2**20:.1f} MiB, more than the "
            f"{limit / 2**20:.1f} MiB of avservo.models.files.MAX_MODEL_BYTES (raise it for a model this "
            "large)",
            what.lower(),
            expected,
        )


def _read_regular_file(source: str | os.PathLike[str] | bytes, what: str, used: int = 0) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_MODEL_BYTES` - ``used`` bytes.
    Anything else (a FIFO, a directory, a device, a socket) is refused from ``os.stat`` before
    it is opened, so that a FIFO cannot block the call; the file is then opened non-blocking
    and checked again with ``fstat``, in case it was replaced."""
    path = os.fsdecode(source)
    expected = f"a {what} file path or the {what} XML text"

    def fail(problem: str) -> ConfigError:
        return ConfigError(f"invalid {what.lower()}: {problem}", what.lower(), expected)

    try:
        st = os.stat(path)
    except (OSError, ValueError) as e:
        raise fail(f"cannot read the file {path!r}: {getattr(e, 'strerror', None) or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"{path!r} is not a regular file ({_file_kind(st.st_mode)})")
    _size_limit(used + st.st_size, what, expected)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as e:
        raise fail(f"cannot read the file {path!r}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"{path!r} is not a regular file ({_file_kind(st.st_mode)})")
        _size_limit(used + st.st_size, what, expected)
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(int(min(st.st_size, 2**62)) + 1)
        _size_limit(used + len(data), what, expected)  # a file that grew since fstat
        return data
    except OSError as e:
        raise fail(f"cannot read the file {path!r}: {e.strerror or e}") from None
    finally:
        os.close(fd)


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"
