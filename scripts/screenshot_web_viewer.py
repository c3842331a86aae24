"""Open a recording in rerun's web viewer under headless Chromium and save a screenshot (what a person sees
with the stored blueprint).

    python scripts/screenshot_web_viewer.py logs/RUN.rrd --out docs/web_viewer.png

Needs Debian's Chromium (``apt-get install -y chromium``) and playwright's Python package
(``pip install playwright``; no browser download: the system Chromium is driven through
``executable_path``). The viewer is served from this machine only (``--bind 127.0.0.1``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path


def serve(rrd: Path, rerun: str, port: int, grpc_port: int, timeout_s: float) -> tuple[subprocess.Popen, str]:
    """Start ``rerun --serve-web`` on `rrd`; (the process, the viewer URL it printed)."""
    cmd = [rerun, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(port), "--port", str(grpc_port),
           str(rrd)]  # fmt: skip
    # its own process group: the `rerun` entry point runs the viewer binary as a child, stopped with it
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )
    found: list[str] = []
    lines: list[str] = []

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            m = re.search(rf"http://127\.0\.0\.1:{port}\S*", line)
            if m and not found:
                found.append(m.group(0))

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not found and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    if not found:
        os.killpg(proc.pid, signal.SIGKILL)
        raise SystemExit(f"rerun did not print a viewer URL within {timeout_s} s:\n{''.join(lines)[-2000:]}")
    url = found[0]
    if "url=" not in url:  # the page alone opens the welcome screen: point it at the served recording
        url = f"{url.rstrip('/')}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy"
    return proc, url


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/web_viewer.png"))
    ap.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    ap.add_argument("--rerun", default=str(Path(sys.executable).with_name("rerun")))
    ap.add_argument("--port", type=int, default=9090, help="web viewer port")
    ap.add_argument("--grpc-port", type=int, default=9876)
    ap.add_argument("--size", type=int, nargs=2, default=(1600, 1000), help="window WIDTH HEIGHT (px)")
    ap.add_argument("--wait-s", type=float, default=25.0, help="seconds to let the viewer load and draw")
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    proc, url = serve(a.recording, a.rerun, a.port, a.grpc_port, timeout_s=60)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=a.chromium, headless=True,
                                        args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                                              "--ignore-gpu-blocklist", "--no-sandbox"])  # fmt: skip
            page = browser.new_page(viewport={"width": a.size[0], "height": a.size[1]})
            page.goto(url, timeout=60_000)
            page.wait_for_timeout(a.wait_s * 1000)
            a.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(a.out))
            browser.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    print(f"{a.out} ({url})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
