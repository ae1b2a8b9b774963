"""`robomem report` on the bundled episodes: its files, its numbers, and the page as a
browser shows it (headless Chromium, offline, with a net log to prove nothing left).

The browser tests need Debian's ``chromium`` (``make test`` installs it when missing);
without one on PATH (or in ``$ROBOMEM_CHROMIUM``) they skip, saying so.

How "no request left the machine" is checked. Chromium runs with
``--host-resolver-rules="MAP * ~NOTFOUND"`` (no host name resolves, so nothing could be
fetched anyway) and ``--log-net-log``. In the net log, every URL request of the page
(scripts, styles, images, fetch/XHR, WebSockets, frames) is a ``URL_REQUEST_START_JOB``
with the page's initiator (``null`` for a ``file://`` page) and network isolation key
(``file://``). Chromium's own background requests (its component updater, a Google
account check) are there too, even for a blank page; they carry the initiator ``not an
origin`` and no ``file://`` key, and are told apart by that. The assertion: no http,
https, ws or wss request of the page, and no socket that connected or sent a byte. The
negative test swaps the report's inline plotly.js for ``<script src="https://cdn.plot.ly/
…">`` and shows that then the check names the CDN's URL and the 3-D view does not render.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import struct
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import lxml.html
import numpy as np
import pytest
from typer.testing import CliRunner

from robomem.cli import app
from robomem.io.store import read_episodes
from robomem.kb import MotionKB
from robomem.learn import task_kind
from robomem.report import build_report, parse_recall_task, png_size, tube_mesh

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"
runner = CliRunner()

NEW_TASK = "0.307 0 0.5903 0.45 -0.15 0.20"


def run(*args: Any) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def said(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


def find_chromium() -> str | None:
    """Debian's chromium (or what $ROBOMEM_CHROMIUM names), or None."""
    named = os.environ.get("ROBOMEM_CHROMIUM")
    for candidate in [named] if named else ["chromium", "chromium-browser"]:
        found = shutil.which(candidate)
        if found:
            return found
    return None


CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason=f"ROBOMEM_CHROMIUM={os.environ['ROBOMEM_CHROMIUM']!r} is no executable"
    if os.environ.get("ROBOMEM_CHROMIUM")
    else "no chromium on PATH: `make test` installs Debian's (apt-get install chromium); "
    "or set ROBOMEM_CHROMIUM to a Chromium binary",
)


