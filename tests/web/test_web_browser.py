"""The live view in a real browser: headless Chromium (Debian's) driven by Playwright, against
`vo2rig web` and a daemon on the simulated rig, both subprocesses on the wall clock.

The page loads, the charts receive the ticks (and lag the daemon by under a second), start
and stop work from the page with the token, and are refused without it. A screenshot of the
live run is left in out/web/live-run.png."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from _web_helpers import (
    OUT,
    Daemon,
    Web,
    chromium_or_skip,
    make_config,
    running_daemon,
    running_web,
)

pytestmark = [pytest.mark.subprocess, pytest.mark.wallclock]


@pytest.fixture(scope="module")
def chromium() -> str:
    return chromium_or_skip()


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, chromium: str
        ) -> Iterator[tuple[Daemon, Web, Path]]:
    tmp = tmp_path_factory.mktemp("web")
    config = make_config(tmp)
    with running_daemon(tmp, config) as d, \
            running_web(tmp, d.socket, d.runs, config, "--read-only-open") as w:
        yield d, w, config


@pytest.fixture(scope="module")
def browser(chromium: str) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium, headless=True,
                              args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


def _page(browser: Any, url: str) -> Any:
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    page.goto(url)
    return page


def _wait_ticks(page: Any, n: int, timeout_s: float = 20.0) -> int:
    page.wait_for_function(f"window.vo2rig && window.vo2rig.ticks >= {n}",
                           timeout=timeout_s * 1000)
    return int(page.evaluate("window.vo2rig.ticks"))


def _wait_daemon(d: Daemon, states: tuple[str, ...], timeout_s: float = 30.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        s = d.status()
        if s["state"] in states or time.monotonic() > deadline:
            return s
        time.sleep(0.1)


def test_page_loads_and_the_charts_receive_ticks(rig: tuple[Daemon, Web, Path],
                                                 browser: Any) -> None:
    d, w, _ = rig
    page = _page(browser, f"{w.url}/?token={w.token}")
    assert page.url == f"{w.url}/"  # the token went into a cookie, out of the address bar
    first = _wait_ticks(page, 4)
    t0 = time.monotonic()
    later = _wait_ticks(page, first + 16)
    rate = (later - first) / (time.monotonic() - t0)
    assert 4.0 < rate < 12.0, f"{rate:.1f} ticks/s in the page, the loop runs at 8"
    # lag: the daemon's newest tick against the page's newest, on the daemon's own clock
    lags = []
    for _ in range(5):
        daemon_t = d.status()["last"]["t_s"]
        page_t = page.evaluate("window.vo2rig.last.t_s")
        lags.append(daemon_t - page_t)
        time.sleep(0.3)
    assert max(lags) < 1.0, f"the page lags the daemon by {max(lags):.2f} s"
    points = page.evaluate("window.vo2rig.charts.deflection.data[0].length")
    assert points >= 16
    temps = page.evaluate("window.vo2rig.charts.temperature.data[1].slice(-5)")
    assert all(isinstance(x, float | int) and 0 < x < 100 for x in temps)
    res = page.evaluate("window.vo2rig.charts.resistance.data[1].slice(-1)[0]")
    assert res is not None and res > 0  # the film resistance comes with the ticks
    assert page.text_content("[data-testid=state]") == "idle"
    assert "token held" in page.text_content("[data-testid=access]")
    assert page.errors == []


def test_start_and_stop_from_the_page_with_the_token(rig: tuple[Daemon, Web, Path],
                                                     browser: Any) -> None:
    d, w, _ = rig
    page = _page(browser, f"{w.url}/?token={w.token}")
    _wait_ticks(page, 2)
    page.wait_for_function("document.querySelectorAll('#experiment option').length > 0")
    page.select_option("[data-testid=experiment]", "step")
    page.fill("input[data-param=initial_s]", "6")
    page.fill("input[data-param=hold_s]", "8")
    page.fill("input[data-param=settle_s]", "2")
    page.click("[data-testid=start]")
    page.wait_for_function("document.querySelector('[data-testid=state]').textContent "
                           "=== 'running'", timeout=20000)
    page.wait_for_function("document.querySelector('[data-testid=message]').textContent"
                           ".startsWith('start: running')", timeout=20000)
    s = d.status()
    assert s["state"] == "running" and s["experiment"] == "step"
    run_id = Path(s["run_dir"]).name
    assert "step with" in page.text_content("[data-testid=run]")
    # the reference reaches the deflection chart, in um, with the run's initial setpoint
    page.wait_for_function("window.vo2rig.charts.deflection.data[1].some(v => v === 10)",
                           timeout=10000)
    page.wait_for_timeout(8000)  # a few seconds of the run for the screenshot
    # the current chart: commanded and measured (the simulated source's), the controller's
    current = page.evaluate("window.vo2rig.charts.current.data")
    assert len(current) == 5 and [sr["label"] for sr in page.evaluate(
        "window.vo2rig.charts.current.series.map(s => ({label: s.label}))")][1:3] == [
        "commanded", "measured"]
    commanded, measured = current[1], current[2]
    assert min(commanded) < -10.0  # mA: it heats
    # each measured value the one commanded the tick before (the sample precedes the write)
    follows = [m == pytest.approx(c, abs=1e-6)
               for m, c in zip(measured[1:], commanded[:-1], strict=True)]
    assert sum(follows) >= 0.9 * len(follows)
    # the chart's time axis is the run's (run_t_s), not the daemon's clock: a new run clears
    # the chart and starts it at 0
    x = page.evaluate("window.vo2rig.charts.deflection.data[0]")
    last = page.evaluate("window.vo2rig.last")
    assert 0.0 <= x[0] < 1.0 and x[-1] == pytest.approx(last["run_t_s"], abs=1.0)  # redraws lag
    assert last["t_s"] - last["run_t_s"] > 1.0  # the daemon ran idle first
    times = page.text_content("[data-testid=times]")
    assert "elapsed" in times and "remaining" in times
    OUT.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(OUT / "live-run.png"), full_page=True)
    page.click("[data-testid=stop]")
    s = _wait_daemon(d, ("idle",))
    assert s["state"] == "idle"
    page.wait_for_selector(f"#runs tr[data-run='{run_id}']", timeout=10000)
    page.wait_for_function(
        f"document.querySelector(\"#runs tr[data-run='{run_id}']\").children[3].textContent "
        "=== 'stopped'", timeout=10000)
    meta = json.loads((d.runs / run_id / "meta.json").read_text())
    assert meta["outcome"] == "stopped"
    page.click(f"#runs tr[data-run='{run_id}']")  # the record's chart and metrics
    page.wait_for_selector("#detail canvas", timeout=10000)
    assert page.errors == []


def test_without_the_token_the_page_watches_and_commands_are_refused(
        rig: tuple[Daemon, Web, Path], browser: Any, tmp_path: Path) -> None:
    d, w, config = rig
    page = _page(browser, f"{w.url}/")  # --read-only-open: watching needs no token
    _wait_ticks(page, 4)
    assert "read-only" in page.text_content("[data-testid=access]")
    page.wait_for_function("document.querySelectorAll('#experiment option').length > 0")
    page.select_option("[data-testid=experiment]", "step")
    for button, expect in (("start", "start refused (401 token_required)"),
                           ("stop", "stop refused (401 token_required)")):
        page.click(f"[data-testid={button}]")
        page.wait_for_function(
            f"document.querySelector('[data-testid=message]').textContent.includes({expect!r})",
            timeout=10000)
    time.sleep(1.0)
    assert d.status()["state"] == "idle"  # nothing started
    # a wrong token is refused too, from the page's own origin
    reply = page.evaluate("""async () => { const r = await fetch('/api/start', {method: 'POST',
        headers: {'Content-Type': 'application/json', 'Authorization': 'token nope'},
        body: JSON.stringify({experiment: 'step'})}); return [r.status, await r.json()]; }""")
    assert reply[0] == 403 and reply[1]["error"]["code"] == "bad_token"
    # without --read-only-open the page itself needs the token
    with running_web(tmp_path, d.socket, d.runs, config) as closed:
        ctx = browser.new_context()
        p2 = ctx.new_page()
        r = p2.goto(f"{closed.url}/")
        assert r.status == 401
        assert json.loads(p2.text_content("body"))["error"]["code"] == "token_required"
        ctx.close()
    assert page.errors == []


def test_temperature_mode_plots_the_reference_in_C_and_abort_ends_the_run(
        rig: tuple[Daemon, Web, Path], browser: Any) -> None:
    d, w, _ = rig
    assert _wait_daemon(d, ("idle",))["state"] == "idle"
    page = _page(browser, f"{w.url}/?token={w.token}")
    _wait_ticks(page, 2)
    page.wait_for_function("document.querySelectorAll('#experiment option').length > 0")
    page.select_option("[data-testid=experiment]", "sweep")
    page.click("[data-testid=start]")
    page.wait_for_function("window.vo2rig.mode === 'temperature'", timeout=20000)
    page.wait_for_timeout(1000)
    ref_c = page.evaluate("window.vo2rig.charts.temperature.data[2].slice(-4)")
    ref_um = page.evaluate("window.vo2rig.charts.deflection.data[1].slice(-4)")
    assert all(isinstance(v, float | int) and 15 <= v <= 90 for v in ref_c), ref_c
    assert ref_um == [None] * 4  # not drawn as a deflection
    run_id = Path(d.status()["run_dir"]).name
    page.click("[data-testid=abort]")
    assert _wait_daemon(d, ("idle",))["state"] == "idle"
    # the daemon finalises a record off the loop thread: its outcome follows the idle state,
    # and the page's run list shows it once it is on disk
    page.wait_for_function(
        f"(document.querySelector(\"#runs tr[data-run='{run_id}']\") || "
        "{children: [0, 0, 0, {textContent: ''}]}).children[3].textContent === 'aborted'",
        timeout=20000)
    meta = json.loads((d.runs / run_id / "meta.json").read_text())
    assert meta["outcome"] == "aborted"
    assert page.errors == []


def test_a_fault_is_shown_with_its_reason_and_reset_clears_it(
        tmp_path: Path, browser: Any) -> None:
    # the film reads as an open circuit 5 s after the daemon starts: the interlock latches
    config = make_config(tmp_path, faults=[{"kind": "open", "at_read": 40, "reads": 3}])
    with running_daemon(tmp_path, config) as d, \
            running_web(tmp_path, d.socket, d.runs, config) as w:
        page = _page(browser, f"{w.url}/?token={w.token}")
        page.wait_for_selector("[data-testid=fault]:not([hidden])", timeout=30000)
        text = page.text_content("[data-testid=fault]")
        assert "film_open_circuit" in text and "open circuit" in text
        assert page.text_content("[data-testid=state]") == "faulted"
        page.click("[data-testid=reset]")
        page.wait_for_selector("[data-testid=fault]", state="hidden", timeout=10000)
        assert d.status()["state"] == "idle"
        assert page.errors == []
