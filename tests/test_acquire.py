"""Acquisition on the simulated rig: sequencer, fault injection, rig files, replay.

Truth: :func:`lumiform.sim.simulate_ps_scan` with the same rig and seed (the
simulated camera draws from the same generator in the same order, so frames
must be bit-identical, tolerance 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import acquire
from lumiform.acquire import (
    CaptureSettings,
    Fault,
    StrobeTiming,
    capture_ps,
    capture_scan,
    load_rig,
    open_rig,
    parse_rig,
    simulated_rig,
)
from lumiform.errors import DeviceError, InputError
from lumiform.io import read_scan, write_scan
from lumiform.io._atomic import temporary_leftovers
from lumiform.pipeline import reconstruct_ps
from lumiform.sim import OrthographicCamera, PhotometricRig, simulate_ps_scan

SMALL = PhotometricRig(camera=OrthographicCamera(160, 160, (0.5, 0.5)))
FAST = CaptureSettings(timeout_ms=60.0, retries=2)


@pytest.fixture(scope="module")
def truth():
    return simulate_ps_scan("pyramid-50", rig=SMALL, seed=3)


def _rig(*faults, settings=FAST):
    return simulated_rig("pyramid-50", rig=SMALL, seed=3, faults=faults, settings=settings)


def _meta_without_acquisition(scan):
    return {k: v for k, v in scan.meta.items() if k != "acquisition"}


# --------------------------------------------------------------------------- protocols


def test_backends_satisfy_the_protocols():
    rig = _rig()
    assert isinstance(rig.camera, acquire.Camera)
    assert isinstance(rig.light, acquire.LightController)
    assert isinstance(rig.stage, acquire.TargetStage)
    assert isinstance(acquire.SimulatedProjector(), acquire.Projector)
    assert isinstance(acquire.ReplayCamera("."), acquire.Camera)
    assert isinstance(acquire.NullLightController(), acquire.LightController)


def test_frame_is_read_only():
    frame = acquire.Frame(np.zeros((2, 2), np.uint16), 0.0, 1, {"a": 1})
    assert not frame.image.flags.writeable
    with pytest.raises(TypeError):
        frame.meta["a"] = 2  # type: ignore[index]


def test_projector_settle_time_from_refresh_rate():
    assert acquire.SimulatedProjector(refresh_hz=120.0).settle_ms == pytest.approx(2000 / 120)
    with pytest.raises(InputError, match="pattern"):
        acquire.SimulatedProjector(width_px=8, height_px=4).show(np.zeros((3, 3)))


# --------------------------------------------------------------------------- sequencer


def test_capture_equals_simulation(truth):
    result = capture_ps(_rig())
    scan = result.scan
    assert set(scan.frames) == {"part", "chrome_sphere"}
    for role in scan.frames:
        assert scan.frames[role].dtype == np.uint16
        np.testing.assert_array_equal(scan.frames[role], truth.frames[role])
    assert _meta_without_acquisition(scan) == dict(truth.meta)
    acq = scan.meta["acquisition"]
    assert acq["backends"] == {"camera": "simulated", "light": "simulated"}
    assert acq["retries"] == 0
    assert acq["roles"]["part"]["frame_counters"] == [1, 2, 3, 4]
    assert np.all(np.diff(acq["roles"]["part"]["timestamps_s"]) > 0)
    assert result.frames == 8


def test_capture_reconstructs_like_simulation(truth, tmp_path):
    result = capture_scan(_rig(), tmp_path / "scan")
    back = read_scan(result.path)
    mine = reconstruct_ps(back).heightmap.z_mm
    ref = reconstruct_ps(truth).heightmap.z_mm
    np.testing.assert_array_equal(mine, ref)  # identical images -> identical heights
    assert back.meta["acquisition"]["roles"]["chrome_sphere"]["attempts"] == 1


def test_dropped_trigger_is_retried(truth):
    result = capture_ps(_rig(Fault("drop_trigger", 1)))
    record = result.roles["part"]
    assert record.attempts == 2
    assert "frame 1 of 4 (segment 1)" in record.failures[0]
    assert "no frame within 60 ms" in record.failures[0]
    np.testing.assert_array_equal(result.scan.images, truth.images)
    assert result.scan.meta["acquisition"]["retries"] == 1


def test_dropped_trigger_every_time_fails_and_writes_nothing(tmp_path):
    out = tmp_path / "scan"
    with pytest.raises(DeviceError) as info:
        capture_scan(_rig(Fault("drop_trigger", 1, attempt=None)), out)
    message = str(info.value)
    assert "failed after 3 attempts" in message and "no scan written" in message
    assert message.count("frame 1 of 4 (segment 1)") == 3
    assert not out.exists()
    assert temporary_leftovers(out) == []
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="not found"):
        read_scan(out)


def test_late_frame_times_out_naming_the_frame():
    settings = CaptureSettings(timeout_ms=50.0, retries=0)
    with pytest.raises(DeviceError, match=r"frame 2 of 4 \(segment 2\): no frame within 50 ms"):
        capture_ps(_rig(Fault("late", 2, late_ms=400.0), settings=settings))


def test_slightly_late_frame_is_accepted(truth):
    settings = CaptureSettings(timeout_ms=500.0, retries=0)
    result = capture_ps(_rig(Fault("late", 2, late_ms=20.0), settings=settings))
    np.testing.assert_array_equal(result.scan.images, truth.images)


def test_camera_timeout_is_reported():
    with pytest.raises(DeviceError, match=r"frame 3 of 4 \(segment 3\): no frame"):
        capture_ps(_rig(Fault("no_frame", 3, attempt=None)))


def test_duplicated_frame_counter_is_rejected():
    with pytest.raises(
        DeviceError, match=r"frame 2 of 4 \(segment 2\): frame counter 2 does not follow 2"
    ):
        capture_ps(_rig(Fault("duplicate_counter", 2, attempt=None)))


@pytest.mark.parametrize(("kind", "word"), [("dark", "dark"), ("saturated", "saturated")])
def test_dark_or_saturated_frame_is_rejected(kind, word):
    with pytest.raises(DeviceError, match=rf"frame 1 of 4 \(segment 1\): {word}"):
        capture_ps(_rig(Fault(kind, 1, attempt=None)))


def test_dark_frame_once_is_retried():
    result = capture_ps(_rig(Fault("dark", 0)))
    assert result.roles["part"].attempts == 2
    assert "dark" in result.roles["part"].failures[0]


def test_fault_in_the_sphere_names_the_role(tmp_path):
    with pytest.raises(DeviceError, match="capture of 'chrome_sphere' failed"):
        capture_scan(
            _rig(Fault("saturated", 0, role="chrome_sphere", attempt=None)), tmp_path / "s"
        )
    assert not (tmp_path / "s").exists()


def test_no_calibration_captures_the_part_only(truth):
    settings = CaptureSettings(calibration="none")
    scan = capture_ps(_rig(settings=settings)).scan
    assert set(scan.frames) == {"part"} and "calibration" not in scan.meta
    np.testing.assert_array_equal(scan.images, truth.images)


def test_exposure_out_of_range_and_outlasting_the_strobe():
    rig = _rig()
    with pytest.raises(InputError, match=r"exposure_us` of camera must be in \[16, 1e\+06\]"):
        rig.camera.exposure_us = 5.0
    rig.camera.exposure_us = 50_000.0
    with pytest.raises(InputError, match="exceeds `strobe_width_us`"):
        capture_ps(rig)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"strobe_width_us": 60_000.0}, "must be shorter than `frame_period_us`"),
        ({"delay_us": 30_000.0}, "triggered after the light is off"),
        ({"trigger_width_us": 0.0}, "trigger_width_us"),
    ],
)
def test_strobe_timing_is_checked(kwargs, message):
    with pytest.raises(InputError, match=message):
        StrobeTiming(**kwargs)


def test_existing_output_fails_before_capturing(tmp_path):
    (tmp_path / "scan").mkdir()
    with pytest.raises(InputError, match="already exists"):
        capture_scan(_rig(), tmp_path / "scan")


def test_fault_kind_checked():
    with pytest.raises(InputError, match="kind"):
        Fault("explode", 0)


# --------------------------------------------------------------------------- rig files

RIG_TOML = """
[rig]
name = "small simulated rig"

