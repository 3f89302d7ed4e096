"""Progress of long operations (adding views, building, evaluating), drawn by tqdm.

Every long operation takes ``progress``: a callable ``progress(stage, done, total)``, ``True`` for
:class:`StageBars` on stderr (tqdm's, so they work in terminals and, through ``tqdm.auto``, as
widgets in notebooks), or ``None``/``False`` for none. The command line's ``-q`` passes ``None``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["ProgressCallback", "StageBars", "progress_callback"]

#: ``progress(stage, done, total)``: ``done`` of ``total`` steps of ``stage`` are done; the stage
#: ``"done"`` ends the last one.
ProgressCallback = Callable[[str, int, int], None]


class StageBars:
    """A :data:`ProgressCallback` that draws one tqdm bar per stage.

    A new stage closes the previous stage's bar, shown complete (a stage need not report its
    end), and the stage ``"done"`` closes the last. The bars stay on screen, one line per stage.

    Parameters
    ----------
    file : text stream, optional
        Where to draw; default stderr. A notebook draws widgets where ipywidgets is installed.
    """

    def __init__(self, file: TextIO | None = None) -> None:
        self.file = file
        self._bar: Any = None
        self._stage: str | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage == "done":
            self.close()
            return
        if stage != self._stage:
            self.close()
            self._bar = _tqdm()(total=total, desc=stage, file=self.file, leave=True, dynamic_ncols=True)
            self._stage = stage
        if self._bar.total != total:
            self._bar.total = total
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        """Close the current stage's bar, showing it complete."""
        if self._bar is None:
            return
        if self._bar.total is not None:
            self._bar.update(self._bar.total - self._bar.n)
        self._bar.close()
        self._bar, self._stage = None, None


def progress_callback(progress: ProgressCallback | bool | None) -> ProgressCallback | None:
    """The callback ``progress`` stands for: ``True`` → :class:`StageBars`, ``None`` or ``False`` →
    None, a callable → itself."""
    if progress is True:
        return StageBars()
    if progress is None or progress is False:
        return None
    return progress


def _tqdm() -> Any:
    # tqdm.auto picks the notebook widget where ipywidgets runs, else the text bar; imported on
    # first use, so importing vdtex stays quick.
    from tqdm.auto import tqdm

    return tqdm
