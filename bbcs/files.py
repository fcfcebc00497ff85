"""Files a user names on the command line: documents read with a bound, and where outputs may go.

Every reader of a user's file (a scenario, a mission, landmarks, JSON given to ``comets bb put``) goes
through :func:`read_document`, which refuses what is not a document of bounded size in UTF-8 with one
clear reason (:class:`FileRefused`) instead of a traceback. Outputs go only into folders that exist:
:func:`output_file` and :func:`output_folder` never create a missing parent (a typo would otherwise
scatter folders anywhere, the filesystem root included) and never take a file for a folder.
"""

from __future__ import annotations

import json
from pathlib import Path

from bbcs.errors import BlackboardError

MAX_DOCUMENT_BYTES = 4_000_000
"""The largest YAML or JSON document a command reads (scenarios and missions are a few kilobytes)."""


class FileRefused(BlackboardError, ValueError):
    """A file argument that cannot be used, and why (``str`` names the file)."""


def read_text(path: Path, *, max_bytes: int = MAX_DOCUMENT_BYTES) -> str:
    """The UTF-8 text of a file of at most ``max_bytes``."""
    path = Path(path)
    try:
        if path.is_dir():
            raise FileRefused(f"{path}: a folder, not a file")
        if path.stat().st_size > max_bytes:
            raise FileRefused(f"{path}: {path.stat().st_size} bytes, over the {max_bytes}-byte limit of a document")
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise FileRefused(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise FileRefused(f"{path}: not UTF-8 text (byte {exc.start}): a binary file?") from None
    except OSError as exc:
        raise FileRefused(f"{path}: cannot read it: {exc.strerror or exc}") from None


def _parse(load, text: str, what: str, kind: str, errors: tuple[type[Exception], ...]) -> object:
    try:
        return load(text)
    except errors as exc:
        detail = " ".join(str(exc).split())               # one line: parsers' messages span several
        raise FileRefused(f"{what} is not {kind}: {detail[:300]}") from None
    except RecursionError:
        raise FileRefused(f"{what} nests too deeply") from None


def parse_json(text: str, *, what: str = "JSON") -> object:
    """JSON text as Python values; FileRefused for text that is not JSON or nests too deeply."""
    return _parse(json.loads, text, what, "JSON", (json.JSONDecodeError,))


def read_document(path: Path, *, max_bytes: int = MAX_DOCUMENT_BYTES) -> object:
    """A YAML (or JSON, which YAML reads) document's content."""
    import yaml

    return _parse(yaml.safe_load, read_text(path, max_bytes=max_bytes), str(path), "valid YAML", (yaml.YAMLError,))


def output_file(path: Path) -> Path:
    """``path`` as a file to write: its folder must exist and it must not be a folder."""
    path = Path(path)
    if path.is_dir():
        raise FileRefused(f"{path}: a folder; give the file to write")
    if not path.parent.is_dir():
        raise FileRefused(f"{path.parent}: no such folder (create it first)")
    return path


def output_folder(path: Path, *, create: bool = True) -> Path:
    """``path`` as a folder to write into, created if missing (``create``) when its own parent exists."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileRefused(f"{path}: a file, not a folder; give a folder for the output")
    if not path.exists():
        if not path.parent.is_dir():
            raise FileRefused(f"{path.parent}: no such folder (create it first)")
        if not create:
            return path
        try:
            path.mkdir()
        except OSError as exc:
            raise FileRefused(f"{path}: cannot create it: {exc.strerror or exc}") from None
    return path
