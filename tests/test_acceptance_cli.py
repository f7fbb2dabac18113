"""Acceptance tests through the exact CLI contracts (issues 2, 4, 6), on captures written by the independent
synthesizer ``tests/independent_synth.py`` (no code shared with ``radareye`` or ``sim``).

Contracts checked: ``radareye info --cfg [--json]``, ``radareye replay-stats``, ``radareye track --source replay
--adc DIR/capture.bin --cfg DIR/capture.cfg --radar-height H [--container-radius R] [--tracker T] [--output
CSV]`` (header ``frame,time_s,level_cm``, one row per frame in order, empty level only without an estimate),
robustness to other waveforms (I first, 2 TX x 16 loops, the real 3-TX TDM fixture cfgs, another slope, other
heights, a lateral offset), a partial last frame, corrupt cfgs, and ``radareye simulate`` -> ``radareye track``
without ``--radar-height``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests import independent_synth as synth
from tests.conftest import fixture_path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CFG = REPO / "radareye" / "data" / "iwr6843_level.cfg"
C = synth.C_LIGHT_M_PER_S


def _default_cfg_text() -> str:
    return DEFAULT_CFG.read_text()


def _i_first_2tx_text() -> str:
    """Default waveform with sampleSwap 0 (I first) and 2 chirps (TX0, TX2) x 16 loops."""
    t = _default_cfg_text()
    t = synth.replace_command(t, "adcbufCfg", "-1 0 0 1 1")
    t = synth.replace_command(t, "channelCfg", "15 5 0")
    t = synth.replace_command(t, "chirpCfg", "0 0 0 0 0 0 0 1")
    t = t.replace("chirpCfg 0 0 0 0 0 0 0 1\n", "chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\n", 1)
    return synth.replace_command(t, "frameCfg", "0 1 16 0 20 1 0")


def _slope100_text() -> str:
    """100 MHz/us, 256 samples at 10 Msps: 2.56 GHz sampled, 5.86 cm range bin."""
    return synth.replace_command(_default_cfg_text(), "profileCfg", "0 60 7 3 40 0 0 100 1 256 10000 0 0 158")


def _fixture_text(name: str) -> str:
    return fixture_path(f"cfg/xwr_raw_ros/{name}").read_text()


#: name -> (cfg text builder, scene, frames of a static level)
VARIANTS = {
    "default": (_default_cfg_text, synth.Scene(), 40),
    "i-first-2tx-16loops": (_i_first_2tx_text, synth.Scene(), 40),
    "ods-range-3tx-128": (lambda: _fixture_text("6843ods_range_v0.cfg"), synth.Scene(), 40),
    "aop-range-3tx-224": (lambda: _fixture_text("6843aop_range_v0.cfg"), synth.Scene(), 40),
    "aop-doppler-3tx-64": (lambda: _fixture_text("6843aop_doppler_v0.cfg"), synth.Scene(), 40),
    "slope-100": (_slope100_text, synth.Scene(), 40),
    "height-0.25": (_default_cfg_text, synth.Scene(radar_height_m=0.25, container_height_m=0.08), 40),
    "height-0.40": (_default_cfg_text, synth.Scene(radar_height_m=0.40), 40),
    "offset-2cm": (_default_cfg_text, synth.Scene(lateral_offset_m=0.02), 40),
}

STATIC_LEVEL_CM = 3.5


@pytest.fixture(scope="session")
def captures(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Lazily written static captures, one per variant (``captures[name]`` -> directory)."""

    class _Lazy(dict):
        def __missing__(self, name: str) -> Path:
            build, scene, n = VARIANTS[name]
            d = tmp_path_factory.mktemp(f"cap-{name}")
            lv = np.full(n, STATIC_LEVEL_CM)
            truth = synth.write_capture(d, build(), lv, np.zeros(n, dtype=int), scene, seed=11)
            (d / "rx_power.json").write_text(json.dumps([float(p) for p in truth.rx_power]))
            self[name] = d
            return d

    return _Lazy()


