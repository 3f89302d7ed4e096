"""Animations of rendered frames: GIF through Pillow, MP4 through imageio-ffmpeg (optional)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import vdtex
from vdtex import animation


def frames(n: int = 3, size: tuple[int, int] = (33, 21)) -> list[np.ndarray]:
    w, h = size
    out = []
    for i in range(n):
        f = np.zeros((h, w, 4), np.float32)
        f[..., 0] = i / max(n - 1, 1)
        f[:, : w // 2, 3] = 1.0  # the right half transparent: shows the background
        out.append(f)
    return out


def test_a_gif_holds_every_frame_over_the_background(tmp_path: Path) -> None:
    path = vdtex.save_animation(tmp_path / "a.gif", frames(), fps=10, background=(0.0, 0.0, 1.0))
    with Image.open(path) as gif:
        assert gif.n_frames == 3 and gif.size == (33, 21) and gif.info["duration"] == 100
        gif.seek(2)
        rgb = np.asarray(gif.convert("RGB"))
    assert tuple(rgb[10, 5]) == (255, 0, 0) and tuple(rgb[10, 30]) == (0, 0, 255)


def test_bad_animations_say_what_is_wrong_and_write_nothing(tmp_path: Path) -> None:
    with pytest.raises(vdtex.InputError, match="expected .gif or .mp4"):
        vdtex.save_animation(tmp_path / "a.avi", frames())
    with pytest.raises(vdtex.InputError, match="at least one frame"):
        vdtex.save_animation(tmp_path / "a.gif", [])
    with pytest.raises(vdtex.InputError, match="frame 1 is 8×8, frame 0 33×21"):
        vdtex.save_animation(tmp_path / "a.gif", [frames()[0], np.zeros((8, 8, 4), np.float32)])
    with pytest.raises(vdtex.InputError, match="fps must be positive"):
        vdtex.save_animation(tmp_path / "a.gif", frames(), fps=0)
    assert list(tmp_path.iterdir()) == []


def test_mp4_needs_its_extra_and_says_which(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(animation, "video_available", lambda: False)
    with pytest.raises(vdtex.MissingExtraError, match=r"pip install 'vdtex\[video\]'") as info:
        vdtex.save_animation(tmp_path / "a.mp4", frames())
    assert isinstance(info.value, ImportError)
    assert list(tmp_path.iterdir()) == []


def test_an_mp4_holds_every_frame(tmp_path: Path) -> None:
    if not animation.video_available():
        pytest.skip("imageio-ffmpeg is not installed (pip install 'vdtex[video]')")
    import subprocess

    import imageio_ffmpeg

    path = vdtex.save_animation(tmp_path / "a.mp4", frames(5), fps=5)
    assert imageio_ffmpeg.count_frames_and_secs(path) == (5, 1.0)
    # imageio-ffmpeg's frame reader leaves pipes open; ffmpeg's own report gives the size.
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", path], capture_output=True, text=True)
    assert "h264" in probe.stderr and " 34x22" in probe.stderr  # odd sides padded to even for H.264
