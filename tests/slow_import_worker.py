"""A worker task whose module takes a while to import: the window in which a spawned worker is still
starting up (tests/test_faults_jobs.py sends Ctrl-C into it)."""
import time

time.sleep(1.5)


def init() -> None:
    pass


def task(item: int) -> int:
    time.sleep(0.5)
    return item