[camera]
backend = "simulated"
width_px = 160
height_px = 160
pixel_size_mm = [0.5, 0.5]
exposure_us = 10000.0

[light]
backend = "simulated"
strobe_width_us = 20000.0

[scene]
part = "pyramid-50"
seed = 3

[capture]
timeout_ms = 100.0
"""


def test_rig_file_capture_equals_simulation(truth, tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(RIG_TOML)
    result = acquire.capture_from_rig_file(path, tmp_path / "scan")
    back = read_scan(tmp_path / "scan")
    for role in truth.frames:
        np.testing.assert_array_equal(back.frames[role], truth.frames[role])
    assert back.meta["acquisition"]["rig"] == "small simulated rig"
    assert back.meta["acquisition"]["rig_file"] == str(path)
    assert result.path == tmp_path / "scan"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[camera]\nbackend = 'simulated'\nexposure = 3\n",
            "line 3: unknown key `camera.exposure`",
        ),
        ("[camera]\nbackend = 'basler'\n", r"line 2: unknown camera backend 'basler'; valid"),
        ("[light]\nbackend = 'dmx'\n", "unknown light backend 'dmx'"),
        ("[lights]\nx = 1\n", r"line 1: unknown table `\[lights\]`"),
        ("[camera]\nwidth_px = 'wide'\n", "line 2: `camera.width_px` must be a valid integer"),
        ("[camera]\nwidth_px = 10\nnoise = 1 2\n", "not valid TOML: .*line 3"),
        ("[light]\nbackend = 'serial'\n", "needs `light.port`"),
        (
            "[light]\nbackend = 'serial'\nport = 'loop://'\n[light.commands]\ngo = 'T'\n",
            "line 5: unknown key `light.commands.go`",
        ),
        ("[camera]\nbackend = 'replay'\nfolder = 'x'\n[scene]\npart = 'plate'\n", r"`\[scene\]`"),
        ("[camera]\nbackend = 'replay'\nfolder = 'x'\n[light]\nbackend = 'simulated'\n", "none"),
        ("[rig]\nmodality = 'fringes'\n", r"line 2: unknown `rig.modality` 'fringes'; valid"),
    ],
)
def test_bad_rig_files(text, message):
    with pytest.raises(InputError, match=message):
        parse_rig(text, source="rig.toml")


def test_rig_file_values_are_checked_when_building():
    with pytest.raises(InputError, match=r"capture\.retries"):
        open_rig(parse_rig("[capture]\nretries = -1\n"))
    with pytest.raises(InputError, match="trigger_mode"):
        open_rig(parse_rig("[camera]\ntrigger_mode = 'rising'\n"))


def test_missing_rig_file(tmp_path):
    with pytest.raises(InputError, match="cannot read rig file"):
        load_rig(tmp_path / "nope.toml")


# --------------------------------------------------------------------------- replay


def test_replay_of_a_scan_folder(truth, tmp_path):
    write_scan(truth, tmp_path / "recorded")
    (tmp_path / "rig.toml").write_text(
        "[camera]\nbackend = 'replay'\nfolder = 'recorded'\npixel_size_mm = [0.5, 0.5]\n"
        "bit_depth = 12\n"
        "model = 'acA1300-30gm (replayed)'\n[light]\nbackend = 'none'\n"
    )
    rig = open_rig(load_rig(tmp_path / "rig.toml"))
    scan = capture_ps(rig).scan
    for role in truth.frames:
        np.testing.assert_array_equal(scan.frames[role], truth.frames[role])
    assert scan.meta["camera"]["pixel_size_mm"] == [0.5, 0.5]
    assert scan.meta["camera"]["model"] == "acA1300-30gm (replayed)"
    assert scan.meta["acquisition"]["backends"] == {"camera": "replay", "light": "none"}
    np.testing.assert_array_equal(
        reconstruct_ps(scan).heightmap.z_mm, reconstruct_ps(truth).heightmap.z_mm
    )


def test_replay_missing_folder_and_role(tmp_path):
    camera = acquire.ReplayCamera(tmp_path / "none")
    with pytest.raises(DeviceError, match="not found"):
        camera.open()
    write_scan(simulate_ps_scan("plate", rig=SMALL), tmp_path / "s")
    camera = acquire.ReplayCamera(tmp_path / "s")
    camera.open()
    with pytest.raises(DeviceError, match="no images of role 'flat'"):
        camera.present("flat")


def test_rig_without_stage_needs_an_operator(truth, tmp_path):
    rig = _rig()
    rig.stage = None
    asked = []
    scene = rig.camera.scene  # type: ignore[attr-defined]

    def present(role):
        asked.append(role)
        scene.present(role)

    scan = capture_ps(rig, present_target=present).scan
    assert asked == ["part", "chrome_sphere"]
    np.testing.assert_array_equal(scan.frames["chrome_sphere"], truth.frames["chrome_sphere"])
    rig = _rig()
    rig.stage = None
    with pytest.raises(DeviceError, match="cannot put the chrome sphere"):
        capture_ps(rig)


# --------------------------------------------------------------------------- devices


def test_list_devices_always_has_the_simulated_camera():
    found = acquire.list_devices()
    assert found.cameras[0].backend == "simulated" and found.cameras[0].available
    text = acquire.format_devices(found)
    assert text.startswith("cameras:") and "serial ports:" in text and "displays:" in text


def test_serial_backend_without_pyserial_says_how_to_install(monkeypatch):
    import sys

    for name in ("serial", "serial.tools", "serial.tools.list_ports"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(DeviceError, match=r"pip install 'lumiform\[serial\]'"):
        acquire.SerialLightController("loop://").open()
    assert not acquire.list_devices().serial_ports[0].available
