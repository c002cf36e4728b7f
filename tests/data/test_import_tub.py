"""Donkeycar tub v2 import: the real fixture, tubs built in tmp_path, and bad inputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from imitgp.data import Camera, Dataset
from imitgp.data.importers._common import ClipPlan
from imitgp.data.importers.tub import import_tub, tub_command
from imitgp.errors import ImportSourceError

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
REAL_TUB = SHARED_DATA / "donkey_tub"


@pytest.fixture(scope="module")
def real_tub() -> Path:
    if not (REAL_TUB / "manifest.json").is_file():
        pytest.skip(f"real Donkeycar tub fixture not found at {REAL_TUB}")
    return REAL_TUB


def _catalog_records(tub: Path) -> list[dict]:
    """The kept records of a tub, read independently of the importer."""
    lines = (tub / "manifest.json").read_text().splitlines()
    last = json.loads(lines[-1])
    deleted = set(last["deleted_indexes"])
    records = []
    for name in last["paths"]:
        for line in (tub / name).read_text().splitlines():
            if line.strip():
                record = json.loads(line)
                if record["_index"] not in deleted:
                    records.append(record)
    return sorted(records, key=lambda r: (r["_timestamp_ms"], r["_index"]))


def _read_all(path: Path) -> tuple[Dataset, list]:
    ds = Dataset.open(path)
    return ds, [ds.clip(info.name) for info in ds.clips]


# -- the real tub ------------------------------------------------------------------------


def test_real_tub_reads_back_with_commands_from_the_mapping(real_tub, tmp_path):
    out = tmp_path / "tub.mcap"
    summary = import_tub(real_tub, out, max_yaw_deg=60.0, max_forward_mps=2.0)
    records = _catalog_records(real_tub)
    assert summary.frames == len(records) == summary.commands
    with Dataset.open(out) as ds:
        assert ds.frame_count == len(records)
        assert len(ds.clips) == summary.clips == 1  # one session, no pause over 0.5 s
        clip = ds.clip(ds.clips[0].name)
    assert clip.frames.shape == (len(records), 120, 160)
    assert clip.camera == Camera.from_hfov(160, 120, 120.0)
    np.testing.assert_array_equal(clip.stamps_ns, [r["_timestamp_ms"] * 1_000_000 for r in records])
    throttle = np.array([r["user/throttle"] for r in records])
    angle = np.array([r["user/angle"] for r in records])
    np.testing.assert_allclose(clip.forward_cmps, throttle * 2.0 * 100.0)
    np.testing.assert_allclose(clip.yaw_degps, -angle * 60.0, atol=1e-9)
    for k in (0, len(records) // 2, len(records) - 1):
        expected = cv2.imread(str(real_tub / "images" / records[k]["cam/image_array"]),
                              cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(clip.frames[k], expected)


def test_real_tub_clips_split_at_gaps(real_tub, tmp_path):
    records = _catalog_records(real_tub)
    gaps = np.diff([r["_timestamp_ms"] for r in records]) > 150
    summary = import_tub(real_tub, tmp_path / "tub.mcap", plan=ClipPlan(gap_s=0.15))
    assert summary.clips == 1 + int(gaps.sum()) > 1
    ds, clips = _read_all(tmp_path / "tub.mcap")
    with ds:
        assert [c.name for c in ds.clips] == [f"clip-{k:03d}" for k in range(summary.clips)]
        assert sum(len(c) for c in clips) == len(records)
        for clip in clips:
            assert np.all(np.diff(clip.stamps_ns) <= 150_000_000)


def test_real_tub_resized(real_tub, tmp_path):
    summary = import_tub(real_tub, tmp_path / "tub.mcap", size=(80, 40), hfov_deg=100.0,
                         plan=ClipPlan(seconds=5.0))
    assert summary.camera == Camera.from_hfov(160, 120, 100.0).resized(80, 40)
    assert summary.clips == 11  # 55.7 s in 5 s clips, the remainder dropped
    with Dataset.open(tmp_path / "tub.mcap") as ds:
        clip = ds.clip("clip-000")
    assert clip.frames.shape[1:] == (40, 80)
    assert math.isclose(clip.camera.hfov_deg, 100.0)


# -- tubs built here ----------------------------------------------------------------------


def _make_tub(root: Path, times_ms, *, deleted=(), angle=None, throttle=None, seed=0) -> Path:
    """A tub v2 with lossless (PNG) images so frames compare byte-exact."""
    rng = np.random.default_rng(seed)
    (root / "images").mkdir(parents=True)
    n = len(times_ms)
    angle = np.linspace(-1, 1, n) if angle is None else angle
    throttle = np.linspace(0, 0.5, n) if throttle is None else throttle
    lines = []
    for i, t in enumerate(times_ms):
        name = f"{i}_cam_image_array_.png"
        cv2.imwrite(str(root / "images" / name), rng.integers(0, 256, (12, 16, 3), dtype=np.uint8))
        lines.append(json.dumps({"_index": i, "_session_id": "s0", "_timestamp_ms": int(t),
                                 "cam/image_array": name, "user/angle": float(angle[i]),
                                 "user/mode": "user", "user/throttle": float(throttle[i])}))
    half = (n + 1) // 2
    (root / "catalog_0.catalog").write_text("\n".join(lines[:half]) + "\n")
    (root / "catalog_1.catalog").write_text("\n".join(lines[half:]) + "\n")
    manifest = [
        ["cam/image_array", "user/angle", "user/throttle", "user/mode"],
        ["image_array", "float", "float", "str"],
        {},
        {"created_at": 0.0, "sessions": {"all_full_ids": ["s0"], "last_id": 0}},
        {"paths": ["catalog_0.catalog", "catalog_1.catalog"], "current_index": n, "max_len": half,
         "deleted_indexes": list(deleted)},
    ]
    (root / "manifest.json").write_text("\n".join(json.dumps(x) for x in manifest))
    return root


def test_tub_with_gap_and_deleted_index(tmp_path):
    times = [1000 + 50 * i for i in range(6)] + [4000 + 50 * i for i in range(6)]
    tub = _make_tub(tmp_path / "tub", times, deleted=[3])
    summary = import_tub(tub, tmp_path / "out.mcap", max_yaw_deg=45.0, max_forward_mps=2.0,
                         plan=ClipPlan(gap_s=0.5, prefix="session-"))
    assert (summary.frames, summary.commands, summary.clips) == (11, 11, 2)
    ds, clips = _read_all(tmp_path / "out.mcap")
    with ds:
        assert [c.name for c in ds.clips] == ["session-000", "session-001"]
    kept = [i for i in range(12) if i != 3]
    stamps = np.concatenate([c.stamps_ns for c in clips])
    np.testing.assert_array_equal(stamps, [times[i] * 1_000_000 for i in kept])
    frames = np.concatenate([c.frames for c in clips])
    for k, i in enumerate(kept):
        expected = cv2.imread(str(tub / "images" / f"{i}_cam_image_array_.png"), cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(frames[k], expected)
    angle, throttle = np.linspace(-1, 1, 12)[kept], np.linspace(0, 0.5, 12)[kept]
    np.testing.assert_allclose(np.concatenate([c.forward_cmps for c in clips]), throttle * 200.0)
    np.testing.assert_allclose(np.concatenate([c.yaw_degps for c in clips]), -angle * 45.0,
                               atol=1e-9)


def test_invert_angle_flips_yaw(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100, 150], angle=[1.0, 1.0, -0.5, 0.0])
    import_tub(tub, tmp_path / "out.mcap", invert_angle=True)
    with Dataset.open(tmp_path / "out.mcap") as ds:
        clip = ds.clip(ds.clips[0].name)
    np.testing.assert_allclose(clip.yaw_degps, [90.0, 90.0, -45.0, 0.0])


def test_tub_command_steering_right_is_negative_yaw():
    forward, yaw = tub_command(1.0, 0.5, max_yaw_deg=90.0, max_forward_mps=2.0)
    assert forward == 1.0 and math.isclose(yaw, -math.pi / 2)
    assert tub_command(0.0, 0.0) == (0.0, 0.0)
    assert math.copysign(1.0, tub_command(0.0, 0.0)[1]) == 1.0  # no negative zero
    assert math.isclose(tub_command(-1.0, 0.0, invert_angle=True)[1], -math.pi / 2)


def test_progress_counts_frames(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    seen: list[int] = []
    import_tub(tub, tmp_path / "out.mcap", progress=seen.append)
    assert seen == [1, 2, 3]


# -- bad inputs ------------------------------------------------------------------------------


def _assert_one_line_error(match: str, call) -> ImportSourceError:
    with pytest.raises(ImportSourceError, match=match) as info:
        call()
    assert "\n" not in str(info.value)
    return info.value


def test_missing_path(tmp_path):
    _assert_one_line_error("no such folder", lambda: import_tub(tmp_path / "nope", tmp_path / "o.mcap"))


def test_folder_without_manifest(tmp_path):
    _assert_one_line_error("no manifest.json", lambda: import_tub(tmp_path, tmp_path / "o.mcap"))


def test_tub_v1_is_named(tmp_path):
    (tmp_path / "meta.json").write_text("{}")
    _assert_one_line_error("tub v1", lambda: import_tub(tmp_path, tmp_path / "o.mcap"))


def test_corrupt_catalog_line_names_file_and_line(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100, 150])
    catalog = tub / "catalog_1.catalog"
    lines = catalog.read_text().splitlines()
    lines[1] = lines[1][:40]  # cut short, as after a crash
    catalog.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    err = _assert_one_line_error("not valid JSON", lambda: import_tub(tub, out))
    assert f"{catalog}: line 2" in str(err)
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_record_missing_key(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    catalog = tub / "catalog_0.catalog"
    first, *rest = catalog.read_text().splitlines()
    record = json.loads(first)
    del record["user/throttle"]
    catalog.write_text("\n".join([json.dumps(record), *rest]) + "\n")
    err = _assert_one_line_error("lacks 'user/throttle'", lambda: import_tub(tub, tmp_path / "o.mcap"))
    assert "line 1" in str(err)


def test_bad_value_in_record(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    catalog = tub / "catalog_0.catalog"
    catalog.write_text(catalog.read_text().replace('"user/angle": -1.0', '"user/angle": "left"'))
    _assert_one_line_error("'user/angle' is 'left', not a finite number",
                           lambda: import_tub(tub, tmp_path / "o.mcap"))


def test_missing_image_file(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    (tub / "images" / "1_cam_image_array_.png").unlink()
    err = _assert_one_line_error("image file .* is missing", lambda: import_tub(tub, tmp_path / "o.mcap"))
    assert "catalog_0.catalog: line 2" in str(err)


def test_a_damaged_image_is_skipped_with_a_warning(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100, 150])
    (tub / "images" / "2_cam_image_array_.png").write_bytes(b"not an image")
    ok, jpeg = cv2.imencode(".jpg", np.full((12, 16, 3), 99, np.uint8))
    (tub / "images" / "3_cam_image_array_.png").write_bytes(jpeg.tobytes()[:-40])  # cut short: no end marker
    out = tmp_path / "o.mcap"
    with pytest.warns(UserWarning, match=r"2 damaged image\(s\) skipped \(first: 2_cam_image_array_.png does not "
                                         r"decode\)"):
        summary = import_tub(tub, out)
    assert summary.frames == 2 and summary.commands == 4


def test_no_decodable_image_is_an_error(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50])
    for k in (0, 1):
        (tub / "images" / f"{k}_cam_image_array_.png").write_bytes(b"not an image")
    out = tmp_path / "o.mcap"
    _assert_one_line_error("no image of the tub decodes", lambda: import_tub(tub, out))
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_missing_catalog(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    (tub / "catalog_1.catalog").unlink()
    _assert_one_line_error("catalog_1.catalog is missing", lambda: import_tub(tub, tmp_path / "o.mcap"))


def test_corrupt_manifest(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    (tub / "manifest.json").write_text('["cam/image_array"]\n{oops\n')
    _assert_one_line_error(r"manifest.json: line 2 is not valid JSON",
                           lambda: import_tub(tub, tmp_path / "o.mcap"))


def test_bad_options(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    _assert_one_line_error("max_yaw_deg", lambda: import_tub(tub, tmp_path / "o.mcap", max_yaw_deg=0))
    _assert_one_line_error("hfov_deg", lambda: import_tub(tub, tmp_path / "o.mcap", hfov_deg=180))


def test_png_storage_reads_back_the_same_frames(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    import_tub(tub, tmp_path / "raw.mcap")
    import_tub(tub, tmp_path / "png.mcap", image_format="png")
    with Dataset.open(tmp_path / "raw.mcap") as raw, Dataset.open(tmp_path / "png.mcap") as png:
        assert png.image_topic == "/camera/image_raw/compressed"
        np.testing.assert_array_equal(raw.clip("seg-000").frames, png.clip("seg-000").frames)


def test_default_clips_are_named_segments_and_their_pieces(real_tub, tmp_path):
    records = _catalog_records(real_tub)
    times = np.array([r["_timestamp_ms"] for r in records])
    gap_ms = 120  # the real tub's longest pause is ~0.1 s: a 0.12 s gap splits it in a few places
    expected_segments = 1 + int((np.diff(times) > gap_ms).sum())
    import_tub(real_tub, tmp_path / "seg.mcap", plan=ClipPlan(gap_s=gap_ms / 1000, prefix="seg-", segments=True))
    with Dataset.open(tmp_path / "seg.mcap") as ds:
        assert [c.name for c in ds.clips] == [f"seg-{k:03d}" for k in range(expected_segments)]
    import_tub(real_tub, tmp_path / "pieces.mcap",
               plan=ClipPlan(seconds=2.5, gap_s=gap_ms / 1000, prefix="seg-", segments=True))
    with Dataset.open(tmp_path / "pieces.mcap") as ds:
        names = [c.name for c in ds.clips]
        assert all(n.split("/")[0] in {f"seg-{k:03d}" for k in range(expected_segments)} for n in names)
        assert names[0] == "seg-000/000" and len(names) == len(set(names))
        # numbering restarts in every segment
        assert sorted({n.split("/")[1] for n in names})[0] == "000"


def test_the_command_mapping_is_stored_and_shown(tmp_path):
    tub = _make_tub(tmp_path / "tub", [0, 50, 100])
    import_tub(tub, tmp_path / "t.mcap", max_yaw_deg=60.0, invert_angle=True)
    with Dataset.open(tmp_path / "t.mcap") as ds:
        assert ds.mapping["importer"] == "donkeycar-tub"
        assert ds.mapping["max_yaw_deg"] == 60.0 and ds.mapping["invert_angle"] is True
        assert ds.mapping["yaw_radps"].startswith("+user/angle")
        from imitgp.data.info import describe

        assert describe(ds)["mapping"] == ds.mapping
