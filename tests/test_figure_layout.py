"""Every kind of figure, rendered: no text leaves the canvas, and no legend, inset, boxed note or
other text (an event's label) covers a plotted point of the axes it sits in
(``sbtwr.results.style``); the formats and resolution the CLI asks for; the results page in a
headless browser with no clipped image."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sbtwr
import tools
from matplotlib.text import Text
from sbtwr.results import animate, plots, style


@pytest.fixture(scope="module")
def runs():
    """An adaptive run with a plant event and a torque spike; a measured run; a straight
    line (the path's aspect)."""
    adaptive = sbtwr.run_scenario(sbtwr.load_scenario({
        "base": "figure8", "duration": 4.0,
        "plant": {"events": [{"t": 2.0, "scale": {"Mb": 1.3}}]}}), "fbfn")
    measured = sbtwr.run_scenario(sbtwr.load_scenario("circle_sensors", {"duration": 3.0}))
    line = sbtwr.run_scenario(sbtwr.load_scenario("line", {"duration": 6.0}))
    return {"adaptive": adaptive, "measured": measured, "line": line}


def _drawn(fig):
    fig.draw_without_rendering()  # laid out as savefig lays it out
    return fig._get_renderer()


def check_layout(fig) -> list[str]:
    """What is wrong with a drawn figure: text outside the canvas, boxes over data."""
    renderer = _drawn(fig)
    canvas = fig.bbox
    problems = []
    # what is drawn: each axes with its labels, ticks, title, legend and insets; the
    # figure's own texts (its title)
    boxes = [(a.get_title() or a.get_label(), a.get_tightbbox(renderer)) for a in fig.axes
             if a.get_visible()]
    boxes += [(t.get_text()[:40], t.get_window_extent(renderer)) for t in
              [*fig.texts, fig._suptitle] if t is not None and t.get_text().strip()]
    boxes += [("figure legend", leg.get_window_extent(renderer)) for leg in fig.legends]
    for what, box in boxes:
        if box is None:
            continue
        if box.x0 < canvas.x0 - 1 or box.x1 > canvas.x1 + 1 or box.y0 < canvas.y0 - 1 or (
                box.y1 > canvas.y1 + 1):
            problems.append(f"{what!r} leaves the canvas: {box.bounds}")
    for a in fig.axes:
        if not a.get_visible():
            continue
        colorbar = getattr(a, "_colorbar", None) is not None  # thin on purpose
        if not colorbar and a.bbox.width < 0.15 * canvas.width / max(1, len(fig.axes)):
            problems.append(f"axes {a.get_title()[:30]!r} squeezed to {a.bbox.width:.0f} px")
        pts = style.vertices(a)
        covers = []
        if a.get_legend() is not None:
            covers.append(("legend", a.get_legend().get_window_extent(renderer)))
        for t in a.texts:  # boxed notes and unboxed text (event labels, markers' words)
            if t.get_visible() and t.get_text().strip():
                what = "note" if t.get_bbox_patch() is not None else "text"
                covers.append((f"{what} {t.get_text()[:30]!r}", t.get_window_extent(renderer)))
        for child in a.child_axes:  # insets
            covers.append(("inset", child.get_tightbbox(renderer)))
        for what, box in covers:
            n = style.covered(box, pts, margin=0.0)
            if n:
                problems.append(f"{what} of {a.get_title()[:30]!r} covers {n} plotted points")
    return problems


@pytest.mark.parametrize(("kind", "run"), [("summary", "adaptive"), ("xy", "adaptive"),
                                           ("learned", "adaptive"), ("summary", "measured"),
                                           ("estimation", "measured"), ("xy", "line"),
                                           ("summary", "line")])
def test_each_figure_kind_keeps_text_inside_and_covers_no_data(runs, kind, run):
    fig = plots.plot(runs[run], kind, fig=plots.file_figure(plots.SIZES[kind]))
    assert check_layout(fig) == []


@pytest.fixture(scope="module")
def study_runs(tmp_path_factory):
    """Short runs for the studies' figures: scenario files (a base, 2-3 s) with a plant
    event, a fall (the 'fell' marker) and targets."""
    d = tmp_path_factory.mktemp("studies")
    (d / "short_line.toml").write_text('base = "line"\nname = "short_line"\nduration = 2.0\n'
                                       '[targets]\nfinal_position_error_m = 0.02\n')
    (d / "short_payload.toml").write_text(
        'base = "circle_payload"\nname = "short_payload"\nduration = 3.0\n'
        "[[plant.events]]\nt = 1.0\nscale = { Mb = 1.3 }\n")
    (d / "short_sensors.toml").write_text('base = "circle_sensors"\nname = "short_sensors"\n'
                                          "duration = 2.0\n")
    return {name: str(d / f"{name}.toml") for name in
            ("short_line", "short_payload", "short_sensors")}


def _captured(monkeypatch, module):
    """The figures ``module`` saves (its ``save`` kept from writing)."""
    figs = []
    monkeypatch.setattr(module, "save", lambda fig, path: figs.append(fig) or [path])
    return figs


def test_compare_figure(study_runs):
    from sbtwr.studies import study

    rows = study.compare(list(study_runs.values()), ["smc", "fbfn", "lqr"])
    fig = study.compare_plot(rows, "3 scenarios, each with smc, fbfn, lqr",
                             plots.file_figure(study.COMPARE_FIGSIZE))
    assert check_layout(fig) == []


def test_adaptive_study_error_figure(study_runs):
    from sbtwr.scenario import scenarios
    from sbtwr.studies import study

    sc = scenarios.load(study_runs["short_payload"])
    fig = study.error_plot(sc, ["smc", "fbfn", "lqr"], {}, f"{sc.name}: {sc.description}",
                           plots.file_figure(study.ERROR_FIGSIZE))
    assert check_layout(fig) == []


def test_monte_carlo_figure(study_runs):
    from sbtwr.studies import montecarlo

    s = montecarlo.Settings(n=4, scenario=study_runs["short_line"], duration=2.0,
                            variants=("smc", "fbfn", "fbfn:nominal_weight=1", "lqr"))  # demo's
    results = montecarlo.run(s, workers=1)
    fig = montecarlo.plot(results, f"{s.n} plants within ±{s.spread:.0%}: {s.scenario}",
                          plots.file_figure(montecarlo.FIGSIZE), s.success_error)
    assert check_layout(fig) == []


def test_estimation_study_figure(tmp_path, monkeypatch):
    from sbtwr.studies import estimation

    figs = _captured(monkeypatch, estimation)
    estimation.convergence(tmp_path)
    assert len(figs) == 1 and check_layout(figs[0]) == []
    a = figs[0].axes
    assert a[0].get_ylabel() == r"$|\hat\alpha - \alpha|$ [rad]"
    assert "$b_x$ (ekf)" in a[1].get_legend_handles_labels()[1]


def test_identify_figure(tmp_path, monkeypatch):
    from sbtwr.identify import figures
    from sbtwr.identify.model import CHANNELS

    rng = np.random.default_rng(0)
    n, n_f = 400, 200
    t = np.arange(n) * 0.01
    meas = np.sin(t[:, None] * (1 + np.arange(len(CHANNELS)))) + 0.05 * rng.standard_normal(
        (n, len(CHANNELS)))
    meas[:, 0] = rng.uniform(-1, 1, n)  # points everywhere: no room for a legend inside
    meas[:, -2:] = np.nan  # no currents logged: no panel
    model = meas + 0.03
    figs = _captured(monkeypatch, figures)
    figures.held_out_figure(tmp_path / "held_out.png", {
        "measured": meas, "fitted": model[:n_f], "predicted": model[n_f:],
        "t_rows": [1000, 1000 + n]}, 0.01)
    assert len(figs) == 1 and check_layout(figs[0]) == []
    labels = [a.get_ylabel() for a in figs[0].axes]
    assert "$a_x$\n[m s$^{-2}$]" in labels and "$\\omega_z$\n[rad/s]" in labels, labels
    assert all(lab.startswith("$") for lab in labels), labels  # no plain channel name left


def test_an_event_label_crosses_no_curve(runs):
    """The payload step's label is beside its line where no curve passes (the axes get
    headroom above the data when no such place is left), in every panel that labels it."""
    res = runs["adaptive"]
    fig = plots.summary(res, fig=plots.file_figure(plots.SIZES["summary"]))
    renderer = _drawn(fig)
    labelled = [a for a in fig.axes if getattr(a, "_sbtwr_events", ())]
    assert len(labelled) >= 4
    for a in labelled:
        (ann,) = a._sbtwr_events
        assert ann.get_text() == "plant change: Mb x1.3" and ann.get_rotation() == 0
        box = ann.get_window_extent(renderer)
        assert style.covered(box, style.vertices(a), margin=0.0) == 0, a.get_title()
        assert a.bbox.x0 <= box.x0 and box.x1 <= a.bbox.x1 and a.bbox.y0 <= box.y0 <= box.y1 <= (
            a.bbox.y1)


def test_the_overlap_check_finds_a_legend_over_the_data():
    fig = plots.file_figure((4, 3))
    a = fig.subplots()
    x = np.linspace(0, 1, 200)
    a.plot(x, x, label="a long label that sits on the line")
    a.legend(loc="center")
    a.set_title("a title far too long to fit into a figure four inches wide, at all")
    problems = check_layout(fig)
    assert any("legend" in p for p in problems) and any("leaves the canvas" in p
                                                        for p in problems)


def test_a_clipped_dip_is_named_beside_the_peak(runs):
    res = runs["adaptive"]
    fig = plots.summary(res, fig=plots.file_figure(plots.SIZES["summary"]))
    a = next(a for a in fig.axes if a.get_title().startswith("wheel torques"))
    lo, hi = a.get_ylim()
    texts = " ".join([a.get_title(), *(t.get_text() for t in a.texts)])
    assert "off scale:" in texts
    for k in range(res.u.shape[1]):  # every value off the axis, high or low, is named
        u = res.u[:, k]
        for v in (u.max(), u.min()):
            if v > hi or v < lo:
                assert f"= {v:.3g} N m" in texts, (v, texts)


def test_the_line_is_not_drawn_in_a_square_of_empty_space(runs):
    fig = plots.xy(runs["line"], fig=plots.file_figure(plots.SIZES["xy"]))
    a = fig.axes[0]
    (x0, x1), (y0, y1) = a.get_xlim(), a.get_ylim()
    ys = runs["line"].x[:, 1]
    assert (y1 - y0) < 0.5 * (x1 - x0) and y0 <= ys.min() and ys.max() <= y1
    assert fig.get_figheight() < fig.get_figwidth()


def test_symbols_are_mathtext_and_units_have_no_placeholder(runs):
    fig = plots.summary(runs["adaptive"], fig=plots.file_figure(plots.SIZES["summary"]))
    fig2 = plots.learned(runs["adaptive"], fig=plots.file_figure(plots.SIZES["learned"]))
    labels = [a.get_ylabel() for f in (fig, fig2) for a in f.axes]
    assert r"$e_3$ [mrad]" in labels or r"$e_3$ [rad]" in labels
    assert not any("[1]" in lab for lab in labels)
    for f in (fig, fig2):
        _drawn(f)
        for a in f.axes:
            for axis in (a.xaxis, a.yaxis):
                assert axis.get_offset_text().get_text() == "", a.get_title()


def test_figure_formats_and_dpi_from_the_cli(tmp_path):
    from PIL import Image
    from sbtwr import cli

    code = cli.main(["simulate", "--scenario", "line", "--duration", "1", "--out",
                     str(tmp_path / "r"), "--figure-format", "png,svg,pdf", "--dpi", "120",
                     "--quiet"])
    assert code in (0, 1)
    for kind in ("summary", "xy"):
        for fmt in ("png", "svg", "pdf"):
            assert (tmp_path / "r" / f"{kind}.{fmt}").stat().st_size > 1000
    with Image.open(tmp_path / "r" / "xy.png") as im:
        assert im.size[0] == round(plots.SIZES["xy"][0] * 120)
    listed = json.loads((tmp_path / "r" / ".sbtwr-results").read_text())["files"]
    assert "summary.pdf" in listed and "xy.svg" in listed
    assert style.formats() == ("png",) and style.dpi() == style.DPI  # reset after the run
    with pytest.raises(sbtwr.InputError, match=r"--figure-format = 'png,tiff': formats:"):
        style.parse_formats("png,tiff")


def _frame_png(res, path, t: float) -> Path:
    """One animation frame at time t [s] as a PNG, drawn as ``animate.render`` draws it (the
    moving artists drawn with the rest; test-only, so not in the package)."""
    fig = animate._figure(animate.DPI)
    scene = animate._Scene(res, fig)
    scene.update(int(np.clip(np.searchsorted(res.t, t), 0, res.t.size - 1)))
    for artist in scene.moving:
        artist.set_animated(False)
    fig.savefig(path, dpi=animate.DPI)
    return Path(path)


def test_animation_frame_is_large_enough_and_in_radians(runs, tmp_path):
    png = _frame_png(runs["adaptive"], tmp_path / "f.png", t=1.0)
    from PIL import Image

    with Image.open(png) as im:
        assert im.size[0] >= 1000 and im.size[1] >= 400
    fig = animate._figure(animate.DPI)
    scene = animate._Scene(runs["adaptive"], fig)
    scene.update(10)
    texts = [t.get_text() for t in fig.findobj(Text)]
    assert any("rad" in t and "tilt" in t for t in texts) and not any("deg" in t for t in texts)
    assert check_layout(fig) == []


@pytest.mark.tools("chromium")
def test_results_page_shows_every_image_unclipped(tmp_path, runs):
    """The page of a results folder in headless chromium: every image loaded, none wider than
    its place nor cut off at the right edge (the page's script writes what it measured)."""
    from sbtwr.results import export, html

    out = tmp_path / "res"
    with export.results_dir(out, command="demo") as tmp:
        for name, res in runs.items():
            res.save(tmp / name)
        html.write(tmp, "figures")
    page = (out / "index.html").read_text().replace('loading="lazy"', "")
    probe = """<script>window.addEventListener('load', () => {
      const w = document.documentElement.clientWidth, bad = [];
      for (const im of document.images) {
        const r = im.getBoundingClientRect();
        const squashed = Math.abs(r.width / r.height - im.naturalWidth / im.naturalHeight);
        if (!im.complete || im.naturalWidth === 0) bad.push('not loaded: ' + im.src);
        else if (r.left < -1 || r.right > w + 1 || r.width < 50 || squashed > 0.02)
          bad.push('clipped: ' + im.src + ' ' + r.left + '..' + r.right + ' of ' + w);
      }
      document.body.setAttribute('data-checked', document.images.length + ';' + bad.join('|'));
    });</script>"""
    (out / "probe.html").write_text(page.replace("</body>", probe + "</body>"))
    browser = tools.first("chromium", "chromium-browser", "google-chrome", "chrome")
    common = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
              "--window-size=1100,1600", "--virtual-time-budget=10000"]
    from PIL import Image

    for width in (1100, 640):  # a wide window and a narrow one: the images scale down
        shot = tmp_path / f"page{width}.png"
        # the wide window's launch also dumps the probe's findings (the probe only writes an
        # attribute: the page looks the same); the narrow one shows the page as users get it
        page = out / ("probe.html" if width == 1100 else "index.html")
        proc = subprocess.run([*common, f"--window-size={width},1600", f"--screenshot={shot}",
                               *(["--dump-dom"] if width == 1100 else []), page.as_uri()],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0 and shot.is_file(), proc.stderr
        if width == 1100:
            found = proc.stdout.split('data-checked="', 1)[1].split('"', 1)[0]
            count, _, bad = found.partition(";")
            assert int(count) >= 6 and bad == "", found
        with Image.open(shot) as im:
            pixels = np.asarray(im.convert("L"), dtype=int)
        assert pixels.shape[1] == width
        # the page's right margin is blank: no image (nor its frame) cut by the window's edge
        edge = pixels[:, -4:]
        assert (edge >= 250).all(), f"{width} px: drawn pixels at the right edge, rows " \
            f"{np.flatnonzero((edge < 250).any(axis=1))[:5]}"
        assert (pixels < 200).any(axis=0).sum() > width / 2  # the page did draw its figures
