"""Tests of dipcontrol.viz.report: a self-contained, escaped HTML page built from a results folder.

A run folder is written here (simulation, plots, GIF, and the metrics of
:func:`dipcontrol.workflows.run.execute`, checked against :data:`dipcontrol.io.results.SCHEMA`)
and one folder of every other kind by the commands; the pages are parsed with html.parser and,
when Chromium is installed, rendered headless with a network log.
"""

from __future__ import annotations

import base64
import importlib.metadata
import json
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from _browser import NO_CHROMIUM
from _browser import chromium as _chromium
from _browser import chromium_command as _chromium_command
from PIL import Image

from dipcontrol.cli import main
from dipcontrol.formats import dumps
from dipcontrol.io.results import DOCUMENTS, SCHEMA
from dipcontrol.io.scenario import Scenario
from dipcontrol.viz import plots as viz
from dipcontrol.viz.animation import Animator
from dipcontrol.viz.report import build_report
from dipcontrol.workflows.run import execute

EVIL = "<script>alert(1)</script>"
COMMAND = "dipcontrol run scenarios/paper.toml --out runs/paper"


def _write_run(run: Path, plant) -> dict:
    """A run folder written here, with the metrics of :func:`execute` (the code's own schema)
    and hostile text in the name, the message and the scenario file."""
    scenario = Scenario(
        name="paper",
        controller={"type": "lqr", "Q": [10, 1, 100, 50, 1000, 1000], "R": 0.01},
        x0=(0, 0, 0.0873, 0, 0.0873, 0),
        t_final=3.0,
    )
    result = execute(scenario)
    traj = result.trajectory
    run.mkdir()
    (run / "scenario.toml").write_text(
        f'name = "{EVIL}"\nt_final = 3.0\n\n[params]\npreset = "habib-ayankoso"\nM = 0.7\n', encoding="utf-8"
    )
    traj.to_csv(str(run / "trajectory.csv"))
    viz.write_plots(traj, run, formats=("png", "svg"), dpi=40)
    viz.save_figure(viz.plot_control(traj), run / "extra", formats=("png",), dpi=30)
    Animator(traj, plant, fps=5, dpi=30).save_gif(run / "animation.gif")
    metrics = json.loads(dumps(result.metrics))
    assert set(metrics) >= SCHEMA["run"] - {"command"}  # run_scenario adds the command
    metrics.update(
        scenario=EVIL,
        command=COMMAND,
        message='cart "within" 1 cm & <b>bold</b>',
        versions={"dipcontrol": "0.1.0", "numpy": "1.0-run"},
    )
    metrics["signals"]["cart"]["paper"] = {
        "rise_time": 0.0791,
        "settling_time": 1.6029,
        "peak": 0.2249,
        "steady_state_error": 0.0,
    }
    (run / "metrics.json").write_text(json.dumps(metrics), encoding="utf-8")
    return metrics


