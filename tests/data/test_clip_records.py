"""Clip metadata records: one name per clip (``imitgp/clip/<name>``), older files still read,
and every clip kept when Rerun converts a dataset."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from imitgp.data import Dataset
from imitgp.data.format import CLIP_INDEX_RECORD, CLIP_RECORD, DATASET_RECORD
from imitgp.data.reader import DatasetWarning
from tests.conftest import write_clips

CLIPS = ["c0", "c1", "c2"]


def _metadata_names(path: Path) -> list[str]:
    with open(path, "rb") as f:
        return [record.name for record in make_reader(f).iter_metadata()]


def write_old_style(source: Path, target: Path, *, index: bool = True, chunk_size: int = 1 << 20) -> None:
    """Rewrite a dataset as imitgp wrote it before clip records had their own names: every
    per-clip record named ``imitgp/clip``, each written after its clip's messages (as the
    writer did), the clip index last unless ``index`` is False."""
    with open(source, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        records = list(reader.iter_metadata())
        messages = list(reader.iter_messages())
    header = [r for r in records if r.name == DATASET_RECORD]
    clips = sorted((r for r in records if r.name.startswith(CLIP_RECORD + "/")),
                   key=lambda r: int(r.metadata["end_ns"]))
    assert len(clips) == len(CLIPS)
    with open(target, "wb") as out:
        writer = Writer(out, chunk_size=chunk_size)
        writer.start(profile="ros2", library="imitgp 0.1 (old clip record names)")
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], c.metadata)
                    for cid, c in summary.channels.items()}
        for record in header:
            writer.add_metadata(record.name, record.metadata)
        pending = list(clips)
        for _, channel, message in messages:
            while pending and int(pending[0].metadata["end_ns"]) <= message.log_time:
                writer.add_metadata(CLIP_RECORD, pending.pop(0).metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        for record in pending:
            writer.add_metadata(CLIP_RECORD, record.metadata)
        if index:
            writer.add_metadata(CLIP_INDEX_RECORD, next(r.metadata for r in records if r.name == CLIP_INDEX_RECORD))
        writer.finish()


def test_each_clip_record_has_its_own_name(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=3, frames=4)
    assert _metadata_names(path) == [DATASET_RECORD, "imitgp/clip/c0", "imitgp/clip/c1", "imitgp/clip/c2",
                                     CLIP_INDEX_RECORD]
    with open(path, "rb") as f:
        by_name = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    assert by_name["imitgp/clip/c1"]["name"] == "c1"
    with Dataset.open(path) as ds:
        assert [c.name for c in ds.clips] == CLIPS


@pytest.mark.parametrize("index", [True, False], ids=["with-index", "without-index"])
def test_files_with_the_old_shared_clip_record_name_are_read(tmp_path, index):
    new = tmp_path / "new.mcap"
    truth = write_clips(new, clips=3, frames=4)
    old = tmp_path / "old.mcap"
    write_old_style(new, old, index=index)
    names = _metadata_names(old)
    assert names.count(CLIP_RECORD) == 3 and (CLIP_INDEX_RECORD in names) == index
    with Dataset.open(new) as a, Dataset.open(old) as b:
        assert b.clips == a.clips
        assert [c.name for c in b.clips] == CLIPS
        assert b.format_version == 1 and not b.warnings
        assert (b.clip("c2").frames == truth["frames"]["c2"]).all()


def test_a_cut_short_old_style_file_recovers_its_clips_from_the_shared_name(tmp_path):
    new = tmp_path / "new.mcap"
    write_clips(new, clips=3, frames=20, chunk_size=32 * 1024)
    old = tmp_path / "old.mcap"
    write_old_style(new, old, chunk_size=32 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(old.read_bytes()[: int(old.stat().st_size * 0.8)])
    with pytest.warns(DatasetWarning, match="cut short"):
        ds = Dataset.open(cut)
    with ds:
        assert ds.recovered
        kept = [c.name for c in ds.clips]
        assert kept and kept == CLIPS[: len(kept)]


def test_a_cut_short_new_style_file_recovers_its_clips_from_their_own_names(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=3, frames=20, chunk_size=32 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.8)])
    with pytest.warns(DatasetWarning, match="cut short"):
        ds = Dataset.open(cut)
    with ds:
        assert ds.recovered
        kept = [c.name for c in ds.clips]
        assert kept and kept == CLIPS[: len(kept)]


def _rerun_cli() -> Path:
    rerun = Path(sys.executable).parent / "rerun"
    if not rerun.exists():
        pytest.skip(f"no rerun executable beside {sys.executable} (pip install rerun-sdk)")
    return rerun


def test_rerun_mcap_convert_keeps_every_clip_and_the_image_and_command_streams(tmp_path):
    from rerun.chunk import RrdReader

    path = tmp_path / "d.mcap"
    write_clips(path, clips=3, frames=4)
    rrd = tmp_path / "d.rrd"
    result = subprocess.run([str(_rerun_cli()), "mcap", "convert", str(path), "-o", str(rrd)],
                            check=False, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "appears in multiple MCAP metadata records" not in result.stderr

    clips: dict[str, dict[str, str]] = {}
    rows: dict[str, int] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/__mcap_metadata":
            for column in batch.schema.names:
                if column.startswith(CLIP_RECORD + "/"):
                    for pairs in batch.column(column).to_pylist():  # one row: a list of key/value pairs
                        clips[column] = {p["first"]: p["second"] for p in pairs[0]}
        elif not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert sorted(clips) == [f"imitgp/clip/{name}" for name in CLIPS]
    with Dataset.open(path) as ds:
        for info in ds.clips:
            assert clips[f"imitgp/clip/{info.name}"] == info.to_metadata()
    assert rows["/camera/image_raw"] == 12
    assert rows["/cmd_vel"] == 12
