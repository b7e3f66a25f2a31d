"""Structured-light and colour-ring capture sequences on the simulated rigs.

Truth: the direct simulation with the same settings,
:func:`lumiform.sim.render_structured` (one frame per pattern) and
:func:`lumiform.sim.render_color_ring`; the simulated cameras render through
them once per scene with the same generator, so captured frames must be
bit-identical (tolerance 0), also after a retried sequence.
"""

from __future__ import annotations

import numpy as np
import pytest

from lumiform import acquire
from lumiform.acquire import (
    Fault,
    capture,
    capture_ring,
    capture_scan,
    capture_sl,
    open_rig,
    parse_rig,
)
from lumiform.cli import main
from lumiform.colorring import ColorRingRig
from lumiform.errors import DeviceError, InputError
from lumiform.io import read_scan
from lumiform.io._atomic import temporary_leftovers
from lumiform.sim import (
    ColorRingLight,
    OrthographicCamera,
    StructuredLightRig,
    render_color_ring,
    render_structured,
)
from lumiform.structured import make_patterns

# a 64x48 camera at 0.4 mm sees the 256x192 projector's 0.1 mm pixels' field
SL_TOML = """
[rig]
name = "small simulated SL rig"
modality = "structured_light"

[camera]
width_px = 64
height_px = 48
pixel_size_mm = [0.4, 0.4]

[projector]
width_px = 256
height_px = 192
refresh_hz = 1000.0
settle_frames = 2

[patterns]
scheme = "seed"
bits = 5

[sl]
oversample = 1

[scene]
part = "pyramid-20"
seed = 3

[capture]
timeout_ms = 60.0
retries = 2
"""

RING_TOML = """
[rig]
modality = "color_ring"

[camera]
width_px = 60
height_px = 45
pixel_size_mm = [0.4, 0.4]
bit_depth = 8

[ring]
emitters_per_ring = 12
gains = [0.6, 1.0, 2.0]

[scene]
part = "sphere-cap"
seed = 5

[capture]
timeout_ms = 60.0
"""


@pytest.fixture(scope="module")
def sl_truth():
    patterns = make_patterns(256, 192, scheme="seed", bits=5)
    rig = StructuredLightRig(
        camera=OrthographicCamera(64, 48, (0.4, 0.4), bit_depth=12), oversample=1
    )
    return patterns, render_structured("pyramid-20", patterns, rig, seed=3).captures


@pytest.fixture(scope="module")
def ring_truth():
    light = ColorRingLight(rig=ColorRingRig(gains=(0.6, 1.0, 2.0)), emitters_per_ring=12)
    camera = OrthographicCamera(60, 45, (0.4, 0.4), bit_depth=8)
    image, _ = render_color_ring(
        "sphere-cap", light=light, shape=(45, 60), pixel_size_mm=(0.4, 0.4), camera=camera, seed=5
    )
    return image


def _sl(*faults, text=SL_TOML):
    return open_rig(parse_rig(text, source="sl.toml"), faults=faults)


def _ring(*faults, text=RING_TOML):
    return open_rig(parse_rig(text, source="ring.toml"), faults=faults)


# --------------------------------------------------------------------------- structured light


def test_sl_backends_satisfy_the_protocols():
    rig = _sl()
    assert isinstance(rig.camera, acquire.Camera)
    assert isinstance(rig.projector, acquire.Projector)
    assert isinstance(rig.stage, acquire.TargetStage)
    assert rig.projector.settle_ms == pytest.approx(2.0)  # 2 frames at 1000 Hz


