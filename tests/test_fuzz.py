"""The short fuzzing run of CI (tests/fuzzing.py; ``bash scripts/dev fuzz`` runs the long one): every
reader of outside bytes, mutated inputs from small valid seeds, no exception outside vdtex's errors,
``OSError`` and ``ValueError``, no non-finite result accepted, no execution slower than 5 s."""

from __future__ import annotations

import os

import fuzzing

EXECS = int(os.environ.get("VDTEX_FUZZ_EXECS", "60000"))


def test_mutated_inputs_to_every_reader_are_refused_cleanly_or_read_finite() -> None:
    targets = fuzzing.targets()
    assert {t.name for t in targets} >= {"vdt", "colmap-text", "colmap-binary", "transforms", "obj", "image-exr"}
    report = fuzzing.run(targets, EXECS, None, seed=int(os.environ.get("VDTEX_FUZZ_SEED", "1")))
    assert sum(report.execs.values()) == EXECS
    assert report.findings == [], "\n".join(report.findings[:5])
    print({t: (report.execs[t], report.accepted[t]) for t in report.execs}, f"slowest {report.slowest:.2f} s")
