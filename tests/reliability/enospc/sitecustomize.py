"""Fault injection for the disk-full tests: put this directory on PYTHONPATH and set
LEVR_FAULT_ENOSPC_DIR and LEVR_FAULT_ENOSPC_BYTES; then every file opened for writing under that
directory by Python's `open` shares a budget of that many bytes, and the write that would exceed it
raises OSError(ENOSPC) — what a full disk does to the writer's file layer (io.FileIO), and nothing
else in the process changes. Writes by C libraries (pyarrow, FFmpeg) are not seen; RLIMIT_FSIZE
covers those.
"""

import builtins
import errno
import io
import os
import threading

_DIR = os.environ.get("LEVR_FAULT_ENOSPC_DIR")

if _DIR:
    _root = os.path.realpath(_DIR)
    _left = [int(os.environ.get("LEVR_FAULT_ENOSPC_BYTES", "0"))]
    _lock = threading.Lock()
    _open = builtins.open

    class _FullDiskFileIO(io.FileIO):
        def write(self, b) -> int:
            n = len(memoryview(b))
            with _lock:
                if n > _left[0]:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                _left[0] -= n
            return super().write(b)

    def _faulty_open(file, mode="r", buffering=-1, encoding=None, errors=None, newline=None, closefd=True,
                     opener=None):
        writing = any(c in mode for c in "wax+")
        if writing and isinstance(file, (str, os.PathLike)) and \
                os.path.realpath(os.fspath(file)).startswith(_root + os.sep):
            raw = _FullDiskFileIO(file, mode.replace("b", "").replace("t", ""), closefd=closefd, opener=opener)
            if "b" in mode:
                return raw if buffering == 0 else io.BufferedWriter(raw) if "+" not in mode else io.BufferedRandom(raw)
            return io.TextIOWrapper(io.BufferedWriter(raw), encoding=encoding or "utf-8", errors=errors,
                                    newline=newline)
        return _open(file, mode, buffering, encoding, errors, newline, closefd, opener)

    builtins.open = _faulty_open
    io.open = _faulty_open
