"""The Python API (``sbtwr.__all__``): the examples of the README and docs/api.md run as
printed; results export
their named arrays; figures are returned and no backend is forced."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sbtwr
from sbtwr.core import layout

ROOT = Path(__file__).resolve().parent.parent


def python_block(path: Path) -> str:
    """The first ```python block of a Markdown file (for README.md: of its "Python API")."""
    text = path.read_text()
    if "\n## Python API\n" in text:
        text = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def test_the_api_example_runs_verbatim(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    env: dict[str, object] = {}
    exec(compile(python_block(ROOT / "docs" / "api.md"), "docs/api.md", "exec"), env)
    res = env["res"]
    assert isinstance(res, sbtwr.Result) and (tmp_path / "circle.csv").is_file()
    assert (tmp_path / "circle.png").stat().st_size > 10_000
    assert res.variant == "fbfn:nominal_weight=1" and res.gains["k1"] == 0.3
    assert env["alpha"].shape == (10001,) and np.array_equal(env["alpha"], res.x[:, 3])
    assert np.asarray(env["xdot"]).shape == (7, 1)
    assert np.array_equal(env["back"].x, res.x.astype(np.float32))  # stored float32
    assert env["back"].scenario is None
    assert env["sys"].A.shape == (7, 7) and env["sys"].state_labels[3] == "alpha"
    plt.close("all")


def test_the_readme_example_runs_verbatim():
    import matplotlib.pyplot as plt

    env: dict[str, object] = {}
    exec(compile(python_block(ROOT / "README.md"), "README.md (Python API)", "exec"), env)
    assert isinstance(env["res"], sbtwr.Result) and env["res"].variant == "fbfn"
    assert env["f"].name() == "smc" and env["sys"].A.shape == (7, 7)
    plt.close("all")


def test_all_is_the_public_surface_and_documented():
    for name in sbtwr.__all__:
        obj = getattr(sbtwr, name)
        if callable(obj):
            doc = obj.__doc__ or ""
            assert len(doc) > 40, name
    assert set(sbtwr.__all__) <= set(dir(sbtwr))
    with pytest.raises(AttributeError):
        sbtwr.nonesuch  # noqa: B018


def test_result_exports_named_columns(tmp_path):
    res = sbtwr.run_scenario(sbtwr.load_scenario("line", {"duration": 0.5}))
    names, data = res.columns()
    assert names[:8] == ["t", *res.state_names] and data.shape == (501, len(names))
    assert np.array_equal(res.series("tau_r"), res.u[:, 0])
    assert np.array_equal(res.series("v_r"), res.ref[:, res.ref_names.index("v_r")])
    with pytest.raises(sbtwr.InputError, match="did you mean 'alpha'"):
        res.series("alpah")
    csv = res.to_csv(tmp_path / "r.csv").read_text().splitlines()
    units = dict(zip(res.state_names, layout.state().units, strict=True))
    assert csv[0].split(",")[:3] == ["t [s]", f"x [{units['x']}]", f"y [{units['y']}]"]
    assert [h.split(" [")[0] for h in csv[0].split(",")] == names and len(csv) == 502
    npz = np.load(res.to_npz(tmp_path / "r.npz"))
    # the series float32 (the time bases float64): exactly the float32 rounding of the run
    assert np.array_equal(npz["x"], res.x.astype(np.float32))
    assert tuple(npz["x_names"]) == res.state_names
    assert np.array_equal(npz["u"], res.u.astype(np.float32))
    assert np.array_equal(npz["t_u"], res.t[:-1])


def test_to_dataframe_with_and_without_pandas(monkeypatch):
    res = sbtwr.run_scenario(sbtwr.load_scenario("line", {"duration": 0.2}))
    try:
        import pandas  # noqa: F401
    except ImportError:
        pass
    else:
        df = res.to_dataframe()
        assert df.index.name == "t" and list(df.columns) == res.columns()[0][1:]
        assert df["alpha"].to_numpy() == pytest.approx(res.x[:, 3])
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if pandas were not installed
    with pytest.raises(ImportError, match="needs pandas"):
        res.to_dataframe()


def test_function_by_name_from_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from sbtwr.control import controllers

    f = sbtwr.function("smc")
    assert f.name() == "smc" and f.size1_in(3) == len(controllers.gain_names("smc"))
    with pytest.raises(sbtwr.InputError, match=r"function = 'smcc': not generated; did you "
                                               r"mean 'smc'\?"):
        sbtwr.function("smcc")


def test_plot_kinds_return_figures():
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    res = sbtwr.run_scenario(sbtwr.load_scenario("circle", {"duration": 0.5}), "fbfn")
    for kind in ("summary", "xy", "learned"):
        assert isinstance(sbtwr.plot(res, kind), Figure)
    with pytest.raises(sbtwr.InputError, match="kind = 'pie'"):
        sbtwr.plot(res, "pie")
    with pytest.raises(ValueError, match="smc is not adaptive"):
        sbtwr.plot(sbtwr.run_scenario(res.scenario, "smc"), "learned")
    plt.close("all")


def test_no_backend_is_forced(tmp_path):
    """The CLI writes figures without pyplot (it never picks a backend); sbtwr.plot draws with
    whatever backend the user chose (the path figure: a quarter of the summary's cost)."""
    code = f"""
import sys, matplotlib
from sbtwr import cli
assert cli.main(["simulate", "--scenario", "line", "--duration", "0.2", "--out",
                 {str(tmp_path / 'o')!r}]) == 1
assert "matplotlib.pyplot" not in sys.modules, "the CLI imported pyplot"
matplotlib.use("svg")
import sbtwr
fig = sbtwr.plot(sbtwr.run_scenario(sbtwr.load_scenario("line", {{"duration": 0.2}})), "xy")
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "o" / "summary.png").is_file()
