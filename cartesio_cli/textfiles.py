"""Reading the user's text files (stacks, robot files, behaviours) with clear errors.

Bytes are read and decoded strictly as UTF-8 (a BOM is allowed), so that a Latin-1 comment
or a UTF-16 file is reported with its byte offset and line rather than as a decoding
traceback; directories, unreadable and oversized files are refused before parsing.
"""

from __future__ import annotations

from pathlib import Path

from cartesio_cli.errors import CartesioError

#: Largest text file read (1 MB): shipped stacks are ~5 kB, robot files ~2 kB.
MAX_TEXT_BYTES = 1_000_000
_BOMS = {b"\xff\xfe": "UTF-16", b"\xfe\xff": "UTF-16", b"\x00\x00\xfe\xff": "UTF-32"}


def _size_text(n_bytes: int) -> str:
    """``n_bytes`` in the unit a person reads: "256 kB", "3.2 MB"."""
    if n_bytes < 1_000_000:
        return f"{n_bytes / 1e3:.3g} kB"
    return f"{n_bytes / 1e6:.3g} MB"


def read_text(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a ``what``: "stack file", "robot file"...)."""
    path = Path(path)
    if not path.exists():
        raise CartesioError(f"{what} not found", file=path)
    if not path.is_file():
        raise CartesioError(f"expected a {what}, got a directory or special file", file=path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise CartesioError(
                f"{what} too large: {_size_text(size)} (at most {_size_text(max_bytes)})",
                file=path,
            )
        data = path.read_bytes()[: max_bytes + 1]
    except OSError as exc:
        raise CartesioError(f"cannot read the {what}: {exc.strerror}", file=path) from None
    for bom, encoding in _BOMS.items():
        if data.startswith(bom):
            raise CartesioError(f"the {what} is {encoding}: save it as UTF-8", file=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise CartesioError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start}"
            " (save the file as UTF-8)",
            file=path,
            line=line,
        ) from None
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise CartesioError(
            f"the {what} contains a NUL byte: not a text file", file=path, line=line
        )
    return text