# --- the report, built once ---------------------------------------------------------------


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("report")
    episodes, kb, out = base / "episodes", base / "motions.sqlite", base / "report"
    result = run(
        "ingest", *sorted(p for p in SIM.iterdir() if p.is_dir()), "--task", "GRASP", "--frame",
        "panda_hand", "--reference", "panda_link0", "-o", episodes,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    result = run("learn", episodes, "--kb", kb, "--task", "GRASP")
    assert result.exit_code == 0, result.output
    timings = base / "timings.json"
    timings.write_text(json.dumps({"ingest (before)": 1.25, "learn (before)": 0.5}))
    result = run(
        "report", episodes, "--kb", kb, "-o", out, "--recall-task", NEW_TASK,
        "--eps-delta", 0.15, "--timings", timings, "--memories", SIM / "household-open",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert f"report: {out / 'index.html'}" in result.stdout
    with MotionKB(kb, readonly=True) as motions:
        stored = len(motions)
    assert f"finds the same {stored} motions as the KB stores" in said(result.stdout)
    return {"episodes": episodes, "kb": kb, "out": out, "base": base}


@pytest.fixture(scope="module")
def summary(built: dict[str, Path]) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((built["out"] / "report.json").read_text())
    return data


def truth_episodes() -> list[dict[str, Any]]:
    """Every episode of the ingested experiments, from their truth.json (not from robomem)."""
    return [
        e
        for folder in sorted(p for p in SIM.iterdir() if p.is_dir())
        for e in json.loads((folder / "truth.json").read_text())["episodes"]
    ]


def held_out_that_moved() -> int:
    """Failed episodes whose recorded gripper path ends 5 cm or more from where it began."""
    n = 0
    for e in truth_episodes():
        p = np.array(e["record"]["positions"])
        n += e["outcome"] == "failed" and float(np.linalg.norm(p[-1] - p[0])) >= 0.05
    return n


def textbook_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """DTW as docs/dtw.md defines it (squared Euclidean local cost, the square root of
    the accumulated cost, no band), by the recurrence, one cell at a time."""
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
            acc[i, j] = cost + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(np.sqrt(acc[-1, -1]))


def png_header_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path} is no PNG"
    width, height = struct.unpack(">II", head[16:24])
    return int(width), int(height)


# --- files and numbers --------------------------------------------------------------------


def test_the_report_folder_has_the_page_the_pngs_and_the_json(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    out = built["out"]
    page = (out / "index.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    # plotly.js is inline, whole, once; no script or stylesheet is loaded from anywhere.
    tree = lxml.html.fromstring(page)
    scripts = tree.xpath("//script")
    assert [s.get("id") for s in scripts if s.get("id")] == ["plotly-js"]
    assert len(scripts[0].text or "") > 1_000_000 and "plotly.js v" in scripts[0].text[:200]
    assert not [s for s in scripts if s.get("src")]
    assert not tree.xpath("//link[@href] | //img[@src] | //iframe | //object | //embed")
    assert set(summary["figures"]) == {
        "1-trajectories", "1-clustering", "1-recall", "1-outcomes", "sightings", "timings",
    }  # fmt: skip


def test_the_png_files_exist_are_not_trivial_and_have_the_stated_size(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    import matplotlib.image

    n_recall = len(summary["groups"][0]["recall"])
    for name, entry in summary["figures"].items():
        path = built["out"] / entry["file"]
        assert path.name == f"{name}.png" and path.is_file()
        assert path.stat().st_size > 20_000, f"{path.name} is only {path.stat().st_size} bytes"
        kind = name.split("-", 1)[-1]
        expected = png_size(kind, n_recall)
        assert png_header_size(path) == expected == (entry["width"], entry["height"])
        pixels = matplotlib.image.imread(path)
        assert pixels.shape[:2] == (expected[1], expected[0])
        rgb = pixels[..., :3].reshape(-1, 3)
        assert float(rgb.std()) > 0.02, f"{path.name} is blank"
        assert np.unique(np.round(rgb * 255).astype(np.int64) @ [65536, 256, 1]).size > 50
    # 12 × 8 inches at 100 dpi; the recall panels 4 × 4 inches, three to a row.
    assert png_size("trajectories") == (1200, 800) and png_size("clustering") == (1200, 500)
    assert n_recall == min(6, held_out_that_moved()) + 1
    assert png_size("recall", 4) == (1200, 800) and png_size("recall", 7) == (1200, 1200)
    assert png_size("recall", 2) == (800, 400)


def test_every_stored_stereotype_is_in_the_report_with_the_kb_numbers(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    (group,) = summary["groups"]
    assert (group["task"], group["frame"], group["reference"]) == (
        "GRASP", "panda_hand", "panda_link0",
    )  # fmt: skip
    rows = {r["motion_id"]: r for r in group["clusters"]}
    page = lxml.html.fromstring((built["out"] / "index.html").read_text(encoding="utf-8"))
    html_rows = {
        int(tr.get("data-motion-id")): tr
        for tr in page.xpath("//table[@id='clusters-1']//tr")
        if tr.get("data-motion-id")
    }
    with MotionKB(built["kb"], readonly=True) as kb:
        summaries = kb.list()
        assert sorted(rows) == sorted(html_rows) == [s.id for s in summaries]
        for s in summaries:
            st = kb.get(s.id).stereotype
            r = rows[s.id]
            assert r["n_members"] == s.n_members == len(st.member_ids)
            assert r["member_ids"] == list(st.member_ids)
            assert r["resolved"] == r["n_members"]  # every member found among the episodes
            assert r["success_rate"] == s.success_rate == st.success_rate
            assert r["delta"] == pytest.approx(s.delta, abs=1e-12)
            assert r["n_points"] == s.n_points == len(st)
            assert r["method"] == s.method
            assert r["tube_mean"] == float(np.mean(st.tube_radius))
            assert r["tube_max"] == float(np.max(st.tube_radius))
            assert r["std_mean"] == float(np.mean(np.linalg.norm(st.std, axis=1)))
            assert r["duration"] == st.duration
            # The page's table cells carry the same values, to the bit.
            cells = [td.get("data-value") for td in html_rows[s.id].xpath("./td")]
            for value in (s.id, r["n_members"], r["delta"], r["n_points"], r["tube_mean"],
                          r["tube_max"], r["std_mean"], r["success_rate"]):  # fmt: skip
                assert repr(value) in cells, (s.id, value, cells)
        assert sum(r["n_members"] for r in rows.values()) + group["noise"] == group["learned_from"]
    assert group["agrees_with_kb"] is True and group["recomputed_clusters"] == len(rows)
    assert group["unresolved_member_ids"] == []


def test_the_3d_figure_colours_each_kbs_members_and_draws_each_stereotype_in_a_tube(
    built: dict[str, Path],
) -> None:
    episodes = [
        e for e in read_episodes(built["episodes"])
        if task_kind(e) == "GRASP" and e.meta["outcome"] == "succeeded"
    ]  # fmt: skip
    report = build_report(built["episodes"], built["kb"], built["base"] / "again")
    fig = report.figures["1-trajectories"]
    by_name: dict[str, list[Any]] = {}
    for trace in fig.data:
        by_name.setdefault(trace.name, []).append(trace)
    with MotionKB(built["kb"], readonly=True) as kb:
        for k, s in enumerate(kb.list()):
            st = kb.get(s.id).stereotype
            members = [e for e in episodes if e.meta["task_id"] in st.member_ids]
            # Every member is drawn in the cluster's trace, light (0) to dark (1) in time.
            legend = f"motion {s.id}: cluster {k}, {len(st.member_ids)} episodes"
            data_trace = next(t for t in by_name[legend] if len(t.x) > 1)
            assert len(data_trace.x) == sum(len(e) + 1 for e in members)
            colour = np.array(data_trace.line.color, dtype=float)
            assert colour.min() == 0.0 and colour.max() == 1.0
            assert data_trace.line.colorscale[0][1] != data_trace.line.colorscale[-1][1]
            (line,) = by_name[f"motion {s.id}: stereotype"]
            assert np.array_equal(np.array(line.x), st.positions[:, 0])
            (tube,) = by_name[f"motion {s.id}: tube ({st.coverage:.0%} of members)"]
            assert tube.type == "mesh3d" and len(tube.x) == 16 * len(st)
            # The tube's rings lie at tube_radius from the stereotype's points.
            ring = np.column_stack([tube.x, tube.y, tube.z]).reshape(len(st), 16, 3)
            gaps = np.linalg.norm(ring - st.positions[:, np.newaxis], axis=2)
            assert np.allclose(gaps, st.tube_radius[:, np.newaxis])
    assert any(name.startswith("noise: ") for name in by_name)
    failed = sum(e["outcome"] == "failed" for e in truth_episodes())
    assert any(name.startswith(f"not learned from: {failed} episodes") for name in by_name)


def test_recall_examples_show_the_stereotype_before_and_after(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    rows = summary["groups"][0]["recall"]
    held = [r for r in rows if r["label"].startswith("held out: ")]
    given = [r for r in rows if r["label"].startswith("given ")]
    # The failed episodes that moved (at most 6), and the one given.
    assert len(held) == min(6, held_out_that_moved()) and len(given) == 1
    task = parse_recall_task(NEW_TASK)
    assert given[0]["start"] == task.start.tolist() and given[0]["goal"] == task.goal.tolist()
    for r in rows:
        assert r["motion_id"] is not None and r["candidates"] >= 1
        assert r["delta_difference"] <= 0.15 and r["max_shift"] > 0
    for r in held:
        assert r["dtw_before"] > 0 and r["dtw_after"] > 0
    # Each row's numbers against an independent computation: a textbook DTW of the
    # stored stereotype (read from the KB), and of the adapted motion, against the
    # held-out episode (read from the store); the shift as the farthest point moved.
    from robomem.recall import recall

    stored_episodes = read_episodes(built["episodes"])
    with MotionKB(built["kb"], readonly=True) as kb:
        for r in rows:
            stereotype = kb.get(r["motion_id"]).stereotype.positions
            [best, *_] = recall(
                kb, np.array(r["start"]), np.array(r["goal"]), task="GRASP",
                frame="panda_hand", reference="panda_link0", eps_delta=0.15, limit=5,
            )  # fmt: skip
            assert best.candidate.id == r["motion_id"]
            adapted = best.motion.positions
            assert adapted[0].tolist() == r["start"] and adapted[-1].tolist() == r["goal"]
            moved = float(np.max(np.linalg.norm(adapted - stereotype, axis=1)))
            assert r["max_shift"] == pytest.approx(moved, rel=1e-12)
            if r not in held:
                continue
            [actual] = [
                e.positions
                for e in stored_episodes
                if e.positions[0].tolist() == r["start"] and e.positions[-1].tolist() == r["goal"]
            ]
            assert r["dtw_before"] == pytest.approx(textbook_dtw(stereotype, actual), rel=1e-9)
            assert r["dtw_after"] == pytest.approx(textbook_dtw(adapted, actual), rel=1e-9)
    page = (built["out"] / "index.html").read_text(encoding="utf-8")
    assert page.count("stored (dashed) and adapted (solid)") >= len(rows)
    steps: list[str] = []
    report = build_report(
        built["episodes"], built["kb"], built["base"] / "recall",
        recall_tasks=[task], eps_delta=0.15, progress=steps.append,
    )  # fmt: skip
    # Progress is told step by step, each PNG file too (the slowest step, seconds).
    assert steps[0] == "reading episodes" and steps[-1] == "writing"
    pngs = [s for s in steps if s.startswith("PNG files: ")]
    figures = ("1-trajectories", "1-clustering", "1-recall")
    assert pngs == [f"PNG files: {p.name}" for p in report.pngs.values() if p.stem in figures]
    fig = report.figures["1-recall"]
    assert len(fig.layout.updatemenus[0].buttons) == len(rows)
    first = [t for t in fig.data if t.visible is True]
    names = [t.name for t in first]
    assert any(n.endswith("as stored (before)") for n in names)
    assert any(n.endswith("adapted (after)") for n in names)
    before = next(t for t in first if t.name.endswith("(before)"))
    after = next(t for t in first if t.name.endswith("(after)"))
    assert (after.x[0], after.y[0], after.z[0]) == tuple(rows[0]["start"])
    assert (after.x[-1], after.y[-1], after.z[-1]) == tuple(rows[0]["goal"])
    assert (before.x[-1], before.y[-1], before.z[-1]) != tuple(rows[0]["goal"])


def test_the_timings_list_every_stage(summary: dict[str, Any]) -> None:
    stages = {t["stage"]: t for t in summary["timings"]}
    recall = summary["groups"][0]["recall"]
    assert stages["ingest (before)"] == {
        "stage": "ingest (before)", "seconds": 1.25, "measured_by": "before the report",
    }  # fmt: skip
    for stage in ("read episodes", "read the KB", "clustering (recomputed as robomem learn)",
                  "DTW distances (for the figures)", f"recall ({len(recall)} tasks)",
                  "figures (plotly)", "PNG files (matplotlib)",
                  "analysis (outcomes, locations)"):  # fmt: skip
        assert stages[stage]["measured_by"] == "report" and stages[stage]["seconds"] >= 0


def test_with_dbscan_the_report_recomputes_learns_eps_and_notices_other_settings(
    built: dict[str, Path], tmp_path: Path
) -> None:
    from robomem.learn import learn
    from robomem.shapes import suggest_eps

    kb_path = tmp_path / "dbscan.sqlite"
    with MotionKB(kb_path) as kb:
        learned = learn(built["episodes"], kb, clusterer="dbscan", min_cluster_size=2)
    report = build_report(
        built["episodes"], kb_path, tmp_path / "out", clusterer="dbscan", min_cluster_size=2
    )
    (group,) = report.groups
    assert group.agrees is True and group.recomputed_clusters == len(learned.stored)
    assert [r.motion_id for r in group.clusters] == list(learned.stored)
    succeeded = [
        e for e in read_episodes(built["episodes"]) if e.meta["outcome"] == "succeeded"
    ]  # fmt: skip
    assert group.eps == suggest_eps(succeeded, min_samples=2)
    assert "1-clustering" in report.pngs and group.k == 1
    # Told other settings than learn had, it says so, and still colours by the KB.
    other = build_report(built["episodes"], kb_path, tmp_path / "other", held_out=False)
    (group,) = other.groups
    assert group.agrees is False and "colours follow the KB" in group.agreement
    assert [r.resolved for r in group.clusters] == [r.n_members for r in group.clusters]
    assert group.recall == ()


def test_a_tube_mesh_is_closed_around_its_path() -> None:
    t = np.linspace(0, 1, 30)
    path = np.column_stack([np.cos(3 * t), np.sin(3 * t), t])
    vertices, faces = tube_mesh(path, 0.1 + 0.05 * t, sides=8)
    assert vertices.shape == (240, 3) and faces.shape == (2 * 29 * 8, 3)
    assert faces.min() == 0 and faces.max() == 239
    gaps = np.linalg.norm(vertices.reshape(30, 8, 3) - path[:, np.newaxis], axis=2)
    assert np.allclose(gaps, (0.1 + 0.05 * t)[:, np.newaxis])


def test_the_command_says_what_is_wrong(built: dict[str, Path], tmp_path: Path) -> None:
    bad = run("report", built["episodes"], "--kb", built["kb"], "-o", tmp_path,
              "--recall-task", "1 2 3")  # fmt: skip
    assert bad.exit_code == 1 and "six finite numbers" in said(bad.stderr)
    none = run("report", built["episodes"], "--kb", built["kb"], "-o", tmp_path,
               "--task", "PLACE")  # fmt: skip
    assert none.exit_code == 1 and "no stored motion with task 'PLACE'" in said(none.stderr)
    missing = run("report", built["episodes"], "--kb", tmp_path / "none.sqlite", "-o", tmp_path)
    assert missing.exit_code == 1 and "no such motion KB" in said(missing.stderr)


# --- in the browser -----------------------------------------------------------------------

_BROWSER_ONLY = "not an origin"
_WEB = re.compile(r"(?i)^(https?|wss?):")
# Event types that mean a socket reached, or sent to, another machine.
_CONNECTED = (
    "TCP_CONNECT", "SSL_CONNECT", "SOCKET_BYTES_SENT", "UDP_BYTES_SENT",
    "HTTP_TRANSACTION_SEND_REQUEST", "QUIC_SESSION",
)  # fmt: skip


def chromium(page: Path, work: Path, *extra: str) -> tuple[str, dict[str, Any]]:
    """Open ``page`` in headless Chromium, offline; its stdout and its net log."""
    assert CHROMIUM is not None
    work.mkdir(parents=True, exist_ok=True)
    netlog = work / "netlog.json"
    command = [
        CHROMIUM,
        "--headless=new",
        "--no-sandbox",  # as root
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # WebGL in software, for the 3-D view
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--mute-audio",
        "--hide-scrollbars",
        f"--user-data-dir={work / 'profile'}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--log-net-log={netlog}",
        "--window-size=1400,1000",
        "--virtual-time-budget=15000",
        *extra,
        page.resolve().as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout, json.loads(netlog.read_text(encoding="utf-8"))


def _events(netlog: dict[str, Any]) -> Iterator[tuple[str, dict[str, Any]]]:
    names = {v: k for k, v in netlog["constants"]["logEventTypes"].items()}
    for event in netlog["events"]:
        yield names.get(event["type"], "?"), event.get("params") or {}


def page_requests(netlog: dict[str, Any]) -> list[str]:
    """The http, https, ws and wss URLs the page asked for (not Chromium's own)."""
    urls = []
    for kind, params in _events(netlog):
        url = params.get("url")
        if kind != "URL_REQUEST_START_JOB" or not isinstance(url, str) or not _WEB.match(url):
            continue
        own = params.get("initiator") == _BROWSER_ONLY and "file://" not in str(
            params.get("network_isolation_key", "")
        )
        if not own:
            urls.append(url)
    return urls


def connections(netlog: dict[str, Any]) -> list[str]:
    """Events of sockets that reached another machine."""
    return [kind for kind, _ in _events(netlog) if kind in _CONNECTED]


def rendered(dom: str) -> dict[str, Any]:
    """What plotly drew in the page, from the DOM Chromium dumped."""
    tree = lxml.html.fromstring(dom)

    def div(div_id: str) -> Any:
        found = tree.xpath(f"//div[@id='{div_id}']")
        return found[0] if found else None

    scene = div("trajectories-1")
    out: dict[str, Any] = {"plotted": {}, "canvases": 0, "no_webgl": 0, "legend": []}
    for name in ("trajectories-1", "clustering-1", "recall-1", "timings-figure"):
        d = div(name)
        out["plotted"][name] = d is not None and "js-plotly-plot" in (d.get("class") or "")
    if scene is not None:
        out["canvases"] = len(scene.xpath(".//div[contains(@class,'gl-container')]//canvas"))
        out["svgs"] = len(scene.xpath(".//svg[contains(@class,'main-svg')]"))
        out["legend"] = [t.text_content() for t in scene.xpath(".//*[@class='legendtext']")]
    out["no_webgl"] = len(tree.xpath("//*[contains(@class,'no-webgl')]"))
    return out


@needs_chromium
def test_the_page_renders_in_headless_chromium_and_nothing_leaves_the_machine(
    built: dict[str, Path], tmp_path: Path
) -> None:
    dom, netlog = chromium(built["out"] / "index.html", tmp_path, "--dump-dom")
    seen = rendered(dom)
    assert all(seen["plotted"].values()), seen["plotted"]
    assert seen["canvases"] >= 1 and seen["svgs"] >= 1 and seen["no_webgl"] == 0, seen
    with MotionKB(built["kb"], readonly=True) as kb:
        for s in kb.list():
            assert f"motion {s.id}: stereotype" in seen["legend"], seen["legend"]
    assert netlog["events"], "the net log is empty"
    assert page_requests(netlog) == []
    assert connections(netlog) == []


def scene_colours(page: Path, work: Path) -> tuple[float, float, float]:
    """Shares of strongly coloured, blue and orange pixels where the 3-D view is drawn."""
    import matplotlib.image

    shot = work / "shot.png"
    chromium(page, work, f"--screenshot={shot}")
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[:2] == (1000, 1400)
    # The 3-D scene: the first figure, below the heading, left of its legend. Its axes
    # and titles are dark blue-grey, not saturated: only WebGL's drawing is.
    scene = pixels[280:900, 60:1050]
    coloured = (scene.max(axis=2) - scene.min(axis=2)) > 0.3
    blue = (scene[..., 2] > scene[..., 0] + 0.2) & coloured
    orange = (scene[..., 0] > scene[..., 2] + 0.2) & coloured
    return float(coloured.mean()), float(blue.mean()), float(orange.mean())


@needs_chromium
def test_the_3d_view_is_drawn_not_blank(built: dict[str, Path], tmp_path: Path) -> None:
    coloured, blue, orange = scene_colours(built["out"] / "index.html", tmp_path)
    # A blank or failed WebGL canvas has none; the bundled clusters (3 episodes each, the
    # rest grey) colour about 0.9 % of the scene.
    assert coloured > 0.004, f"only {coloured:.2%} coloured pixels in the 3-D view"
    assert blue > 0.001 and orange > 0.001  # both clusters' colours


@needs_chromium
def test_the_network_check_catches_a_page_that_loads_plotly_from_a_cdn(
    built: dict[str, Path], tmp_path: Path
) -> None:
    page = (built["out"] / "index.html").read_text(encoding="utf-8")
    start = page.index('<script id="plotly-js"')
    end = page.index("</script>", start) + len("</script>")
    cdn = "https://cdn.plot.ly/plotly-3.0.1.min.js"
    tampered = tmp_path / "cdn.html"
    tampered.write_text(
        page[:start] + f'<script src="{cdn}" charset="utf-8"></script>' + page[end:],
        encoding="utf-8",
    )
    dom, netlog = chromium(tampered, tmp_path / "run", "--dump-dom")
    assert cdn in page_requests(netlog)
    # The same checks passed on the untouched page (the tests above): it is the CDN
    # reference they catch, not the browser. Nothing connected: no name resolves.
    assert connections(netlog) == []
    # Without its plotly.js the page draws nothing, and the render checks say so.
    assert not rendered(dom)["plotted"]["trajectories-1"]
    assert scene_colours(tampered, tmp_path / "shot")[0] < 0.001


# --- the analysis section -----------------------------------------------------------------


def test_the_analysis_section_groups_the_tasks_by_outcome_as_the_truth_has_them(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    groups = summary["analysis"]["outcomes"]["groups"]
    counts: dict[tuple[str, ...], int] = {}
    for g in groups:
        assert g["kind"] == "GRASP" and g["count"] == len(g["task_ids"])
        key = (g["status"], *g["classes"])
        counts[key] = counts.get(key, 0) + g["count"]
    expected: dict[tuple[str, ...], int] = {}
    for e in truth_episodes():
        if e["outcome"] == "failed":
            key: tuple[str, ...] = ("failed", e["failure"])
        elif e["recovered"]:
            key = ("recovered", *dict.fromkeys(e["recovered"]))
        else:
            key = ("succeeded",)
        expected[key] = expected.get(key, 0) + 1
    assert counts == expected


def test_the_analysis_section_shows_each_motion_clusters_success_and_the_bad_motions(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    (motions,) = summary["analysis"]["motions"]
    truth = {e["task_id"]: e for e in truth_episodes()}
    page = lxml.html.fromstring((built["out"] / "index.html").read_text(encoding="utf-8"))
    rows = page.xpath("//table[@id='motion-outcomes-1']//tr[@data-cluster]")
    everything = [c for c in [*motions["clusters"], motions["did_not_move"]] if c is not None]
    assert len(rows) == len(everything)
    assert sum(c["members"] for c in everything) == len(truth)
    for c in everything:
        # Each cluster's success count is the truth's over its members, and the interval
        # is Wilson's at 95 % (hand formula).
        ok = sum(truth[i]["outcome"] == "succeeded" for i in c["member_ids"])
        n = len(c["member_ids"])
        assert (c["rate"]["successes"], c["rate"]["n"]) == (ok, n)
        z, p = 1.959963984540054, ok / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        assert c["rate"]["low"] == pytest.approx(max(0.0, centre - half), abs=1e-12)
        assert c["rate"]["high"] == pytest.approx(min(1.0, centre + half), abs=1e-12)
    # Every bad motion is made of failed attempts only.
    for f in motions["failure_motions"]:
        assert all(truth[i]["outcome"] == "failed" for i in f["member_ids"])
    assert len(page.xpath("//table[@id='failure-motions-1']//tr")) == (
        len(motions["failure_motions"]) + 1 if motions["failure_motions"] else 0
    )
    fig = summary["figures"]["1-outcomes"]
    assert fig["file"] == "1-outcomes.png"


def test_the_analysis_section_maps_the_sightings_and_ranks_the_areas(
    built: dict[str, Path], summary: dict[str, Any]
) -> None:
    truth = json.loads((SIM / "household-open" / "truth.json").read_text())
    kind_of = {o["id"]: o["kind"] for o in truth["household"]["objects"]}
    seen: dict[str, int] = {}
    for e in truth["episodes"]:
        for s in e["sightings"]:
            seen[kind_of[s["id"]]] = seen.get(kind_of[s["id"]], 0) + 1
    locations = summary["analysis"]["locations"]
    assert locations["note"] is None
    assert {k["kind"].lower(): k["sightings"] for k in locations["kinds"]} == seen
    centres = {a["name"]: np.array(a["centre"][:2]) for a in truth["household"]["areas"]}
    for k in locations["kinds"]:
        best = k["areas"][0]
        assert best["rank"] == 1 and best["clustered"]
        # The best area of each kind lies on one of the household's placement areas.
        nearest = min(float(np.linalg.norm(best["centre"][:2] - c)) for c in centres.values())
        assert nearest < 0.1
        occasions = [a["occasions"] for a in k["areas"] if a["clustered"]]
        assert occasions == sorted(occasions, reverse=True)
    pair = next(p for p in locations["companions"] if {p["a"], p["b"]} >= {"Cup_ItFgCF3i"})
    names = {o["id"]: o["name"] for o in truth["household"]["objects"]}
    assert {names[pair["a"]], names[pair["b"]]} == {"cup0", "box1"} and pair["strength"] > 0.8
    page = lxml.html.fromstring((built["out"] / "index.html").read_text(encoding="utf-8"))
    assert page.xpath("//div[@id='sightings-map']") and page.xpath("//table[@class='areas']")
    assert summary["figures"]["sightings"]["file"] == "sightings.png"


def test_without_poses_the_section_says_so(built: dict[str, Path], tmp_path: Path) -> None:
    shared = ROOT.parent / "shared" / "data" / "knowrob" / "pick-and-place"
    if not shared.is_dir():
        pytest.skip("../shared/data/knowrob is absent")
    report = build_report(built["episodes"], built["kb"], tmp_path, memories=[shared])
    summary = json.loads(report.json.read_text())
    note = summary["analysis"]["locations"]["note"]
    assert "13 perception results, none with a pose" in note
    assert "sightings" not in summary["figures"]
    assert "none with a pose" in report.html.read_text(encoding="utf-8")
