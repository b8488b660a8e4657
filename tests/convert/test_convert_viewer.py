"""An exported H-Anim file in a real X3D viewer: X_ITE in headless Debian Chromium.

The page and the X_ITE files are served from a localhost http.server; `viewer/check_x3d.mjs` (node +
playwright-core driving /usr/bin/chromium) loads the scene, collects console errors and warnings, reads a
joint's rotation twice and takes two screenshots. `.ci/run` installs Chromium (Debian) and the npm
packages locked in `viewer/package-lock.json`; without them this test skips and says what is missing.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from _convert_bodies import motion_file, shipped_body

from voodoo_cli.outputs.hanim import write_hanim
from voodoo_cli.outputs.poses import read_pose_sequence

VIEWER = Path(__file__).parent / "viewer"
MODULES = VIEWER / "node_modules"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Software WebGL reports its own performance notes as console warnings; they say nothing about the scene.
_DRIVER_NOISE = ("GL Driver Message", "GPU stall due to ReadPixels", "[.WebGL-", "Automatic fallback to software WebGL")

PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><link rel="icon" href="data:,">
<script src="x_ite/x_ite.min.js"></script>
<style>body {{ margin: 0 }} x3d-canvas {{ width: 480px; height: 640px; display: block }}</style></head>
<body><x3d-canvas></x3d-canvas>
<script>
window.addEventListener("load", async () => {{
  try {{
    await X3D.getBrowser("x3d-canvas").loadURL(new X3D.MFString("{scene}"));
    window.voodooStatus = "loaded";
  }} catch (error) {{
    window.voodooStatus = "error: " + error;
  }}
}});
</script></body></html>
"""


def _missing() -> str | None:
    if not os.path.exists(CHROMIUM):
        return "Debian chromium is not installed (apt-get install chromium; .ci/run does it)"
    if shutil.which("node") is None:
        return "node is not installed"
    for package in ("x_ite", "playwright-core"):
        if not (MODULES / package).is_dir():
            return f"npm package {package} is missing: run `npm ci` in {VIEWER} (.ci/run does it)"
    return None


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):
        pass


@pytest.fixture
def served(tmp_path):
    """A localhost server for tmp_path, with X_ITE's dist folder linked in as x_ite/."""
    (tmp_path / "x_ite").symlink_to(MODULES / "x_ite" / "dist", target_is_directory=True)
    handler = functools.partial(_QuietHandler, directory=str(tmp_path))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield tmp_path, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def _png(path: str) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


@pytest.mark.slow
@pytest.mark.skipif(_missing() is not None, reason=f"X3D viewer check not possible: {_missing()}")
def test_x_ite_shows_the_animated_humanoid(served):
    root, url = served
    poses = motion_file(root / "walk.poses.jsonl", shipped_body(), n_frames=30)
    write_hanim(read_pose_sequence(poses), root / "walk.x3d", list(range(30)))
    (root / "page.html").write_text(PAGE.format(scene="walk.x3d"), encoding="utf-8")

    run = subprocess.run(
        ["node", str(VIEWER / "check_x3d.mjs"), f"{url}/page.html", str(root / "shot"), CHROMIUM, "hanim_l_elbow"],
        capture_output=True, text=True, timeout=180, cwd=VIEWER,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])

    assert report["status"] == "loaded", report
    assert report["pageErrors"] == [], report["pageErrors"]
    problems = [m for m in report["console"] if not any(noise in m for noise in _DRIVER_NOISE)]
    assert problems == [], problems
    # The TimeSensor, interpolators and ROUTEs run: the elbow turns between the two readings.
    first, second = report["rotations"]
    assert first != second

    shots = [_png(p) for p in report["screenshots"]]
    background = shots[0][5, 5]
    figure = np.abs(shots[0] - background).sum(axis=2) > 30
    assert 0.01 < figure.mean() < 0.6, f"figure covers {figure.mean():.1%} of the screenshot"
    # Skin-coloured limbs are drawn (red clearly above blue), not just the viewer's own overlay.
    skin = (shots[0][..., 0] - shots[0][..., 2] > 40) & figure
    assert skin.sum() > 500
    assert np.abs(shots[0] - shots[1]).sum(axis=2).astype(bool).mean() > 0.001  # it moved
