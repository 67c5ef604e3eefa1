"""Every kind of figure, rendered: no text leaves the canvas, and no legend, inset or boxed note
covers a plotted point of the axes it sits in (``sbtwr.results.style``); the formats and
resolution the CLI asks for; the results page in a headless browser with no clipped image."""

from __future__ import annotations

import json
import subprocess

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
    for what, box in boxes:
        if box is None:
            continue
        if box.x0 < canvas.x0 - 1 or box.x1 > canvas.x1 + 1 or box.y0 < canvas.y0 - 1 or (
                box.y1 > canvas.y1 + 1):
            problems.append(f"{what!r} leaves the canvas: {box.bounds}")
    for a in fig.axes:
        if not a.get_visible():
            continue
        pts = style.vertices(a)
        covers = []
        if a.get_legend() is not None:
            covers.append(("legend", a.get_legend().get_window_extent(renderer)))
        for t in a.texts:
            if t.get_bbox_patch() is not None:
                covers.append((f"note {t.get_text()[:30]!r}", t.get_window_extent(renderer)))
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


def test_animation_frame_is_large_enough_and_in_radians(runs, tmp_path):
    png = animate.frame_png(runs["adaptive"], tmp_path / "f.png", t=1.0)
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
    proc = subprocess.run([*common, "--dump-dom", (out / "probe.html").as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    found = proc.stdout.split('data-checked="', 1)[1].split('"', 1)[0]
    count, _, bad = found.partition(";")
    assert int(count) >= 6 and bad == "", found
    shot = tmp_path / "page.png"
    proc = subprocess.run([*common, f"--screenshot={shot}", (out / "index.html").as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr
