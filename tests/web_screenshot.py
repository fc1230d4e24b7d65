"""Opens a URL in headless Chromium through chromedriver (WebDriver over
plain HTTP, standard library only), waits, and saves screenshots
<out>.<k>.png every few seconds until the time limit, so the caller can
check what the page rendered."""

import base64
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(base: str, method: str, path: str, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=120) as r:
        return json.loads(r.read())["value"]


def main() -> None:
    url, out, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    port = free_port()
    driver = subprocess.Popen(
        [os.environ.get("CHROMEDRIVER", "chromedriver"), f"--port={port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(100):
            try:
                call(base, "GET", "/status")
                break
            except OSError:
                time.sleep(0.1)
        profile = tempfile.mkdtemp()
        args = [
            "--headless=new",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--disable-quic",
            f"--user-data-dir={profile}",
            "--window-size=1280,800",
        ]
        caps = {
            "capabilities": {
                "alwaysMatch": {
                    "browserName": "chrome",
                    "goog:chromeOptions": {
                        "binary": os.environ.get("CHROMIUM", "/usr/bin/chromium"),
                        "args": args,
                    },
                }
            }
        }
        session = call(base, "POST", "/session", caps)["sessionId"]
        call(base, "POST", f"/session/{session}/url", {"url": url})
        t0 = time.time()
        k = 0
        while time.time() - t0 < seconds:
            time.sleep(5)
            png = base64.b64decode(call(base, "GET", f"/session/{session}/screenshot"))
            with open(f"{out}.{k}.png", "wb") as f:
                f.write(png)
            print(f"{out}.{k}.png", flush=True)
            k += 1
        call(base, "DELETE", f"/session/{session}")
    finally:
        driver.terminate()


if __name__ == "__main__":
    main()