class _Page(HTMLParser):
    """Start tags with their attributes, text by enclosing tag, style text."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.stack: list[str] = []
        self.text: list[tuple[str, str]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag not in ("img", "meta", "br", "link"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in self.stack:
            while self.stack.pop() != tag:
                pass

    def handle_data(self, data):
        self.text.append((self.stack[-1] if self.stack else "", data))

    def all_text(self) -> str:
        return "".join(d for _, d in self.text)


@pytest.fixture(scope="module")
def run(tmp_path_factory, paper_plant):
    folder = tmp_path_factory.mktemp("runs") / "paper"
    metrics = _write_run(folder, paper_plant)
    path = build_report(folder)
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return folder, path, page, metrics


@pytest.mark.slow
def test_report_is_written_in_the_run_folder(run):
    folder, path, _, _ = run
    assert path == folder / "report.html" and path.stat().st_size > 0


def test_images_are_inline_copies_of_the_run_files(run):
    folder, _, page, _ = run
    srcs = [attrs["src"] for tag, attrs in page.tags if tag == "img"]
    decoded = [base64.b64decode(s.split(",", 1)[1]) for s in srcs]
    assert all(
        s.startswith(("data:image/png;base64,", "data:image/svg+xml;base64,", "data:image/gif;base64,"))
        for s in srcs
    )
    # The animation and the states plot first, then one image per other plot (SVG preferred
    # over PNG) and the extra PNG plot.
    expected = [folder / "animation.gif", folder / "states.svg"]
    expected += [folder / f"{n}.svg" for n in ("velocities", "control")] + [folder / "extra.png"]
    assert decoded == [p.read_bytes() for p in expected]
    assert srcs[0].startswith("data:image/gif;base64,")


def _check_self_contained(path: Path, page: _Page) -> None:
    """No http(s), no script or frame, every src/href a data: URI, inline style, the CSP."""
    raw = path.read_text(encoding="utf-8")
    assert "http://" not in raw and "https://" not in raw
    for tag, attrs in page.tags:
        assert tag not in ("script", "iframe", "object", "embed", "link")
        for name, value in attrs.items():
            if name in ("src", "href"):
                assert value.startswith("data:"), (tag, name, value[:40])
            assert "url(" not in (value or "")
    styles = "".join(d for tag, d in page.text if tag == "style")
    assert styles and "url(" not in styles and "@import" not in styles
    csp = [a["content"] for t, a in page.tags if t == "meta" and a.get("http-equiv")]
    assert csp == ["default-src 'none'; img-src data:; style-src 'unsafe-inline'"]


def test_no_external_resource_and_no_script(run):
    _, path, page, _ = run
    _check_self_contained(path, page)


def test_input_text_is_escaped(run):
    _, path, page, metrics = run
    raw = path.read_text(encoding="utf-8")
    assert EVIL not in raw and "<b>bold</b>" not in raw
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in raw
    titles = [d for tag, d in page.text if tag in ("title", "h1")]
    assert all(EVIL in t for t in titles) and len(titles) == 2
    assert metrics["message"] in page.all_text()  # shown as text, quotes and all
    assert all(tag != "b" for tag, _ in page.tags)


def test_content_sections(run):
    folder, _, page, metrics = run
    text = page.all_text()
    assert [d for tag, d in page.text if tag == "h2"] == ["The run", "Headline metrics", "Details"]
    assert [d for tag, d in page.text if tag == "summary"] == [
        "Other plots",
        "Scenario and parameters",
        "Controller",
        "Linear model (A, B)",
        "Trajectory",
        "Reproduce this run",
        "Versions",
    ]
    assert COMMAND in [d for tag, d in page.text if tag == "code"]
    assert (folder / "scenario.toml").read_text(encoding="utf-8") in text
    cells = [d for tag, d in page.text if tag == "td"]
    for k in metrics["controller"]["K"]:
        assert f"{k:.4g}" in cells
    assert f"{metrics['linear_model']['A'][3][2]:.4g}" in cells  # the unstable coupling term
    cart = metrics["signals"]["cart"]
    assert cart["band_settling_time"] is None and "—" in cells  # not in the band within 3 s
    for key in ("rise_time", "settling_time", "peak", "overshoot"):
        assert f"{cart[key]:.4g}" in cells
    for value in cart["paper"].values():
        assert f"{value:.4g}" in cells
    table = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1)
    assert f"{table[-1, 1]:.4g}" in cells and f"{table.shape[0]} samples" in text
    assert "requirements not met" in text


def test_the_run_comes_first(run):
    """Status, then the animation and the states plot, then the metrics; the rest is folded."""
    _, path, page, _ = run
    raw = path.read_text(encoding="utf-8")
    body = raw[raw.index("<body>") :]
    status = body.index('class="status"')
    animation = body.index('alt="animation of the run"')
    states = body.index('alt="states plot"')
    metrics = body.index("<h2>Headline metrics</h2>")
    first_details = body.index("<details>")
    assert status < animation < states < metrics < first_details
    assert body.index("<table>") > metrics  # no table before the run and its numbers
    assert body.index("Resolved scenario (scenario.toml)") > first_details
    assert all(not attrs or "open" not in attrs for tag, attrs in page.tags if tag == "details")


def test_scenario_arrays_print_on_one_line(tmp_path):
    from dipcontrol.io.scenario import Scenario
    from dipcontrol.workflows.run import run_scenario

    run_scenario(Scenario(t_final=0.5), tmp_path / "r", plots=False, animation=False)
    text = (tmp_path / "r" / "scenario.toml").read_text(encoding="utf-8")
    assert "x0 = [0.0, 0.0, 0.08726646259971647, 0.0, 0.08726646259971647, 0.0]" in text
    assert "Q = [10.0, 1.0, 100.0, 50.0, 1000.0, 1000.0]" in text
    report = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert "x0 = [0.0, 0.0, 0.08726646259971647" in report


def test_requirements_pass_and_fail_badges(run):
    _, _, page, metrics = run
    badges = [d for tag, d in page.text if tag == "span"]
    n_true = sum(v for s in metrics["signals"].values() for v in s["requirements"].values())
    n_false = sum(not v for s in metrics["signals"].values() for v in s["requirements"].values())
    assert badges.count("pass") == n_true and badges.count("fail") == n_false
    assert n_false > 0  # the 3 s run: settling of at least one signal fails


def test_versions_table(run):
    _, _, page, _ = run
    cells = [d for tag, d in page.text if tag == "td"]
    row = cells.index("numpy")
    assert cells[row + 1 : row + 3] == ["1.0-run", importlib.metadata.version("numpy")]
    for name in ("scipy", "sympy", "control", "matplotlib"):
        assert cells[cells.index(name) + 2] == importlib.metadata.version(name)


def test_csv_download_is_the_file(run):
    folder, _, page, _ = run
    (href,) = [a["href"] for t, a in page.tags if t == "a" and a.get("download")]
    assert href.startswith("data:text/csv;base64,")
    assert base64.b64decode(href.split(",", 1)[1]) == (folder / "trajectory.csv").read_bytes()


def test_minimal_and_bad_run_folders(tmp_path):
    (tmp_path / "metrics.json").write_text('{"scenario": "bare"}', encoding="utf-8")
    text = build_report(tmp_path).read_text(encoding="utf-8")
    assert "No plots in the run folder." in text and "No scenario.toml" in text
    (tmp_path / "trajectory.csv").write_text("t,x\n0,0\n", encoding="utf-8")
    with pytest.raises(ValueError, match="expected 't,x,xdot,theta1"):
        build_report(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"has no metrics\.json"):
        build_report(empty)
    with pytest.raises(ValueError, match="does not exist"):
        build_report(tmp_path / "nowhere")


# --- every kind of results folder, written by its command ------------------------------------

#: The command of each kind (small, fast inputs); the folder is named after the kind.
KIND_COMMANDS = {
    "run": ["run", "--t-final", "1", "--fps", "5", "--dpi", "40", "--name", "run-kind"],
    "swingup": ["swingup", "--preset", "uniform-rods", "--T", "1.8", "--N", "40", "--starts", "1"],
    "tune": ["tune", "--population", "4", "--generations", "2"],
    "front": ["tune", "--method", "nsga2", "--population", "4", "--generations", "1"],
    "analysis": ["analyze", "roa", "--controller", "paper-poles", "--grid", "5", "--u-max", "20"],
    "benchmark": ["benchmark", "--task", "balance", "--controller", "paper-q1", "--reduced", "2", "1", "2"],
}


@pytest.fixture(scope="module")
def kinds(tmp_path_factory):
    """kind -> (folder, its document, its parsed report), each written by ``dipcontrol``."""
    base = tmp_path_factory.mktemp("kinds")
    out = {}
    for kind, command in KIND_COMMANDS.items():
        folder = base / f"{kind}-kind"
        assert main([*command, "--out", str(folder)]) == 0, kind
        doc = json.loads((folder / DOCUMENTS[kind]).read_text(encoding="utf-8"))
        page = _Page()
        page.feed((folder / "report.html").read_text(encoding="utf-8"))
        out[kind] = (folder, doc, page)
    return out


@pytest.mark.slow
def test_every_folder_carries_its_kind_schema_and_inputs(kinds):
    from dipcontrol.io.results import INPUTS

    # the hil kind needs an emulator process (tests/hardware/test_hardware_faults.py checks its folders);
    # a leaderboard has no inputs and no report of its own (tests/analysis/test_benchmark.py checks it)
    assert set(kinds) == set(SCHEMA) - {"hil", "leaderboard"}
    for kind, (folder, doc, _) in kinds.items():
        assert doc["kind"] == kind and set(doc) >= SCHEMA[kind], kind
        assert isinstance(doc["status"], str) and doc["status"], kind
        assert (folder / INPUTS[kind]).is_file() and (folder / "report.html").is_file(), kind
        assert not list(folder.parent.glob(".dipcontrol-*"))


@pytest.mark.slow
def test_every_report_is_self_contained_and_titled_with_its_folder(kinds):
    for kind, (folder, doc, page) in kinds.items():
        _check_self_contained(folder / "report.html", page)
        titles = [d for tag, d in page.text if tag in ("title", "h1")]
        assert titles == [f"{folder.name} — dipcontrol report", folder.name], kind
        subtitle = next(d for tag, d in page.text if tag == "p")
        assert subtitle.startswith("dipcontrol ") and "?" not in subtitle, (kind, subtitle)
        assert next(d for tag, d in page.text if tag == "span") == doc["status"], kind
        assert "No signal metrics" not in page.all_text(), kind


@pytest.mark.slow
def test_dipcontrol_report_rebuilds_every_kind_the_same(kinds):
    """The report built in the staging folder is the one ``dipcontrol report`` builds later."""
    for kind, (folder, _, _) in kinds.items():
        first = (folder / "report.html").read_text(encoding="utf-8")
        assert build_report(folder).read_text(encoding="utf-8") == first, kind


@pytest.mark.slow
def test_swingup_report_shows_the_plan_the_catch_and_the_states(kinds):
    folder, doc, page = kinds["swingup"]
    text = page.all_text()
    plan = doc["plan"]
    assert f"{plan['T']:.4g} s" in text and str(tuple(plan["windings"])) in text
    assert f"{plan['solve_seconds']:.4g} s" in text and f"{plan['max_abs_u']:.4g} N" in text
    assert f"{doc['t_caught']:.4g} s" in text and f"{doc['max_abs_x']:.4g} m" in text
    alts = [a.get("alt") for t, a in page.tags if t == "img"]
    assert alts[:2] == ["animation of the run", "states plot"] and (folder / "states.png").is_file()
    assert "plan and tracking plot" in alts
    assert "No signal metrics" not in text and "tracker tvlqr, from down-down" in text


@pytest.mark.slow
def test_tune_front_and_analysis_reports_show_their_results(kinds):
    _, tune, page = kinds["tune"]
    text = page.all_text()
    assert f"{tune['objective']['value']:.4g}" in text and "Q = diag(" in text
    assert "convergence plot" in [a.get("alt") for t, a in page.tags if t == "img"]
    assert "max |u|" in text and "this run" in text  # the tuned controller's metrics table
    _, front, page = kinds["front"]
    text = page.all_text()
    assert f"{front['pick']['point']} ({front['pick']['spec']})" in text
    assert "Pareto front plot" in [a.get("alt") for t, a in page.tags if t == "img"]
    rows = [d for tag, d in page.text if tag == "td"]
    for point in front["front"]:  # the table of points
        assert f"{point['settling_s']:.4g}" in rows and f"{point['peak_force_N']:.4g}" in rows
    _, analysis, page = kinds["analysis"]
    (result,) = analysis["results"]
    assert f"{result['max_equal_tilt_deg']:.4g} deg" in page.all_text()
    assert "roa-paper-poles plot" in [a.get("alt") for t, a in page.tags if t == "img"]


def _page_requests(netlog: Path) -> list[str]:
    """http(s) URLs that a document requested, from a Chromium net log.

    Chromium's own background requests (updates, sign-in) carry the initiator "not an origin";
    a request made by a page carries the page's origin ("null" for a file:// page).
    """
    log = json.loads(netlog.read_text(encoding="utf-8"))
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    return [
        e["params"]["url"]
        for e in log["events"]
        if e["type"] == start
        and e.get("params", {}).get("url", "").startswith(("http://", "https://"))
        and e["params"].get("initiator") != "not an origin"
    ]


def _render(
    page: Path, tmp: Path, size: tuple[int, int] = (1200, 2000), mode: str = "L"
) -> tuple[np.ndarray, list[str]]:
    shot, netlog = tmp / f"{page.stem}-{size[1]}.png", tmp / f"{page.stem}-{size[1]}.netlog.json"
    cmd = _chromium_command(
        page, tmp, f"--log-net-log={netlog}", f"--screenshot={shot}", f"--window-size={size[0]},{size[1]}"
    )
    subprocess.run(cmd, check=True, capture_output=True, timeout=60)
    with Image.open(shot) as im:
        pixels = np.asarray(im.convert(mode), dtype=float)
    return pixels, _page_requests(netlog)


@pytest.mark.browser
def test_browser_renders_without_network(run, tmp_path):
    if _chromium() is None:
        pytest.skip(NO_CHROMIUM)
    _, path, _, _ = run
    # The detector must see a page's requests: a control page with an image and a stylesheet.
    control = tmp_path / "control.html"
    control.write_text(
        '<html><body><h1>x</h1><img src="http://127.0.0.1:9/a.png">'
        '<link rel="stylesheet" href="https://127.0.0.1:9/b.css"></body></html>',
        encoding="utf-8",
    )
    _, control_requests = _render(control, tmp_path)
    assert sorted(control_requests) == ["http://127.0.0.1:9/a.png", "https://127.0.0.1:9/b.css"]
    pixels, requests = _render(path, tmp_path)
    assert pixels.shape == (2000, 1200)
    # Text, tables and badges: a blank (or near-blank) page has std ~ 2 and < 0.1 % ink.
    assert pixels.std() > 10
    assert np.mean(pixels != pixels[0, 0]) > 0.05
    assert requests == []


@pytest.mark.browser
def test_first_screen_shows_the_run(run, tmp_path):
    """A screenshot of the first screen (1200 x 800) shows the animation and the states plot."""
    if _chromium() is None:
        pytest.skip(NO_CHROMIUM)
    _, path, _, _ = run
    pixels, requests = _render(path, tmp_path, size=(1200, 800), mode="RGB")
    assert pixels.shape == (800, 1200, 3) and requests == []
    Image.fromarray(pixels.astype(np.uint8)).save(tmp_path / "first-screen.png")

    def near(colour):
        return np.abs(pixels - colour).sum(axis=-1) < 40

    # the animation's links (tab:blue, tab:orange) and its cart, the plot's curves; both halves
    blue, orange = near((31, 119, 180)), near((255, 127, 14))
    left, right = slice(0, 600), slice(600, 1200)
    assert blue[:, left].sum() > 40 and orange[:, left].sum() > 40  # the animation's two links
    assert blue[:, right].sum() > 300 and orange[:, right].sum() == 0  # the states plot's curves


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("kind", list(KIND_COMMANDS))
def test_first_screen_of_every_kind(kinds, kind, tmp_path):
    """In Chromium: the title is the folder's name, the subtitle has no "?", the status word
    leads, and the first figure is drawn on the first screen (1200 x 800): blanking that one
    image changes the screenshot."""
    if _chromium() is None:
        pytest.skip(NO_CHROMIUM)
    folder, doc, _ = kinds[kind]
    dom = subprocess.run(
        _chromium_command(folder / "report.html", tmp_path, "--dump-dom"),
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout
    page = _Page()
    page.feed(dom)
    assert [d for tag, d in page.text if tag == "h1"] == [folder.name]
    assert "?" not in next(d for tag, d in page.text if tag == "p")
    assert next(d for tag, d in page.text if tag == "span") == doc["status"]
    pixels, requests = _render(folder / "report.html", tmp_path, size=(1200, 800), mode="RGB")
    assert requests == [] and pixels.shape == (800, 1200, 3)
    raw = (folder / "report.html").read_text(encoding="utf-8")
    start = raw.index('<img src="') + len('<img src="')
    blank = tmp_path / "blank.html"
    blank.write_text(raw[:start] + raw[raw.index('"', start) :], encoding="utf-8")
    without, _ = _render(blank, tmp_path, size=(1200, 800), mode="RGB")
    # the figure's axes, curves and text; an image that did not load draws the same as none
    assert np.mean(np.abs(pixels - without).sum(axis=-1) > 40) > 0.005
