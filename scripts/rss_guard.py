"""Run a command with a ceiling on its resident memory, and report its peak.

    python scripts/rss_guard.py 16G -- python benches/ulr.py ...

The command's process tree is sampled every 0.2 s; past the ceiling it is killed (exit code 137)
instead of taking the machine down. The peak resident set (the sum over the tree, from /proc) is
printed on stderr when it ends: what benches/README.md reports as "peak RSS".
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time


def _size(text: str) -> int:
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}
    t = text.strip().upper().removesuffix("B")
    return int(float(t[:-1]) * units[t[-1]]) if t[-1:] in units else int(t)


def _tree_rss(pid: int) -> int:
    """Resident bytes of `pid` and its descendants."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/status") as f:
                fields = dict(line.split(":", 1) for line in f if ":" in line)
        except OSError:
            continue
        p = int(entry)
        children.setdefault(int(fields.get("PPid", "0").strip()), []).append(p)
        rss[p] = int(fields.get("VmRSS", "0 kB").split()[0]) * 1024
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += rss.get(p, 0)
        todo.extend(children.get(p, []))
    return total


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--":
        print(__doc__, file=sys.stderr)
        return 2
    limit = _size(argv[0])
    proc = subprocess.Popen(argv[2:], start_new_session=True)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _tree_rss(proc.pid))
        if peak > limit:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            print(f"rss_guard: killed at {peak / 2**30:.2f} GiB (limit {limit / 2**30:.2f} GiB)", file=sys.stderr)
            return 137
        time.sleep(0.2)
    print(f"rss_guard: peak RSS {peak / 2**20:.0f} MiB", file=sys.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
