"""The job layer every command that writes an output folder shares (docs/CONVENTIONS.md for the folders).

    ownership   the ``.camloop-owned`` record of what camloop wrote; --overwrite deletes exactly that
    lock        one writer at a time: flock on ``.camloop.lock``, the holder's PID in the message
    interrupts  Ctrl-C and SIGTERM -> KeyboardInterrupt (exit 130); workers never see Ctrl-C
    workers     a process pool that stops its workers when the command stops
"""
from __future__ import annotations