def test_sl_capture_equals_simulation(sl_truth, tmp_path):
    patterns, truth = sl_truth
    result = capture_scan(_sl(), tmp_path / "scan")
    scan = result.scan
    assert scan.images.dtype == np.uint16 and scan.images.shape == (8, 48, 64)
    np.testing.assert_array_equal(scan.images, truth)
    back = read_scan(tmp_path / "scan")  # the folder validates, frame for frame
    np.testing.assert_array_equal(back.images, truth)
    meta = back.meta
    assert meta["modality"] == "structured_light"
    assert meta["patterns"]["roles"] == list(patterns.roles)
    assert meta["patterns"]["stripe_px"] == patterns.stripe_px
    assert meta["projector"]["settle_ms"] == pytest.approx(2.0)
    assert meta["projector"]["resolution_px"] == [256, 192]
    assert meta["simulation"]["structured_light"]["oversample"] == 1
    acq = meta["acquisition"]
    assert acq["rig"] == "small simulated SL rig"
    assert acq["backends"] == {"camera": "simulated", "projector": "simulated"}
    assert acq["roles"]["part"]["frame_counters"] == list(range(1, 9))
    assert np.all(np.diff(acq["roles"]["part"]["timestamps_s"]) > 0)
    # every frame is taken at least one settle time after the previous one
    assert np.all(np.diff(acq["roles"]["part"]["timestamps_s"]) >= 0.002)


def test_sl_capture_decodes_like_the_simulation():
    from lumiform.structured import decode

    # 4 bits: a 2^0 stripe of 16 projector px is 4 camera px, well resolved by the decoder
    patterns = make_patterns(256, 192, scheme="seed", bits=4)
    rig = StructuredLightRig(
        camera=OrthographicCamera(64, 48, (0.4, 0.4), bit_depth=12), oversample=1
    )
    truth = render_structured("pyramid-20", patterns, rig, seed=3).captures
    scan = capture(_sl(text=SL_TOML.replace("bits = 5", "bits = 4"))).scan
    np.testing.assert_array_equal(scan.images, truth)
    mine = decode(scan.images, patterns, full_scale=4095)
    ref = decode(truth, patterns, full_scale=4095)
    assert mine.valid.mean() > 0.5
    np.testing.assert_array_equal(mine.projector_px, ref.projector_px)


def test_projector_that_fails_once_is_retried(sl_truth):
    result = capture_sl(_sl(Fault("show_fails", 2)))
    record = result.roles["part"]
    assert record.attempts == 2
    assert "frame 2 of 8 (pattern 'bit2'): the projector did not show it" in record.failures[0]
    np.testing.assert_array_equal(result.scan.images, sl_truth[1])


def test_projector_that_always_fails_writes_nothing(tmp_path):
    out = tmp_path / "scan"
    with pytest.raises(DeviceError) as info:
        capture_scan(_sl(Fault("show_fails", 5, attempt=None)), out)
    message = str(info.value)
    assert "failed after 3 attempts (no scan written)" in message
    assert message.count("frame 5 of 8 (pattern 'bit0_inv'): the projector did not show") == 3
    assert not out.exists() and temporary_leftovers(out) == []
    assert list(tmp_path.iterdir()) == []


