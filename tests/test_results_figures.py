"""What users look at: the results format (each series once, read back), the figures, the
tables, the animation, the one-page index (every link resolves; a browser screenshot where
one is installed), the progress bars, and no issue numbers in user-facing text."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import sbtwr
import tools
from matplotlib.figure import Figure
from sbtwr.core import progress
from sbtwr.results import animate, plots
from sbtwr.results import html as index
from sbtwr.results import tables as report

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def payload_run():
    """A short adaptive run with a plant event (the payload step moved to 1.5 s), at the thin
    boundary layer (0.05 rad/s), whose t = 0 torque is a spike far above the transient."""
    sc = sbtwr.load_scenario({"base": "circle_payload", "duration": 3.0,
                              "plant": {"events": [{"t": 1.5, "scale": {"Mb": 1.3}}]}})
    return sbtwr.run_scenario(sc, "fbfn", gains={"phi_s": 0.05, "phi_eta": 0.05})


def test_npz_holds_each_series_once_and_reads_back(tmp_path, payload_run):
    res = payload_run
    res.save(tmp_path / "r", plots=False)
    with np.load(tmp_path / "r" / "timeseries.npz") as z:
        keys = set(z.files)
    assert {"x", "ref", "u", "diag", "theta", "t", "t_u", "theta_t", "meta"} <= keys
    assert not {"data", "columns"} & keys  # no second copy as a table
    back = sbtwr.load_result(tmp_path / "r")
    assert back.scenario is None and back.name == res.name and back.variant == "fbfn"
    for key in ("x", "u", "ref", "diag", "theta"):  # stored float32, read back as float64
        assert np.array_equal(getattr(back, key), getattr(res, key).astype(np.float32)), key
    assert np.array_equal(back.theta_t, res.theta_t) and back.metrics == res.metrics
    assert back.info.events == ((1.5, "Mb x1.3"),) and back.info.plant == res.info.plant
    assert not (tmp_path / "r" / "timeseries.csv").exists()
    res.save(tmp_path / "c", plots=False, csv=True)
    assert (tmp_path / "c" / "timeseries.csv").read_text().splitlines()[0].startswith(
        "t [s],x [m],y [m]")


def test_log_every_keeps_every_mth_sample_and_the_full_runs_metrics(tmp_path, payload_run):
    res = payload_run
    res.save(tmp_path / "d", plots=False, log_every=10)
    back = sbtwr.load_result(tmp_path / "d")
    assert np.array_equal(back.t, res.t[::10]) and back.t[-1] == res.t[-1]
    f32 = np.float32  # the series are stored float32 (the time bases float64)
    assert np.array_equal(back.x, res.x[::10].astype(f32))
    assert np.array_equal(back.u, res.u[::10].astype(f32))
    assert back.info.log_every == 10 and back.metrics == res.metrics
    meta = json.loads((tmp_path / "d" / "metrics.json").read_text())["series"]
    assert meta["log_every"] == 10 and meta["log_period_s"] == pytest.approx(0.01)
    # a folder read back draws and animates like a run
    assert isinstance(plots.plot(back, "summary", fig=plots.file_figure((11, 12))), Figure)
    smc = sbtwr.run_scenario(sbtwr.load_scenario("line", {"duration": 3.0}))
    full = smc.to_npz(tmp_path / "full.npz").stat().st_size
    tenth = smc.every(10).to_npz(tmp_path / "tenth.npz").stat().st_size
    assert tenth < 0.15 * full


def test_load_result_refuses_what_is_not_a_results_folder(tmp_path):
    with pytest.raises(sbtwr.InputError, match=r"holds no timeseries\.npz"):
        sbtwr.load_result(tmp_path)
    np.savez(tmp_path / "timeseries.npz", x=np.zeros(3))
    with pytest.raises(sbtwr.InputError, match=r"is not a timeseries\.npz"):
        sbtwr.load_result(tmp_path)


def test_torque_spike_is_clipped_with_a_note_and_events_are_labelled(payload_run):
    fig = plots.summary(payload_run, fig=plots.file_figure(plots.SIZES["summary"]))
    axes = {a.get_title(): a for a in fig.axes}
    tq = axes["wheel torques (applied, after saturation)"]
    lo, hi = tq.get_ylim()
    assert hi < 0.7 * payload_run.metrics["max_abs_torque_nm"]  # the t = 0 spike is off scale
    u = payload_run.u[payload_run.t[:-1] > 0.06]
    assert lo <= u.min() and u.max() <= hi  # the transient is inside
    texts = [t.get_text() for a in fig.axes for t in a.texts]
    texts += [a.get_title() for a in fig.axes]
    assert any("off scale: $\\tau_r$ = " in t for t in texts)
    assert any("plant change: Mb x1.3" in t for t in texts)
    for a in fig.axes:
        if a.get_visible() and a.get_label() != "<colorbar>" and a.get_title():
            assert a.get_ylabel(), a.get_title()  # every panel has a y label with units
            assert "(11)" not in a.get_title()
    path = axes["path"]
    ref, robot = (next(ln for ln in path.lines if ln.get_label() == name)
                  for name in ("reference", "robot"))
    assert ref.get_linestyle() == "--" and ref.get_zorder() > robot.get_zorder()
    assert any(ln.get_label().startswith("initial offset") for ln in path.lines)


def test_learned_groups_parameters_and_labels_every_axis(payload_run):
    fig = plots.learned(payload_run, fig=plots.file_figure(plots.SIZES["learned"]))
    titles = [a.get_title() for a in fig.axes if a.get_title()]
    assert any("weights $W_p$" in t for t in titles) and any("weights $W_y$" in t for t in titles)
    assert any("centres $c_p$" in t for t in titles)
    for a in fig.axes:
        if a.get_title():
            assert a.get_ylabel()


def test_tables_have_human_headers_units_and_three_significant_digits():
    assert report.sig(0.000150) == "1.50e-04" and report.sig(0.0123) == "0.0123"
    assert report.sig(23.42) == "23.4" and report.sig(1234) == "1230"
    assert report.sig(99.96) == "100" and report.sig(0) == "0"
    text = report.table([{"final_position_error_m": 0.000150, "max_abs_torque_nm": 0.0123}],
                        [report.metric("final_position_error_m"),
                         report.metric("max_abs_torque_nm")])
    assert "final distance to ref [mm]" in text and "max abs torque [N m]" in text
    assert "| 0.150 | 0.0123 |" in text and "_m" not in text.splitlines()[0]


def test_monte_carlo_figure_says_its_boundary_layer_and_has_readable_axes(tmp_path):
    from sbtwr.studies import montecarlo

    s = montecarlo.Settings(n=3, duration=1.0, variants=("smc", "lqr"), boundary_layer=1.0)
    runs = montecarlo.run(s, workers=1)
    montecarlo.write(tmp_path, runs, s)
    assert (tmp_path / "montecarlo_circle_phi1.png").is_file()
    md = (tmp_path / "summary.md").read_text()
    assert "boundary layer 1 rad/s" in md and "lqr has no boundary layer" in md
    fig = montecarlo.plot(runs, "t", plots.file_figure(montecarlo.FIGSIZE))
    fig.canvas.draw() if hasattr(fig.canvas, "draw") else None
    for a in fig.axes:
        assert a.get_xscale() == "linear"  # these errors span less than a decade
        assert len(a.get_xticks()) <= 7


def test_animation_is_a_small_gif_with_a_time_stamp(tmp_path, payload_run):
    path = animate.write(payload_run, tmp_path / "a.gif", fps=5)
    from PIL import Image

    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == len(animate.frame_indices(payload_run, 5))
    # 3 s at 5 fps: well inside 10 MB per 40 s
    assert path.stat().st_size < 10e6 * 3 / 40
    with pytest.raises(sbtwr.InputError, match="format = 'avi'"):
        animate.write(payload_run, tmp_path / "a.avi")


def test_cli_animate_a_results_folder(tmp_path):
    out = tmp_path / "run"
    base = [sys.executable, "-m", "sbtwr"]
    subprocess.run([*base, "simulate", "--scenario", "line", "--duration", "1", "--out",
                    str(out), "--no-plots", "--quiet"], check=False, capture_output=True)
    proc = subprocess.run([*base, "animate", str(out), "--format", "gif", "--fps", "4"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (out / "animation.gif").is_file() and proc.stderr == ""  # no bar without a tty
    assert "animation.gif" in (out / ".sbtwr-results").read_text()
    bad = subprocess.run([*base, "animate", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2 and "holds no timeseries.npz" in bad.stderr


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for k, v in attrs:
            if k in ("href", "src") and v:
                self.links.append(v)


SHORT = {"short_line.toml": 'base = "line"\nname = "short_line"\nduration = 2.0\n',
         "short_payload.toml": 'base = "circle_payload"\nname = "short_payload"\n'
                               'duration = 2.0\n[plant]\n'
                               'events = [{ t = 1.0, scale = { Mb = 1.3 } }]\n',
         "cmp.toml": 'variants = ["smc", "lqr"]\n'
                     'scenarios = ["short_line.toml", "short_payload.toml"]\n',
         "demo.toml": 'description = "a short demo"\n[tracking]\n'
                      'scenarios = ["short_line.toml", "short_payload.toml"]\n'
                      'variants = ["", "fbfn"]\njudged = []\nanimate = [""]\n'
                      'log_every = 10\n[compare]\nstudy = "cmp.toml"\n[adaptive]\n'
                      '[[montecarlo]]\nout = "mc"\nn = 2\nduration = 0.5\n'
                      'scenario = "short_line.toml"\nvariants = ["smc", "lqr"]\n'}


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    """A short demo (2 s scenarios) written by the CLI."""
    d = tmp_path_factory.mktemp("demo")
    for name, text in SHORT.items():
        (d / name).write_text(text)
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "demo", "--study", "demo.toml",
                           "--out", "out"], cwd=d, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return d / "out"


@pytest.mark.xdist_group("demo")  # one worker runs the demo, once
def test_index_links_every_figure_animation_and_table_and_all_resolve(demo_dir):
    page = (demo_dir / "index.html").read_text()
    parser = _Links()
    parser.feed(page)
    assert parser.links
    for link in parser.links:
        assert not re.match(r"^[a-z]+:|^/", link), link  # relative
        if not link.startswith("#"):
            assert (demo_dir / link).is_file(), link
    media = {p.relative_to(demo_dir).as_posix() for p in demo_dir.rglob("*")
             if p.suffix in (".png", ".gif")}
    assert media <= set(parser.links)  # every figure and animation is on the page
    assert "short_line/animation.gif" in media
    for md in demo_dir.rglob("*.md"):
        assert md.relative_to(demo_dir).as_posix() in parser.links
    assert "<table>" in page and "final distance to ref [mm]" in page


@pytest.mark.xdist_group("demo")  # one worker runs the demo, once
def test_demo_output_has_the_comparison_against_the_lqr(demo_dir):
    md = (demo_dir / "compare" / "compare.md").read_text()
    assert "## Against the LQR baseline" in md and "`smc`" in md
    rows = json.loads((demo_dir / "compare" / "compare.json").read_text())
    assert {r["variant"] for r in rows} == {"smc", "lqr"} and len(rows) == 4


@pytest.mark.xdist_group("demo")  # one worker runs the demo, once
def test_index_renders_in_a_headless_browser(demo_dir, tmp_path):
    browser = tools.first("chromium", "chromium-browser", "google-chrome", "chrome")
    shot = tmp_path / "index.png"
    proc = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                           "--hide-scrollbars", "--window-size=1280,2000",
                           f"--screenshot={shot}", (demo_dir / "index.html").as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1280, 2000)
        colours = im.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is not None and len(colours) > 500  # figures drawn, not a blank page


def test_index_markdown_renders_tables_lists_and_code():
    out = index.markdown("# T\n\nsome `x` text\n\n* a\n* b\n\n| h [m] | k |\n|--:|---|\n"
                         "| 1.5 | y |\n")
    assert "<h2>T</h2>" in out and "<code>x</code>" in out and "<li>b</li>" in out
    assert '<td class="num">1.5</td>' in out and "<th>h [m]</th>" in out


def test_progress_is_off_without_a_terminal_and_with_quiet(capsys):
    assert not progress.enabled()  # pytest's stderr is not a terminal
    list(progress.track(range(3), "x"))
    assert capsys.readouterr().err == ""
    progress.quiet(True)
    try:
        assert not progress.enabled()
    finally:
        progress.quiet(False)


def test_no_issue_numbers_in_what_users_see():
    """Help texts, study, scenario and robot files, the CLI's messages and the reports it
    writes, the derivation's reports."""
    from sbtwr import cli

    texts = [cli.build_parser().format_help()]
    texts += [sub.format_help() for a in cli.build_parser()._actions
              if hasattr(a, "choices") and isinstance(a.choices, dict)
              for sub in a.choices.values()]
    for folder in ("runtime/studies/designs", "runtime/scenario/bundled", "runtime/robot/robots"):
        texts += [p.read_text() for p in (ROOT / folder).iterdir() if p.suffix in (".toml",
                                                                                  ".md")]
    texts += [p.read_text() for p in (ROOT / "generated").rglob("*")
              if p.suffix in (".md", ".json", ".h", ".c", ".txt")]
    texts += [p.read_text() for p in (ROOT / "runtime").rglob("*.py")]
    texts += [(ROOT / f).read_text() for f in ("README.md", "runtime/README.md",
                                                "derive/README.md", "templates/README.md")]
    for text in texts:
        assert not re.search(r"issues? #\d+|\(#\d+\)", text), re.findall(
            r".{40}issues? #\d+.{10}", text)


