"""Timing analysis recovers known periods, separates the render from the sensor, and
bounds the sensing-to-command latency."""

import textwrap

import pytest

from srs_drake.assembly.scenario import load_scenarios
from srs_drake.systems import callback_timing as _timing
from srs_drake.tools.analysis.timing import timing_report


@pytest.mark.slow
def test_a_run_whose_periods_are_known(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        textwrap.dedent("""
        periods:
          duration: 0.8
          camera: { period: 0.05 }
          reaction: { period: 0.1 }
          votg: { period: 0.002 }
          obstacle:
            waypoints:
              - [0.0, 0.237, 0.3, 0.707]
        """)
    )
    rep = timing_report(load_scenarios(path)["periods"])
    expected = {
        "command_tick": 0.002,
        "reaction_vector_generator": 0.1,
        "depth_sensor": 0.05,
        "obstacle_extractor": 0.05,
    }
    for name, period in expected.items():
        assert rep["periods_s"][name] == pytest.approx(period, abs=1e-9)
        assert rep["jitter_s"][name] < 1e-9
    calls = {k: v["calls"] for k, v in rep["callback_us"].items()}
    assert calls["depth_sensor"] == calls["rgbd_sensor"] == 16  # t = 0, 0.05, ..., 0.75
    assert calls["reaction_vector_generator"] == 8
    # The render is recorded for the camera, apart from the sensor that triggers it (how
    # long each takes is the bench's business, not a test's).
    assert {"rgbd_sensor", "depth_sensor"} <= set(rep["callback_us"])
    s = rep["sensing_to_command_latency_s"]
    assert 0.002 <= s["mean"] <= s["max"] <= 0.05 + 0.001 + 0.002 + 1e-9
    assert set(rep) >= {
        "periods_s",
        "jitter_s",
        "callback_us",
        "reaction_latency_s",
        "realtime_factor",
    }


def test_recording_is_off_by_default_and_exclusive():
    assert _timing._records is None

    class Fake:
        def __init__(self, name, child=None):
            self.name, self.child = name, child

        def get_name(self):
            return self.name

        @_timing.timed
        def calc(self, context):
            import time

            time.sleep(0.01)
            if self.child:
                self.child.calc(context)

    class Ctx:
        def get_time(self):
            return 0.0

    outer = Fake("outer", Fake("inner"))
    outer.calc(Ctx())  # not recording: nothing kept
    with _timing.recording() as rec:
        outer.calc(Ctx())
    got = {name: dt for name, _, dt in rec}
    # Each sleeps 10 ms; counted inclusively the outer call would take 20 ms.
    assert 0.009 < got["inner"] < 0.016 and 0.009 < got["outer"] < 0.016
    assert _timing._records is None