def test_camera_timeout_mid_sequence(sl_truth, tmp_path):
    result = capture_sl(_sl(Fault("no_frame", 4)))
    assert result.roles["part"].attempts == 2
    assert (
        "frame 4 of 8 (pattern 'bit0'): no frame within 60 ms" in result.roles["part"].failures[0]
    )
    np.testing.assert_array_equal(result.scan.images, sl_truth[1])
    with pytest.raises(DeviceError, match=r"frame 4 of 8 \(pattern 'bit0'\): no frame within"):
        capture_scan(_sl(Fault("no_frame", 4, attempt=None)), tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_late_frame_beyond_the_timeout_then_accepted(sl_truth):
    result = capture_sl(_sl(Fault("late", 3, late_ms=300.0)))
    assert "frame 3 of 8" in result.roles["part"].failures[0]
    np.testing.assert_array_equal(result.scan.images, sl_truth[1])  # the late frame is not kept


def test_stale_frame_out_of_order_is_rejected(sl_truth, tmp_path):
    result = capture_sl(_sl(Fault("stale_frame", 3)))
    assert "shows pattern 2 (a stale frame" in result.roles["part"].failures[0]
    np.testing.assert_array_equal(result.scan.images, sl_truth[1])
    with pytest.raises(DeviceError, match=r"frame 3 of 8 \(pattern 'bit1'\): shows pattern 2"):
        capture_scan(_sl(Fault("stale_frame", 3, attempt=None)), tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_duplicated_frame_is_rejected():
    with pytest.raises(DeviceError, match=r"frame 6 of 8 .*frame counter 6 does not follow 6"):
        capture_sl(_sl(Fault("duplicate_counter", 6, attempt=None)))


@pytest.mark.parametrize(("kind", "word"), [("dark", "dark"), ("saturated", "saturated")])
def test_dark_or_saturated_pattern_frame(kind, word):
    with pytest.raises(DeviceError, match=rf"frame 1 of 8 \(pattern 'bit3'\): {word}"):
        capture_sl(_sl(Fault(kind, 1, attempt=None)))


def test_black_pattern_is_not_dark_by_mistake():
    text = SL_TOML.replace('scheme = "seed"\nbits = 5', 'scheme = "gray"\nwhite_black = true')
    text = text.replace("oversample = 1", "oversample = 1\nambient = 0.0")
    rig = _sl(text=text)
    result = capture_sl(rig)
    assert rig.patterns is not None and rig.patterns.roles[-1] == "black"
    assert result.roles["part"].attempts == 1
    black = result.scan.images[-1]
    # dark by the frame check's rule (< 1 % of pixels above 2 % of full scale), and accepted
    assert np.count_nonzero(black > 0.02 * 4095) < 0.01 * black.size


def test_hardware_trigger_is_refused_for_sl():
    text = SL_TOML.replace("[camera]\n", '[camera]\ntrigger_mode = "hardware"\n')
    with pytest.raises(InputError, match=r"trigger_mode 'hardware'.*software"):
        capture_sl(_sl(text=text))


def test_replay_of_an_sl_scan(sl_truth, tmp_path):
    capture_scan(_sl(), tmp_path / "recorded")
    (tmp_path / "rig.toml").write_text(
        "[rig]\nmodality = 'structured_light'\n[camera]\nbackend = 'replay'\n"
        "folder = 'recorded'\nbit_depth = 12\n[projector]\nwidth_px = 256\nheight_px = 192\n"
        "refresh_hz = 1000.0\n[patterns]\nbits = 5\n"
    )
    result = capture_sl(open_rig(acquire.load_rig(tmp_path / "rig.toml")))
    np.testing.assert_array_equal(result.scan.images, sl_truth[1])
    assert result.scan.meta["acquisition"]["backends"] == {
        "camera": "replay",
        "projector": "simulated",
    }


def test_sl_cli_capture(sl_truth, tmp_path):
    (tmp_path / "sl.toml").write_text(SL_TOML)
    code = main(["capture", "--rig", str(tmp_path / "sl.toml"), "--out", str(tmp_path / "s")])
    assert code == 0
    np.testing.assert_array_equal(read_scan(tmp_path / "s").images, sl_truth[1])


# --------------------------------------------------------------------------- colour ring


def test_ring_capture_equals_simulation(ring_truth, tmp_path):
    result = capture_scan(_ring(), tmp_path / "ring")
    back = read_scan(tmp_path / "ring")
    assert back.images.shape == (1, 45, 60, 3) and back.images.dtype == np.uint8
    np.testing.assert_array_equal(back.images[0], ring_truth)
    np.testing.assert_array_equal(result.scan.images[0], ring_truth)
    meta = back.meta
    assert meta["modality"] == "color_ring"
    assert meta["lights"]["gains"] == [0.6, 1.0, 2.0]
    assert meta["lights"]["emitters_per_ring"] == 12
    assert meta["camera"]["bit_depth"] == 8
    assert meta["acquisition"]["camera"]["pixel_format"] == "RGB8"


def test_ring_timeout_is_retried(ring_truth):
    result = capture_ring(_ring(Fault("no_frame", 0)))
    assert result.roles["part"].attempts == 2
    assert "frame 0 of 1 (colour): no frame within 60 ms" in result.roles["part"].failures[0]
    np.testing.assert_array_equal(result.scan.images[0], ring_truth)


@pytest.mark.parametrize("kind", ["dark", "saturated"])
def test_ring_bad_exposure_writes_nothing(kind, tmp_path):
    with pytest.raises(DeviceError, match=rf"colour-ring capture failed .*\(colour\): {kind}"):
        capture_scan(_ring(Fault(kind, 0, attempt=None)), tmp_path / "r")
    assert list(tmp_path.iterdir()) == []


def test_ring_default_gains_do_not_saturate():
    scan = capture(open_rig(parse_rig("[rig]\nmodality = 'color_ring'\n"))).scan
    assert scan.images.shape == (1, 90, 120, 3)
    assert np.count_nonzero(scan.images == 255) == 0


def test_ring_cli_capture(ring_truth, tmp_path):
    (tmp_path / "ring.toml").write_text(RING_TOML)
    assert (
        main(["capture", "--rig", str(tmp_path / "ring.toml"), "--out", str(tmp_path / "r")]) == 0
    )
    np.testing.assert_array_equal(read_scan(tmp_path / "r").images[0], ring_truth)


# --------------------------------------------------------------------------- rig files


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[projector]\nwidth_px = 10\n",
            r"`\[projector\]` applies to modality 'structured_light'",
        ),
        ("[rig]\nmodality = 'color_ring'\n[patterns]\nbits = 3\n", r"`\[patterns\]` applies"),
        ("[rig]\nmodality = 'structured_light'\n[ring]\ngains = [1, 1, 1]\n", r"`\[ring\]`"),
        (
            "[rig]\nmodality = 'structured_light'\n[projector]\nrefresh = 60\n",
            r"line 4: unknown key `projector.refresh` for backend 'simulated'. Valid keys: "
            "backend, height_px, latency_ms",
        ),
        (
            "[rig]\nmodality = 'structured_light'\n[projector]\nbackend = 'dlp'\n",
            "unknown projector backend 'dlp'; valid: 'simulated', 'window'",
        ),
        (
            "[rig]\nmodality = 'structured_light'\n[projector]\nbackend = 'window'\n",
            "the simulated camera sees only the simulated projector",
        ),
        (
            "[rig]\nmodality = 'structured_light'\n[sl]\nbaseline = 3.0\n",
            r"unknown key `sl.baseline` .*Valid keys: .*L_mm",
        ),
        (
            "[rig]\nmodality = 'structured_light'\n[sl]\noversample = 'many'\n",
            "`sl.oversample` must be a valid integer",
        ),
        (
            "[rig]\nmodality = 'structured_light'\n[camera]\nbackend = 'replay'\nfolder = 'x'\n"
            "[sl]\ngain = 1.0\n",
            r"`\[sl\]` sets up the simulated",
        ),
        ("[rig]\nmodality = 'structured_light'\n[patterns]\ncolor = 1\n", "`patterns.color`"),
        (
            "[rig]\nmodality = 'structured_light'\n[light]\nbackend = 'serial'\nport = 'x'\n",
            "captures without one",
        ),
        (
            "[rig]\nmodality = 'color_ring'\n[capture]\ncalibration = 'none'\n",
            "`capture.calibration` is for photometric stereo",
        ),
        (
            "[rig]\nmodality = 'color_ring'\n[scene]\nshadows = true\n",
            "unknown key `scene.shadows` for modality 'color_ring'",
        ),
        ("[rig]\nmodality = 'color_ring'\n[ring]\nradius = 3\n", "unknown key `ring.radius`"),
    ],
)
def test_bad_sl_and_ring_rig_files(text, message):
    with pytest.raises(InputError, match=message):
        parse_rig(text, source="rig.toml")


def test_rig_values_are_checked_when_building():
    with pytest.raises(InputError, match="bits"):
        open_rig(parse_rig("[rig]\nmodality = 'structured_light'\n[patterns]\nbits = 40\n"))
    with pytest.raises(InputError, match="refresh_hz"):
        open_rig(parse_rig("[rig]\nmodality = 'structured_light'\n[projector]\nrefresh_hz = 0\n"))
    with pytest.raises(InputError, match="crosstalk"):
        open_rig(
            parse_rig("[rig]\nmodality = 'color_ring'\n[ring]\ncrosstalk = 'foveon'\n")
        ).stage.frames()
