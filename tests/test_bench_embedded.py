"""bench/embedded.py: the Cortex-M4F measurements of the generated C (make bench, not derive)."""

from __future__ import annotations

import json
import re

import pytest
import tools
from sbtwr.core.artifacts import generated_dir

from bench import embedded


def test_embedded_report_without_the_toolchain_says_so(monkeypatch):
    monkeypatch.setattr(embedded.shutil, "which", lambda tool: None)
    text = embedded.report({}, {"controllers": {}})
    assert "Not measured" in text and "arm-none-eabi-gcc" in text and "qemu-system-arm" in text


@pytest.mark.slow
@pytest.mark.tools(*tools.CORTEX_M4F)
def test_embedded_report_has_every_controller_and_no_mutable_state():
    cdir = generated_dir() / "c"
    files = {n: (cdir / n).read_text()
             for n in ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c")}
    api = json.loads((cdir / "sbtwr_c.json").read_text())["data"]
    text = embedded.report(files, api)
    assert "arm-none-eabi-gcc" in text and "QEMU emulator version" in text
    for spec in api["controllers"].values():
        row = re.search(rf"^\| `{spec['prefix']}` \| {spec['ops']} \| (\d+) \| (\d+) \|", text,
                        re.M)
        assert row, spec["prefix"]
        f, d = int(row[1]), int(row[2])
        assert 0 < f < d  # double is soft-float on the M4
        assert re.search(rf"^\| `{spec['prefix']}` \| float -O2 \| \d+ \| .* \| \d+ \|$", text,
                         re.M)
    for m in re.finditer(r"^\| (float|double) -O[s2] \| (\d+) \| (\d+) \| (\d+) \|", text, re.M):
        assert int(m[2]) > 0 and m[3] == "0" and m[4] == "0"  # no .data, no .bss
