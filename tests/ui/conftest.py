"""Helpers for the browser tests: a `mimic` server in a child process, headless Chromium."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1024,700",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _find(*names: str) -> str | None:
    for n in names:
        path = shutil.which(n) or (n if Path(n).is_file() else None)
        if path:
            return path
    return None


def browser_or_skip():
    """The selenium module and paths of chromium and its driver, or a visible skip."""
    pytest.importorskip("viser", reason="viser is not installed (pip install 'mimicagent[ui]')")
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed (pip install 'mimicagent[dev]')"
    )
    chrome = _find("chromium", "chromium-browser", "/usr/bin/chromium")
    driver = _find("chromedriver", "/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")
    if not chrome or not driver:
        pytest.skip("headless Chromium is not installed (apt-get install chromium chromium-driver)")
    return webdriver, chrome, driver


class Browsers:
    """Opens headless Chromium windows (each with a fresh profile) and closes them all."""

    def __init__(self) -> None:
        self.webdriver, self.chrome, self.driver = browser_or_skip()
        self.open: list = []

    def new(self, url: str):
        from selenium.webdriver.chrome.service import Service

        opts = self.webdriver.ChromeOptions()
        opts.binary_location = self.chrome
        for flag in CHROMIUM_FLAGS:
            opts.add_argument(flag)
        opts.add_argument(f"--user-data-dir={tempfile.mkdtemp(prefix='mimic-chromium-')}")
        d = self.webdriver.Chrome(service=Service(self.driver), options=opts)
        d.set_page_load_timeout(60)
        d.get(url)
        self.open.append(d)
        return d

    def close(self, d) -> None:
        self.open.remove(d)
        d.quit()

    def close_all(self) -> None:
        for d in list(self.open):
            self.close(d)


@pytest.fixture
def browsers():
    b = Browsers()
    yield b
    b.close_all()


class Server:
    """`python -m mimic_cli.main ARGS` in a child process; ``url`` once it serves."""

    def __init__(self, args: list[str], home: Path, timeout: float = 180.0) -> None:
        env = {**os.environ, "MIMIC_HOME": str(home), "MUJOCO_GL": "egl"}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
        self.log = Path(tempfile.mkstemp(prefix="mimic-ui-", suffix=".log")[1])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mimic_cli.main", *args],
            cwd=REPO,
            env=env,
            stdout=self.log.open("w"),
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + timeout
        self.url = None
        while time.monotonic() < deadline and self.proc.poll() is None:
            for line in self.log.read_text().splitlines():
                if "http://" in line and ("editor" in line or "viewer" in line):
                    self.url = line[line.index("http://") :].split()[0]
            if self.url:
                return
            time.sleep(0.3)
        raise AssertionError(f"server did not start: {self.output()}")

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        return self.log.read_text()

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def screenshot_dir(tmp_path: Path) -> Path:
    """Where screenshots go: $MIMIC_SCREENSHOT_DIR, else the test's temporary folder."""
    d = Path(os.environ.get("MIMIC_SCREENSHOT_DIR") or tmp_path)
    d.mkdir(parents=True, exist_ok=True)
    return d


def wait_for(cond, timeout: float = 60.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def wait_for_scene(d, label: str, timeout: float = 90.0, settle: float = 3.0) -> None:
    """Wait until the panel shows ``label`` and the 3D canvas exists, then let it draw for
    ``settle`` seconds (what a screenshot of the scene needs; 0 where none is taken)."""
    from selenium.webdriver.common.by import By

    wait_for(
        lambda: (
            d.find_elements(By.XPATH, f"//label[text()='{label}']")
            and d.find_elements(By.TAG_NAME, "canvas")
        ),
        timeout,
        f"the panel ({label}) and the canvas",
    )
    time.sleep(settle)


def canvas_pixels(d, path: Path) -> np.ndarray:
    """Screenshot to ``path``; the (H, W, 3) pixels around the scene's centre (clear of the
    panel on the right and of notifications in the corner)."""
    from PIL import Image

    d.save_screenshot(str(path))
    img = np.asarray(Image.open(path).convert("RGB"))
    h, w = img.shape[:2]
    return img[int(0.25 * h) : int(0.9 * h), int(0.28 * w) : int(0.7 * w)]


def robot_pixels(img: np.ndarray) -> int:
    """Pixels of the robot's dark wheels / feet (the floor and grid are light grey)."""
    return int((img.max(axis=2) < 70).sum())


def drawn_scene(d, path: Path, timeout: float = 60.0) -> np.ndarray:
    """:func:`canvas_pixels` once the robot is drawn (its meshes reach a cold browser later
    than the floor), or the last screenshot after ``timeout`` s, for the caller to assert on."""
    end = time.monotonic() + timeout
    while True:
        img = canvas_pixels(d, path)
        if robot_pixels(img) > 150 or time.monotonic() > end:
            return img
        time.sleep(1.0)


def slider(d, label: str):
    """The thumb of the slider labelled ``label``."""
    from selenium.webdriver.common.by import By

    lab = d.find_element(By.XPATH, f"//label[text()='{label}']")
    root = d.find_element(By.ID, lab.get_attribute("for"))
    return root.find_element(By.CSS_SELECTOR, "[role=slider]")


def nudge(d, label: str, presses: int, key: str = "ARROW_UP") -> None:
    """Move a slider through the page: focus its thumb, press an arrow key ``presses`` times.

    The presses go in one WebDriver command, like a held key: each command waits for the
    page, which the software-rendered scene keeps busy (about 0.5 s a command)."""
    from selenium.webdriver.common.keys import Keys

    thumb = slider(d, label)
    d.execute_script("arguments[0].scrollIntoView({block: 'center'});", thumb)
    thumb.click()
    thumb.send_keys(getattr(Keys, key) * presses)
