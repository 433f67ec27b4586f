"""The browser tools in a real browser: `mimic keyframe` and `mimic view` in headless Chromium.

Skipped, with the reason, where Chromium or its driver is missing (CI installs both).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from selenium.webdriver.common.by import By

from reference_gen.keyframes import KeyframeSession
from tests.ui.conftest import (
    Server,
    canvas_pixels,
    drawn_scene,
    free_port,
    nudge,
    robot_pixels,
    screenshot_dir,
    slider,
    wait_for,
    wait_for_scene,
)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def _foot_z(autosave, leg=0):
    if not autosave.is_file():  # nothing edited yet: the new motion's standing keyframe
        return float(KeyframeSession("go2w").keyframes[0].feet[leg][2])
    data = json.loads(autosave.read_text())
    return data["keyframes"][0]["feet"][leg][2]


@pytest.fixture
def editor(tmp_path, isolated_mimic_home):
    autosave = tmp_path / "session.json"
    server = Server(
        ["keyframe", "--robot", "go2w", "--port", str(free_port()), "--autosave", str(autosave)],
        isolated_mimic_home,
    )
    assert not autosave.exists()  # opening the editor writes nothing before the first edit
    yield server, autosave
    server.stop()


def test_keyframe_editor_draws_the_robot_and_a_slider_moves_the_foot(editor, browsers, tmp_path):
    server, autosave = editor
    d = browsers.new(server.url)
    wait_for_scene(d, "FL Z")
    shots = screenshot_dir(tmp_path)
    img = drawn_scene(d, shots / "keyframe_editor.png")
    assert img.std() > 10, "the canvas is blank"
    assert robot_pixels(img) > 150, "no robot geoms in the scene"

    before = _foot_z(autosave)
    nudge(d, "FL Z", 6)  # 6 steps of 5 mm up
    wait_for(lambda: _foot_z(autosave) > before + 0.01, 30, "the session's FL target to rise")
    after = canvas_pixels(d, shots / "keyframe_editor_after_slider.png")
    assert np.abs(after.astype(int) - img.astype(int)).sum() > 0  # the leg moved on screen

    # pushing the foot beyond what the leg can do (past the calf's range, then out of reach):
    # the error stays in the panel (the slider set back fires its callback with no client,
    # which must not clear it)
    nudge(d, "FL X", 120)
    wait_for(lambda: "cannot do that" in d.page_source, 30, "the refused edit's message")
    time.sleep(1.5)
    assert "cannot do that" in d.page_source and "FL" in d.page_source
    assert server.alive


def test_editor_survives_disconnects_two_browsers_and_a_bad_file(editor, browsers, tmp_path):
    server, autosave = editor
    a = browsers.new(server.url)
    b = browsers.new(server.url)
    wait_for_scene(a, "FR Z", settle=0)  # no screenshot of the scene: no time to let it draw
    wait_for_scene(b, "FR Z", settle=0)

    # an edit in one browser shows in the other (one session, shared state)
    start = _foot_z(autosave, 1)
    nudge(a, "FR Z", 4)
    wait_for(lambda: _foot_z(autosave, 1) > start + 0.01, 30, "the FR target to rise")
    # compared with the session's target as it is at each poll: key presses still in flight
    # when the rise was first seen move it further
    wait_for(
        lambda: (
            abs(float(slider(b, "FR Z").get_attribute("aria-valuenow")) - _foot_z(autosave, 1))
            < 2e-3
        ),
        30,
        "the second browser's slider to follow",
    )

    # a client that disconnects in the middle of a drag does not take the server down
    nudge(b, "FR Z", 2, "ARROW_DOWN")
    browsers.close(b)
    time.sleep(1.0)
    assert server.alive, server.output()
    c = browsers.new(server.url)
    wait_for_scene(c, "FR Z", settle=0)
    z = _foot_z(autosave, 1)
    nudge(c, "FR Z", 4, "ARROW_DOWN")
    wait_for(lambda: _foot_z(autosave, 1) < z - 0.01, 30, "an edit after the disconnect")

    # a bad file to load: a clear message in the panel, the server alive
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"this is not a reference")
    field = c.find_element(
        By.XPATH, "//label[text()='Load (skill or file)']/ancestor::div[.//input][1]//input"
    )
    c.execute_script("arguments[0].scrollIntoView({block: 'center'});", field)
    field.clear()
    field.send_keys(str(bad))
    time.sleep(0.5)
    button = c.find_element(By.XPATH, "//button[.//*[text()='Load'] or text()='Load']")
    c.execute_script("arguments[0].scrollIntoView({block: 'center'});", button)
    button.click()
    wait_for(
        lambda: "broken.npz" in c.page_source and "error" in c.page_source,
        30,
        "the error message in the panel",
    )
    time.sleep(1.0)  # let the panel draw the message under the Load button
    c.save_screenshot(str(screenshot_dir(tmp_path) / "keyframe_editor_bad_file.png"))
    assert server.alive, server.output()


def test_view_plays_a_reference(browsers, tmp_path, isolated_mimic_home):
    server = Server(["view", "FrontFlip", "--port", str(free_port())], isolated_mimic_home)
    try:
        d = browsers.new(server.url)
        wait_for_scene(d, "Phase")
        shots = screenshot_dir(tmp_path)
        img = drawn_scene(d, shots / "view_reference.png")
        assert img.std() > 10, "the canvas is blank"
        assert robot_pixels(img) > 150, "no robot geoms in the scene"
        nudge(d, "Phase", 1, "END")  # the end of the flip: landed
        wait_for(lambda: "phase 0.000" not in d.page_source, 30, "the phase readout to move")
        time.sleep(1.0)
        later = canvas_pixels(d, shots / "view_reference_mid_flip.png")
        assert np.abs(later.astype(int) - img.astype(int)).mean() > 0.5, "the robot did not move"
        assert server.alive
    finally:
        server.stop()


def test_saving_a_jumping_motion_is_refused_in_the_panel(browsers, tmp_path, isolated_mimic_home):
    session = KeyframeSession("go2w")
    session.add_keyframe(0.5)
    session.set_base_pose(session.add_keyframe(0.505), pos=(0.3, 0.0, 0.3))  # a teleport
    path = session.save_session(tmp_path / "jumpy.json")
    server = Server(["keyframe", str(path), "--port", str(free_port())], isolated_mimic_home)
    try:
        d = browsers.new(server.url)  # the refused motion opens
        wait_for_scene(d, "FL Z")
        assert "saving or exporting is refused" in server.output()
        button = d.find_element(
            By.XPATH, "//button[.//*[text()='Save to registry'] or text()='Save to registry']"
        )
        d.execute_script("arguments[0].scrollIntoView({block: 'center'});", button)
        button.click()
        wait_for(lambda: "not saved" in d.page_source, 30, "the refusal in the panel")
        assert "keyframes 1 (phase 0.500) and 2 (phase 0.505)" in d.page_source
        assert not list(isolated_mimic_home.rglob("*.npz"))
        assert server.alive, server.output()
    finally:
        server.stop()
