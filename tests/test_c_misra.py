"""MISRA C:2012 (cppcheck's misra addon) on the generated C: every finding is a listed deviation,
every listed deviation still occurs, and generated/c/MISRA.md is the table of derive.

cppcheck needs ~25 s for sbtwr_controller.c (its bounds checker on the long straight-line
FBFN step), so the float and double configurations run in parallel and the findings are cached
by content hash (cppcheck version, flags, sources) in the build cache.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import c_support
import pytest
from sbtwr.core.cache import cache_dir, sha256
from sbtwr.derive.codegen.c import misra as c_misra

pytestmark = [pytest.mark.slow, pytest.mark.tools("cppcheck")]

CONFIGS = {"float": "-DSBTWR_MISRA_FLOAT_CONFIG", "double": "-DSBTWR_DOUBLE"}
#: cppcheck runs, each (sources, headers): its rules 2.x judge use across one run's files, so the
#: track filter (a unit a firmware may leave out) is a run of its own
RUNS = ((("sbtwr_controller.c", "sbtwr_model.c"),
         ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_model.h")),
        (("sbtwr_track.c",), ("sbtwr_common.h", "sbtwr_track.h")))


def _cppcheck(d: Path, define: str) -> list[tuple[str, int, str]]:
    """(file, line, rule) of every misra finding in one configuration, over ``RUNS``."""
    return [f for sources, headers in RUNS for f in _cppcheck_run(d, define, sources, headers)]


def _cppcheck_run(d: Path, define: str, sources: tuple[str, ...], headers: tuple[str, ...]
                  ) -> list[tuple[str, int, str]]:
    """(file, line, rule) of every misra finding of one cppcheck run (cached)."""
    version = subprocess.run(["cppcheck", "--version"], capture_output=True, text=True,
                             check=True).stdout.strip()
    cmd = ["cppcheck", "--addon=misra", "--std=c99", "--language=c", "-q", define,
           "--template={file}:{line}:{id}", *sources]
    key = sha256("misra-v2", version, "\0".join(cmd),
                 *[(d / f).read_text() for f in (*sources, *headers)])
    hit = cache_dir() / "misra" / f"{key}.json"
    if hit.is_file():
        return [tuple(f) for f in json.loads(hit.read_text())]
    with tempfile.TemporaryDirectory(prefix="sbtwr-misra-") as td:  # cppcheck writes .dump files
        for f in (*sources, *headers):
            shutil.copyfile(d / f, Path(td) / f)
        proc = subprocess.run(cmd, cwd=td, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    found = []
    for line in (proc.stdout + proc.stderr).splitlines():
        m = re.match(r"^(.+?):(\d+):misra-c2012-([\d.]+)$", line.strip())
        if m:
            found.append((Path(m[1]).name, int(m[2]), m[3]))
    assert found, f"cppcheck reported nothing (did the addon run?): {proc.stderr[-2000:]}"
    hit.parent.mkdir(parents=True, exist_ok=True)
    hit.write_text(json.dumps(found))
    return found


@pytest.fixture(scope="module")
def findings() -> dict[str, list[tuple[str, int, str]]]:
    d = c_support.cdir()
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(CONFIGS, pool.map(lambda flag: _cppcheck(d, flag), CONFIGS.values()),
                        strict=True))
    return done


def test_every_misra_finding_is_a_listed_deviation(findings):
    listed = {dev.rule for dev in c_misra.DEVIATIONS}
    unlisted = sorted({(cfg, f, ln, rule) for cfg, fs in findings.items()
                       for f, ln, rule in fs if rule not in listed})
    counts = {cfg: len(fs) for cfg, fs in findings.items()}
    rules = sorted({r for fs in findings.values() for *_, r in fs})
    print(f"MISRA findings: {counts}, rules {rules}")
    assert not unlisted, f"MISRA findings without a deviation in derive/codegen/c/misra.py: " \
                         f"{unlisted[:20]}"


def test_every_listed_deviation_still_occurs(findings):
    seen = {rule for fs in findings.values() for *_, rule in fs}
    stale = [dev.rule for dev in c_misra.DEVIATIONS if dev.rule not in seen]
    assert not stale, f"deviations no longer needed (remove them): {stale}"


def test_deviation_table_is_complete_and_rendered():
    for dev in c_misra.DEVIATIONS:
        assert re.fullmatch(r"\d+\.\d+", dev.rule) and dev.category in ("advisory", "required")
        assert dev.where and len(dev.reason) > 40
    text = (c_support.cdir() / "MISRA.md").read_text()
    assert c_misra.markdown().strip() in text
    for dev in c_misra.DEVIATIONS:
        assert f"| {dev.rule} | {dev.category} |" in text