def test_the_comparison_covers_every_bundled_scenario():
    from sbtwr.studies import study

    st = study.load("compare", study.compare_spec())
    assert set(st["scenarios"]) == set(sbtwr.bundled_scenarios())
    assert [v.label for v in st["variants"]] == ["smc", "fbfn", "lqr"]


def test_an_off_scale_note_names_only_what_the_final_limits_cut_off():
    """clip_spike's note is written at the axes' final limits: headroom for an event label
    (a raised upper limit) that brings an excursion back onto the axis drops it from the
    note; a figure whose excursions are all shown again has no note."""
    from sbtwr.results import style

    t = np.linspace(0.0, 10.0, 2001)
    y = np.sin(t)
    y[:5] = 40.0  # the start-up spike, far off scale
    y[20:25] = 1.8  # a smaller one, also in the first 2 % (the clip's settling time)
    fig = style.file_figure((6, 3))
    a = fig.add_subplot()
    a.plot(t, y, label="tau_r")
    assert plots.clip_spike(a, t, [y], ["tau_r"], "N m")
    lo, hi = a.get_ylim()
    assert hi < 1.8
    both = a._sbtwr_note()
    assert "= 40 N m at t = 0 s" in both and "= 1.8 N m at t = 0.1 s" in both, both
    a.set_ylim(lo, 2.0)  # as an event label's headroom raises it
    only = a._sbtwr_note()
    assert "= 40 N m" in only and "1.8" not in only, only
    a.set_ylim(lo, 50.0)
    assert a._sbtwr_note() == ""
    style.finish_figure(fig)
    assert not [x for x in a.texts if x.get_text().startswith("off scale")]
    assert not a.get_title().startswith("off scale")
