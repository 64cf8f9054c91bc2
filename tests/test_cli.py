"""The command line as a Drake user drives it: --version, exit codes, overrides, strict
JSON with provenance, and the live Meshcat view in headless Chromium."""

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from srs_drake import __version__
from srs_drake.assembly.scenario import Overrides, ScenarioError, load_scenario

from .conftest import headless_chromium

PROVENANCE = {"srs_drake", "git_commit", "drake", "numpy", "python", "platform"}


def srs_drake(*args, cwd=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "srs_drake.tools.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def strict_load(path: Path) -> dict:
    """json.loads that refuses NaN and infinities, as most parsers outside Python do."""

    def refuse(token):
        raise ValueError(f"{path}: {token} is not JSON")

    return json.loads(Path(path).read_text(), parse_constant=refuse)


def test_version():
    out = srs_drake("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"srs-drake {__version__}"


def test_help_states_the_exit_codes():
    out = srs_drake("--help")
    assert "exit codes: 0 done, 2 bad input" in out.stdout


def test_set_and_scenario_text_override_nested_keys():
    s = load_scenario(
        "elbow",
        overrides=Overrides(["reaction.rho=0.3", "camera.width=320"], "votg: {period: 0.002}"),
    )
    assert s.reaction.rho == 0.3 and s.camera.width == 320 and s.votg.period == 0.002
    assert s.camera.height == 480 and s.reaction.d_max == 0.8  # the rest as in the file
    with pytest.raises(ScenarioError, match="'reaction.rho' must be > 0"):
        load_scenario("elbow", overrides=Overrides(["reaction.rho=-1"]))


def test_a_bad_override_is_one_line_naming_the_key_and_exit_2(tmp_path):
    cases = (
        ("reaction.rhoo=1", "reaction.rhoo"),
        ("camera.width=wide", "camera.width"),
        ("votg.position_a_max=-1", "'votg.position_a_max' must be a positive finite number"),
        ("votg.period=0", "'votg.period'"),
    )
    for bad, key in cases:
        out = srs_drake("run", "tip", "--no-baseline", "--set", bad, cwd=tmp_path)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and key in lines[0], out.stderr
        assert "Traceback" not in out.stderr
    assert not (tmp_path / "results").exists()  # refused before anything was written


@pytest.mark.slow
def test_a_run_writes_strict_json_with_provenance_and_obeys_overrides(tmp_path):
    out = srs_drake(
        "run",
        "elbow",
        "--no-baseline",
        "--no-replay",
        "--out",
        str(tmp_path),
        "--set",
        "duration=0.3",
        "--scenario-text",
        "reaction: {period: 0.06}",
    )
    assert out.returncode == 0, out.stderr
    metrics = strict_load(tmp_path / "elbow" / "metrics.json")
    assert metrics["duration_s"] == 0.3
    assert metrics["rvg_updates"] == 5  # at 0, 0.06, ..., 0.24: the overridden period
    assert PROVENANCE <= set(metrics["provenance"])
    assert len(metrics["provenance"]["scenario_sha256"]) == 64
    assert metrics["min_clearance_baseline_m"] is None  # no baseline: null, and why
    assert metrics["min_clearance_baseline_m_why"] == "undefined"


def test_bench_json_is_strict_with_provenance(tmp_path):
    path = tmp_path / "bench.json"
    out = srs_drake("bench", "--quick", "--section", "votg", "--json", str(path))
    assert out.returncode == 0, out.stderr
    data = strict_load(path)
    assert data["votg_step_us"] > 0 and PROVENANCE <= set(data["provenance"])


def _scene_paths(url: str, seconds: float = 10.0) -> set[str]:
    """The paths of the objects a Meshcat server sends to a newly connected client (the
    browser's view of the scene tree), over its websocket."""
    import asyncio

    import msgpack
    from tornado.websocket import websocket_connect

    async def collect():
        paths = set()
        ws = await websocket_connect(url.replace("http://", "ws://"))
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        while loop.time() < end:
            try:
                message = await asyncio.wait_for(ws.read_message(), end - loop.time())
            except TimeoutError:
                break
            if message is None:
                break
            if isinstance(message, bytes):
                data = msgpack.unpackb(message, raw=False, strict_map_key=False)
                if isinstance(data, dict) and "path" in data:
                    paths.add(str(data["path"]))
        ws.close()
        return paths

    return asyncio.run(collect())


@pytest.mark.slow
@pytest.mark.xdist_group("chromium")  # one Chromium at a time
def test_live_meshcat_view_shows_the_arm_in_headless_chromium(tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("chromium is not installed (.ci/run installs it)")
    args = [sys.executable, "-m", "srs_drake.tools.cli", "run", "elbow", "--meshcat"]
    args += ["--no-baseline", "--no-replay", "--duration", "2", "--wait", "--out", str(tmp_path)]
    log = open(tmp_path / "stderr.txt", "w")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        url, served = None, False
        t0 = time.time()
        while not served and time.time() - t0 < 300:
            line = proc.stdout.readline()
            if line.startswith("meshcat: http"):
                url = line.split()[1]
            served = line.startswith("meshcat: still serving")  # the run is over
        errors = (tmp_path / "stderr.txt").read_text()[-2000:]
        assert url and served, f"no URL, or the run did not finish: {errors}"
        page = subprocess.run(
            [
                *headless_chromium(chromium, tmp_path / "profile"),
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
                "--dump-dom",
                url,
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert page.returncode == 0 and "meshcat" in page.stdout.lower()  # the page opened
        paths = _scene_paths(url)
    finally:
        proc.terminate()
        proc.wait(timeout=60)
        log.close()
    assert any("srs_arm" in p and "link_4" in p for p in paths), sorted(paths)  # the elbow
    assert any("obstacle" in p for p in paths)  # and the scripted obstacle
