"""The HTML report in a real headless browser (Debian's chromium): loads cleanly, shows every figure."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_rundir import write_run  # noqa: E402

from evfleet.experiments.report import write_report  # noqa: E402

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not installed (apt-get install -y chromium; .ci/run installs it)"
)

FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]

# Appended to a copy of the report only: at the load event (which waits for every image), record each
# <img>'s decoded size, any error, and every resource the page fetched, into a <pre id="check"> that
# --dump-dom prints. Synchronous on purpose: --dump-dom does not wait for pending promises.
CHECK_SCRIPT = """
<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const res = performance.getEntriesByType('resource').map(r => r.name);
  const out = {
    images: imgs.map(i => ({alt: i.alt, complete: i.complete, w: i.naturalWidth, h: i.naturalHeight,
                            data: i.src.startsWith('data:image/png;base64,')})),
    errors: window.__errors, resources: res, title: document.title,
    figures: document.querySelectorAll('figure').length,
    groups: Array.from(document.querySelectorAll('#indicators th.group')).map(t => t.textContent),
  };
  const pre = document.createElement('pre'); pre.id = 'check'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>
"""


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    assert CHROMIUM is not None
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    runs = [
        write_run(root / "base", seed=1, days=28, retire_below_soh=0.8, data_quality={"rows_read": 10, "kept": 9}),
        write_run(root / "ppo", policy="ppo:model.zip", seed=2, days=28, fade_per_day=0.002),
    ]
    return write_report(runs, root / "report.html", title="browser check")


def test_report_loads_and_every_figure_decodes(report: Path, tmp_path: Path) -> None:
    """In chromium the report raises no error, fetches nothing, and every <img> decodes with a real size."""
    page = tmp_path / "check.html"
    page.write_text(report.read_text(encoding="utf-8").replace("</body>", CHECK_SCRIPT + "</body>"),
                    encoding="utf-8")
    res = _chromium(tmp_path, "--dump-dom", "--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0",
                    page.as_uri())
    assert res.returncode == 0, res.stderr[-2000:]
    m = re.search(r'<pre id="check">(.*?)</pre>', res.stdout, re.S)
    assert m, f"check script produced no result; stdout tail: {res.stdout[-500:]!r}"
    check = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<")
                       .replace("&gt;", ">"))
    assert check["title"] == "browser check"
    assert check["errors"] == []
    assert check["resources"] == [], "the report must not fetch anything"
    assert check["groups"] == ["Profitability", "Battery health", "Grid stress"]
    assert check["figures"] == 4 and len(check["images"]) == 4
    for img in check["images"]:
        assert img["complete"] and img["data"], img
        assert img["w"] >= 300 and img["h"] >= 200, img
    console = [ln for ln in res.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln
               or "Failed to load resource" in ln]
    assert console == []


def test_report_screenshot_is_not_blank(report: Path, tmp_path: Path) -> None:
    """A full-width screenshot of the report has real content: many grey levels and non-trivial variance."""
    image = pytest.importorskip("PIL.Image")
    shot = tmp_path / "shot.png"
    res = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,1800", report.as_uri())
    assert res.returncode == 0 and shot.is_file(), res.stderr[-2000:]
    with image.open(shot) as im:
        assert im.size == (1280, 1800)
        gray = np.asarray(im.convert("L"), dtype=np.float64)
    assert gray.std() > 10.0
    assert np.unique(gray.astype(np.uint8)).size > 50
    assert (gray < 128).mean() > 0.005  # text and lines, not just a white page
