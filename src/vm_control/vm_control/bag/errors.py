"""Errors of the bag subpackage: every one is a :class:`vm_control.errors.VmError`.

Each carries the bag ``path`` it concerns, so a node or a CLI can print one line and exit.
"""

from __future__ import annotations

import errno as _errno
import os
from pathlib import Path
from typing import Optional, Union

from ..errors import VmError


class BagError(VmError):
    """Base of the bag errors. Carries ``path`` (the bag directory or file)."""

    def __init__(self, path: Union[str, os.PathLike], message: str) -> None:
        super().__init__(f'{path}: {message}')
        self.path = Path(path)


class BagExistsError(BagError, FileExistsError):
    """The output path exists already: a writer never overwrites (as ``ros2 bag record -o``)."""

    def __init__(self, path: Union[str, os.PathLike]) -> None:
        super().__init__(path, 'exists already; refusing to overwrite it (choose another -o)')


class BagWriteError(BagError, OSError):
    """The bag cannot be written: unwritable path, disk full, I/O error.

    Carries ``errno`` (or None) and ``reason`` (the OS's text).
    """

    def __init__(self, path: Union[str, os.PathLike], what: str,
                 exc: Optional[OSError] = None) -> None:
        self.reason = exc.strerror if exc is not None and exc.strerror else str(exc or '')
        code = exc.errno if exc is not None else None
        name = _errno.errorcode.get(code, '') if code is not None else ''
        detail = f'{self.reason} ({name})' if name else self.reason
        super().__init__(path, f'cannot {what}: {detail}' if detail else f'cannot {what}')
        self.errno = code


class BagReadError(BagError):
    """The bag cannot be read at all (not an MCAP file, no such path, unsupported storage).

    A bag that is only truncated or partly corrupt is *not* an error: the reader yields what is
    readable and lists where it stopped in ``BagReader.issues``.
    """


class BagTopicError(BagError, LookupError):
    """A topic is unknown to the bag, or registered twice with two types. Carries ``topic``."""

    def __init__(self, path: Union[str, os.PathLike], topic: str, message: str) -> None:
        super().__init__(path, f'topic {topic!r}: {message}')
        self.topic = topic
