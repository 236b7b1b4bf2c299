"""The 3D scene and its interactive replay (spherectl.simulation.scene, .replay): the geometry against
the kinematics it must obey (rolling without slip, the heading along the motion, the pendulum's
centre of mass on its rod), the frame budget and real-time playback, the self-contained page
(plotly.js from the installed package, never from the network or from this repository), and
``spherectl simulate``'s replay.html in headless Chromium."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import spherectl as sc
from spherectl.cli import main
from spherectl.simulation.replay import figure_json, plotly_js, replay_figure, write_replay
from spherectl.simulation.scenarios import run_scenario
from spherectl.simulation.scene import scene_frames

from .browser_helpers import Browser, chromium, open_page, png_colours, screenshot

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def nutation():
    """The thesis's nutation run (figure 5-7): drive torque from rest, the axis flips after ~4 s."""
    return run_scenario("nutation", sc.preset("thesis")).trajectory


def test_scene_obeys_the_kinematics(nutation):
    p = nutation.params
    scene = scene_frames(nutation, 20.0)
    r, d = p.shell_radius, p.pendulum_offset
    assert np.allclose(scene.centre[:, 2], r, atol=1e-9)  # flat ground: the centre at height r
    assert np.allclose(scene.contact, scene.centre - [0, 0, r], atol=1e-12)
    # the axle: 2.6 r long, through the centre, along the shell's y axis
    axle = scene.axle[:, 1] - scene.axle[:, 0]
    assert np.allclose(np.linalg.norm(axle, axis=1), 2.6 * r, rtol=1e-12)
    assert np.allclose(scene.axle.mean(axis=1), scene.centre, atol=1e-12)
    # the pendulum's centre of mass lies on its rod, d from the centre
    rod = scene.pendulum[:, 1] - scene.pendulum[:, 0]
    com = scene.pendulum_com - scene.centre
    assert np.allclose(np.linalg.norm(com, axis=1), d, rtol=1e-9)
    assert np.allclose(np.cross(rod, com), 0.0, atol=1e-12)
    # the heading arrow points where the centre goes while the axle is near horizontal (first 2 s;
    # a reversed arrow or one along the axle fails): velocity by differences of the spline frames
    v = np.gradient(scene.centre[:, :2], scene.times, axis=0)
    early = (scene.times > 0.3) & (scene.times < 2.0)
    along = np.sum(v[early] * scene.heading[early, :2], axis=1) / np.linalg.norm(v[early], axis=1)
    assert along.min() > 0.99, along.min()
    # rolling without slip: the distance rolled equals r times the shell's rotation about its axle
    # (small lean early on): the marked meridian turns once per 2 pi r of travel
    rs = scene.shell_rotation
    k = np.flatnonzero(early)
    turn = [np.arccos(np.clip((np.trace(rs[i].T @ rs[i + 1]) - 1) / 2, -1, 1)) for i in k[:-1]]
    travelled = np.linalg.norm(np.diff(scene.centre[k], axis=0), axis=1)
    assert np.allclose(travelled, r * np.array(turn), rtol=2e-2)


def test_replay_figure_frame_budget_and_real_time(nutation):
    fig = replay_figure(nutation, title="nutation", max_frames=40, fps=30.0)
    meta = fig["meta"]["spherectl_replay"]
    assert len(fig["frames"]) == meta["frames"] <= 40  # 6 s at 30 fps would be 181 frames
    assert meta["fps"] == pytest.approx(39 / 6.0)
    play_1x = next(b for b in fig["layout"]["updatemenus"][0]["buttons"] if b["label"].endswith(" 1x"))
    assert play_1x["args"][1]["frame"]["duration"] == pytest.approx(1000.0 / meta["fps"])  # 1x is real time
    steps = fig["layout"]["sliders"][0]["steps"]
    assert [s["args"][0][0] for s in steps] == [f["name"] for f in fig["frames"]]
    assert float(steps[-1]["label"]) == pytest.approx(6.0, abs=1 / meta["fps"])
    # the frames carry the coordinates only, one entry per drawn trace
    assert all(set(d) == {"x", "y", "z"} and len(f["data"]) == len(fig["data"]) for f in fig["frames"] for d in f["data"])
    json.loads(figure_json(fig))  # standard JSON (no NaN)
    with pytest.raises(sc.SimulationError, match="max_frames"):
        replay_figure(nutation, max_frames=1)


def test_plotly_js_comes_from_the_installed_package_not_the_repository():
    import plotly

    js = plotly_js()
    assert len(js) > 1_000_000 and "plotly" in js[:2000].lower()
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    assert not [f for f in tracked if "plotly" in f.lower() and f.endswith(".js")]
    assert plotly.__version__


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install chromium; .ci/run does)")
def test_simulate_writes_a_replay_that_plays_offline(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "nutation", "--out", str(out), "--no-animation", "--quiet"]) == 0
    page = out / "replay.html"
    text = page.read_text()
    assert "<script src=" not in text  # plotly.js inline, nothing fetched
    browser = Browser(chromium())
    try:
        session = open_page(browser, page, height=900)
        before = browser.evaluate(session, _STATE)
        browser.evaluate(session, "document.querySelectorAll('.updatemenu-button')[3].dispatchEvent("
                                  "new MouseEvent('click', {bubbles: true})) || true")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and browser.evaluate(session, _STATE)["active"] < 2:
            time.sleep(0.5)
        after = browser.evaluate(session, _STATE)
        rect = browser.evaluate(session, "(() => {const b = document.querySelector('.gl-container canvas')"
                                         ".getBoundingClientRect(); return {x: b.x + window.scrollX, "
                                         "y: b.y + window.scrollY, width: b.width, height: b.height};})()")
        colours = png_colours(screenshot(browser, session, rect))
    finally:
        browser.close()
    assert before["webgl"] and before["active"] == 0 and before["frames"] >= 50
    assert after["active"] >= 2 and after["shell_x0"] != before["shell_x0"]
    assert colours["distinct"] > 50 and colours["non_white_share"] > 0.01, colours
    assert not browser.errors(), browser.errors()
    assert [u for u in browser.requests() if not u.startswith(("file:", "data:", "blob:"))] == []


_STATE = """(() => {const gd = document.querySelector('.plotly-graph-div');
    const c = gd.querySelector('.gl-container canvas'); const gl = c && (c.getContext('webgl2') || c.getContext('webgl'));
    return {webgl: !!gl, frames: gd._transitionData._frames.length, active: gd._fullLayout.sliders[0].active,
            shell_x0: gd.data[1].x[0]};})()"""