def _track(d: Path, height: float, *extra: str) -> tuple[object, np.ndarray, np.ndarray, np.ndarray]:
    r = synth.run_cli(
        "track", "--source", "replay", "--adc", str(d / "capture.bin"), "--cfg", str(d / "capture.cfg"),
        "--radar-height", f"{height}", "--output", str(d / "levels.csv"), *extra,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    header, frame, time_s, level = synth.parse_levels_csv((d / "levels.csv").read_text())
    assert header == ["frame", "time_s", "level_cm"]
    return r, frame, time_s, level


# ---------------------------------------------------------------------------------------------------------
# The synthesizer itself, against first principles (so the acceptance numbers mean something)
# ---------------------------------------------------------------------------------------------------------


def _literal_decode(raw: bytes, n_chirps: int, n_rx: int, n_k: int, i_first: bool) -> np.ndarray:
    v = np.frombuffer(raw, dtype="<i2").astype(np.float64)
    out = np.zeros((n_chirps, n_rx, n_k), dtype=np.complex128)
    p = 0
    for c in range(n_chirps):
        for m in range(n_rx):
            for k in range(0, n_k, 2):
                a0, a1, b0, b1 = v[p : p + 4]
                p += 4
                i0, i1, q0, q1 = (a0, a1, b0, b1) if i_first else (b0, b1, a0, a1)
                out[c, m, k] = i0 + 1j * q0
                out[c, m, k + 1] = i1 + 1j * q1
    return out


@pytest.mark.parametrize("swap", [0, 1])
def test_synth_point_target_peaks_at_positive_beat_bin(swap: int) -> None:
    t = synth.replace_command(_default_cfg_text(), "adcbufCfg", f"-1 0 {swap} 1 1")
    wf = synth.parse_waveform(t)
    r_m = 0.2707
    x = synth.beat_frame(wf, [synth.Scatterer(r_m, 1000.0)])
    i, q = synth.to_int16(x, 0.0, np.random.default_rng(0))
    y = _literal_decode(synth.dca1000_bytes(i, q, swap), wf.chirps_per_frame, 4, wf.num_samples, swap == 0)
    np.testing.assert_allclose(y, np.rint(x.real) + 1j * np.rint(x.imag))
    spec = np.abs(np.fft.fft(y[0, 0], 8 * wf.num_samples))
    expected_bin = r_m * 2 * wf.slope_hz_per_s * wf.num_samples / (C * wf.sample_rate_hz)
    assert abs(np.argmax(spec) / 8 - expected_bin) <= 1 / 8
    # positive angle: higher RX index sees the echo earlier -> phase falls with m at f_k
    xa = synth.beat_frame(wf, [synth.Scatterer(r_m, 1.0, math.radians(20))])
    dphi = np.angle(xa[0, 1, 0] / xa[0, 0, 0])
    assert dphi == pytest.approx(
        -2 * np.pi * wf.freqs_hz[0] * wf.wavelength_m / 2 * math.sin(math.radians(20)) / C, rel=1e-4
    )


# ---------------------------------------------------------------------------------------------------------
# radareye info / replay-stats
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_info_json_matches_own_derivation(name: str, tmp_path: Path) -> None:
    text = VARIANTS[name][0]()
    wf = synth.parse_waveform(text)
    p = tmp_path / f"{name}.cfg"
    p.write_text(text)
    r = synth.run_cli("info", "--cfg", str(p), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["num_adc_samples"] == wf.num_samples
    assert info["chirps_per_frame"] == wf.chirps_per_frame
    assert info["rx_channels"] == list(wf.rx_channels)
    assert info["tx_order"] == list(wf.tx_per_chirp)
    assert info["iq_order"] == ("IQ" if wf.sample_swap == 0 else "QI")
    assert info["bytes_per_frame"] == wf.frame_bytes
    assert info["range_resolution_m"] == pytest.approx(wf.range_bin_m, rel=1e-6)
    assert info["frame_period_s"] == pytest.approx(wf.period_s)
    assert info["sampled_freq_first_hz"] == pytest.approx(wf.freqs_hz[0], abs=1.0)
    r2 = synth.run_cli("info", "--cfg", str(p))
    assert r2.returncode == 0 and "range resolution" in r2.stdout


def test_replay_stats_counts_frames_and_power(captures: dict[str, Path]) -> None:
    d = captures["i-first-2tx-16loops"]
    r = synth.run_cli("replay-stats", "--adc", str(d / "capture.bin"), "--cfg", str(d / "capture.cfg"), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["frames"] == VARIANTS["i-first-2tx-16loops"][2]
    assert out["partial_tail_bytes"] == 0 and out["frames_with_lost_bytes"] == []
    assert out["iq_order"] == "IQ"
    own_db = 10 * np.log10(json.loads((d / "rx_power.json").read_text()))
    got = [out["rx_power_db"][f"RX{m}"] for m in range(4)]
    np.testing.assert_allclose(got, own_db, atol=0.01)


# ---------------------------------------------------------------------------------------------------------
# radareye track: the CSV contract
# ---------------------------------------------------------------------------------------------------------


def test_track_csv_contract_stdout_and_file(captures: dict[str, Path]) -> None:
    d = captures["default"]
    n = VARIANTS["default"][2]
    r, frame, time_s, level = _track(d, 0.30, "--container-radius", "0.04", "--tracker", "physics")
    np.testing.assert_array_equal(frame, np.arange(n))
    np.testing.assert_allclose(time_s, np.arange(n) * 0.020, atol=1e-6)
    assert np.isfinite(level).all(), "clean capture: every frame has an estimate"
    assert r.stdout == ""  # CSV went to --output, progress to stderr only
    r2 = synth.run_cli("track", "--source", "replay", "--adc", str(d / "capture.bin"), "--cfg",
                       str(d / "capture.cfg"), "--radar-height", "0.3")  # fmt: skip
    assert r2.returncode == 0, r2.stderr
    assert r2.stdout.splitlines()[0] == "frame,time_s,level_cm"
    assert r2.stdout == (d / "levels.csv").read_text().replace("\r\n", "\n")


# ---------------------------------------------------------------------------------------------------------
# Robustness: other waveforms and mounts (default tracker, exact contract)
# ---------------------------------------------------------------------------------------------------------


#: measured median |error| [cm] on a 3.5 cm static level (physics, exact contract) is far below these bounds
#: for every variant; see the report for the numbers. Bounds scale with the variant's range bin.
@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_track_static_level_on_variant(name: str, captures: dict[str, Path]) -> None:
    d = captures[name]
    scene = VARIANTS[name][1]
    wf = synth.parse_waveform((d / "capture.cfg").read_text())
    _, frame, time_s, level = _track(d, scene.radar_height_m, "--container-radius", f"{scene.container_radius_m}")
    np.testing.assert_array_equal(frame, np.arange(VARIANTS[name][2]))
    np.testing.assert_allclose(time_s, frame * wf.period_s, atol=2e-6)
    err = np.abs(level - STATIC_LEVEL_CM)
    print(f"{name}: median {np.nanmedian(err):.3f} cm p95 {np.nanpercentile(err, 95):.3f} cm")
    assert np.isfinite(level).all()
    bound_cm = max(0.5, 0.15 * wf.range_bin_m * 100)
    assert np.median(err) < bound_cm


def test_wrong_iq_order_override_breaks_the_level(captures: dict[str, Path]) -> None:
    """Control: the I-first capture read as Q first (mirrored spectrum) must not give the right level, so the
    variant test above really depends on honouring the cfg's sampleSwap."""
    d = captures["i-first-2tx-16loops"]
    _, _, _, level = _track(d, 0.30, "--iq-order", "QI")
    assert not (np.nanmedian(np.abs(level - STATIC_LEVEL_CM)) < 1.0)


# ---------------------------------------------------------------------------------------------------------
# Partial and corrupt inputs
# ---------------------------------------------------------------------------------------------------------


def test_partial_last_frame_is_reported_and_whole_frames_kept(tmp_path: Path) -> None:
    n, tail = 12, 5000
    lv = np.full(n, STATIC_LEVEL_CM)
    synth.write_capture(tmp_path, _default_cfg_text(), lv, np.zeros(n, dtype=int), synth.Scene(), 5, tail)
    r = synth.run_cli("replay-stats", "--adc", str(tmp_path / "capture.bin"), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["frames"] == n and out["partial_tail_bytes"] == tail
    assert str(tail) in r.stderr
    r2, frame, _, level = _track(tmp_path, 0.30)
    np.testing.assert_array_equal(frame, np.arange(n))
    assert str(tail) in r2.stderr  # the left-over bytes are reported by track too
    assert np.isfinite(level).all()


def test_dead_and_lost_frames_give_empty_levels_in_place(tmp_path: Path) -> None:
    """A zero-filled frame in the .bin (frame 9) and a frame flagged in frames.csv as having lost bytes
    (frame 17, the ``radareye record`` layout) give empty levels in their own rows; nothing is shifted."""
    n = 30
    wf = synth.parse_waveform(_default_cfg_text())
    lv = np.full(n, STATIC_LEVEL_CM)
    synth.write_capture(tmp_path, _default_cfg_text(), lv, np.zeros(n, dtype=int), synth.Scene(), 6)
    with open(tmp_path / "capture.bin", "r+b") as fh:
        fh.seek(9 * wf.frame_bytes)
        fh.write(bytes(wf.frame_bytes))
    rows = ["frame,host_time_s,lost_bytes"] + [f"{k},{100.0 + 0.02 * k:.6f},{1456 if k == 17 else 0}" for k in range(n)]
    (tmp_path / "frames.csv").write_text("\n".join(rows) + "\n")
    _, frame, _, level = _track(tmp_path, 0.30)
    np.testing.assert_array_equal(frame, np.arange(n))
    empty = np.flatnonzero(~np.isfinite(level))
    assert list(empty) == [9, 17]
    assert np.median(np.abs(level[np.isfinite(level)] - STATIC_LEVEL_CM)) < 0.5


CORRUPTIONS = {
    "profile-13-args": ("profileCfg", "0 60 7 2 22.6 0 0 176 1 256 12500 0 0"),
    "not-a-number": ("profileCfg", "0 60 7 2 22.6 0 0 1x76 1 256 12500 0 0 158"),
    "start-freq-out-of-band": ("profileCfg", "0 70 7 2 22.6 0 0 176 1 256 12500 0 0 158"),
    "chirp-enables-disabled-tx": ("chirpCfg", "0 0 0 0 0 0 0 2"),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_corrupt_cfg_gives_one_line_error(name: str, tmp_path: Path, captures: dict[str, Path]) -> None:
    cmd, args = CORRUPTIONS[name]
    text = synth.replace_command(_default_cfg_text(), cmd, args)
    line_no = next(n for n, line in enumerate(text.splitlines(), 1) if line.split()[:1] == [cmd])
    bad = tmp_path / "capture.cfg"
    bad.write_text(text)
    src = captures["default"] / "capture.bin"
    for argv in (
        ("info", "--cfg", str(bad)),
        ("replay-stats", "--adc", str(src), "--cfg", str(bad)),
        ("track", "--source", "replay", "--adc", str(src), "--cfg", str(bad), "--radar-height", "0.3"),
    ):
        r = synth.run_cli(*argv)
        assert r.returncode != 0, argv
        assert "Traceback" not in r.stderr, r.stderr
        lines = [s for s in r.stderr.splitlines() if s.strip()]
        assert len(lines) == 1, r.stderr
        assert f"{bad}:{line_no}" in lines[0], lines[0]
        assert r.stdout == ""


def test_track_without_height_or_scene_json_is_a_clear_error(captures: dict[str, Path]) -> None:
    d = captures["default"]
    r = synth.run_cli("track", "--source", "replay", "--adc", str(d / "capture.bin"), "--cfg", str(d / "capture.cfg"))
    assert r.returncode != 0
    assert "--radar-height" in r.stderr and "Traceback" not in r.stderr
    assert "frame,time_s" not in r.stdout


def test_empty_capture_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "capture.cfg").write_text(_default_cfg_text())
    (tmp_path / "capture.bin").write_bytes(b"")
    r = synth.run_cli("track", "--adc", str(tmp_path / "capture.bin"), "--radar-height", "0.3")
    assert r.returncode != 0 and "Traceback" not in r.stderr and "capture.bin" in r.stderr


# ---------------------------------------------------------------------------------------------------------
# radareye simulate -> radareye track (scene.json supplies the mount)
# ---------------------------------------------------------------------------------------------------------


def test_simulate_then_track_without_radar_height(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    r = synth.run_cli(
        "simulate", "--scenario", "pour-basic-v1", "--frames", "60", "--seed", "3", "--out", str(out), "-q"
    )
    if r.returncode != 0 and "simulate" in r.stderr and "invalid choice" in r.stderr:
        pytest.skip("radareye simulate does not exist yet")
    assert r.returncode == 0, r.stderr
    for f in ("capture.cfg", "capture.bin", "truth.csv", "scene.json"):
        assert (out / f).exists(), f
    assert "radar_height_m" in json.loads((out / "scene.json").read_text())
    r2 = synth.run_cli("track", "--source", "replay", "--adc", str(out / "capture.bin"), "--cfg",
                       str(out / "capture.cfg"), "--output", str(out / "levels.csv"), "-q")  # fmt: skip
    assert r2.returncode == 0, r2.stderr
    header, frame, _, level = synth.parse_levels_csv((out / "levels.csv").read_text())
    assert header == ["frame", "time_s", "level_cm"]
    np.testing.assert_array_equal(frame, np.arange(60))
    import csv

    with open(out / "truth.csv", newline="") as fh:
        truth = np.array([float(row["level_cm"]) for row in csv.DictReader(fh)])
    err = np.abs(level - truth)
    print(f"simulate->track: median {np.nanmedian(err):.3f} cm")
    assert np.nanmedian(err) < 1.0


# ---------------------------------------------------------------------------------------------------------
# Real device files through the CLI
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,feature",
    [("profile_advanced_subframe.cfg", "advanced frame"), ("profile_2d_bpm.cfg", "BPM")],
)
def test_track_unsupported_real_cfg_is_a_clear_error(name: str, feature: str, captures: dict[str, Path]) -> None:
    cfg = fixture_path(f"cfg/ti_sdk_3_5_xwr68xx/{name}")
    d = captures["default"]
    r = synth.run_cli("track", "--adc", str(d / "capture.bin"), "--cfg", str(cfg), "--radar-height", "0.3")
    assert r.returncode != 0
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert name in lines[0] and feature in lines[0], lines[0]


def test_replay_stats_on_the_real_fixture_frame(tmp_path: Path) -> None:
    """The real mmWave Studio frame (1 frame x 64 loops x 3 TX x 4 RX x 256 samples, I first, fixtures README)
    with a cfg stating that layout: one whole frame, and per-RX power equal to a literal decode of the bytes."""
    raw = fixture_path("raw_adc/iwr6843_dca1000_adc_data_Raw_0.bin")
    text = fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_3d.cfg").read_text()
    text = synth.replace_command(text, "frameCfg", "0 2 64 0 100 1 0")
    text = synth.replace_command(text, "adcbufCfg", "-1 0 0 1 1")
    cfg = tmp_path / "capture.cfg"
    cfg.write_text(text)
    r = synth.run_cli("replay-stats", "--adc", str(raw), "--cfg", str(cfg), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["frames"] == 1 and out["partial_tail_bytes"] == 0 and out["iq_order"] == "IQ"
    v = np.frombuffer(raw.read_bytes(), dtype="<i2").astype(np.float64).reshape(192, 4, 128, 4)
    power = np.mean(v[..., 0] ** 2 + v[..., 1] ** 2 + v[..., 2] ** 2 + v[..., 3] ** 2, axis=(0, 2)) / 2.0
    got = [out["rx_power_db"][f"RX{m}"] for m in range(4)]
    np.testing.assert_allclose(got, 10 * np.log10(power), atol=0.01)


# ---------------------------------------------------------------------------------------------------------
# Other file layouts of the same capture (written here from iwr6843.md, not by the project's encoder)
# ---------------------------------------------------------------------------------------------------------


def _iiqq_to_iqiq(raw: bytes) -> bytes:
    """2-lane IIQQ (I first) -> IQIQ, as the DCA1000 CLI's reorder writes it."""
    v = np.frombuffer(raw, dtype="<i2").reshape(-1, 4)  # I(n) I(n+1) Q(n) Q(n+1)
    out = np.empty_like(v)
    out[:, 0], out[:, 1], out[:, 2], out[:, 3] = v[:, 0], v[:, 2], v[:, 1], v[:, 3]
    return out.tobytes()


def _with_packet_headers(raw: bytes, payload: int = 1456) -> bytes:
    """Each packet stored as u32 sequence (from 1), u32 payload size, u48 byte count before it, payload."""
    out = bytearray()
    for seq, start in enumerate(range(0, len(raw), payload), start=1):
        chunk = raw[start : start + payload]
        out += seq.to_bytes(4, "little") + len(chunk).to_bytes(4, "little") + start.to_bytes(6, "little") + chunk
    return bytes(out)


@pytest.mark.parametrize("layout", ["iqiq", "packet-headers"])
def test_other_layouts_track_like_the_plain_file(layout: str, captures: dict[str, Path], tmp_path: Path) -> None:
    src = captures["i-first-2tx-16loops"]
    raw = (src / "capture.bin").read_bytes()
    (tmp_path / "capture.cfg").write_text((src / "capture.cfg").read_text())
    if layout == "iqiq":
        (tmp_path / "capture.bin").write_bytes(_iiqq_to_iqiq(raw))
        extra: tuple[str, ...] = ("--layout", "iqiq")
    else:
        (tmp_path / "capture.bin").write_bytes(_with_packet_headers(raw))
        extra = ("--packet-headers",)
    _track(src, 0.30)
    _track(tmp_path, 0.30, *extra)
    assert (tmp_path / "levels.csv").read_text() == (src / "levels.csv").read_text()
