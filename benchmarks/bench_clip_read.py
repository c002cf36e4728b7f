"""Benchmark: one 2.5 s clip out of a 5-minute 10 Hz 320x160 dataset.

Reads the same clip three ways in one run and prints medians and ratios:

- ``Dataset.open`` + ``Dataset.clip`` (imitgp's indexed reader, commands aligned);
- the raw ``mcap`` library: ``make_reader(...).iter_decoded_messages`` over the
  clip's time range, frames turned into numpy arrays (the floor to compare with);
- a full scan: every message of the file decoded.

Goal (issue 2): ``Dataset.clip`` within 2x of raw, and at least 20x faster than a
full scan. Run: ``python benchmarks/bench_clip_read.py [--minutes 5] [--repeat 7]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from imitgp.data import Camera, Dataset, DatasetWriter

PERIOD_NS = 100_000_000  # 10 Hz
CLIP_NS = 2_500_000_000


def make_file(path: Path, minutes: float) -> int:
    """A file like a real recording: textured frames with sensor noise, commands at 10 Hz."""
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (160, 640), dtype=np.uint8)
    frames = int(minutes * 60 * 10)
    camera = Camera.from_hfov(320, 160, 100.0)
    with DatasetWriter(path, camera=camera, source="benchmark") as writer:
        for i in range(frames):
            t = 1_000_000_000 + i * PERIOD_NS
            shift = i % 320
            noise = rng.integers(0, 8, (160, 320), dtype=np.uint8)
            writer.add_command(t - 5_000_000, 0.3, 0.2 * np.sin(i / 30))
            writer.add_frame(t, base[:, shift:shift + 320] // 2 + noise)
        clip_frames = CLIP_NS // PERIOD_NS
        for k in range(frames // clip_frames):
            start = 1_000_000_000 + k * CLIP_NS
            writer.add_clip(f"clip-{k:03d}", start, start + CLIP_NS)
    return frames


def read_clip_imitgp(path: Path, name: str) -> int:
    with Dataset.open(path) as ds:
        clip = ds.clip(name)
    return len(clip)


def read_clip_raw(path: Path, start: int, end: int) -> int:
    frames = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/camera/image_raw", "/cmd_vel"], starting_at=start, ending_before=end
        ):
            if channel.topic == "/camera/image_raw":
                frames.append(np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width))
    return len(np.stack(frames))


def full_scan(path: Path) -> int:
    count = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _ in reader.iter_decoded_messages():
            count += 1
    return count


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.mcap"
        t0 = time.perf_counter()
        frames = make_file(path, args.minutes)
        print(f"file: {frames} frames 320x160 at 10 Hz, {path.stat().st_size / 1e6:.1f} MB, "
              f"written in {time.perf_counter() - t0:.1f} s")
        with Dataset.open(path) as ds:
            info = ds.clips[len(ds.clips) // 2]
            opened = ds.bytes_read
            ds.clip(info.name)
            print(f"clip {info.name}: {info.frames} frames; open read {opened / 1e3:.1f} kB, the clip "
                  f"{(ds.bytes_read - opened) / 1e6:.2f} MB of {path.stat().st_size / 1e6:.1f} MB "
                  f"({ds.chunks_overlapping(info.start_ns, info.end_ns)} of {ds.chunk_count} chunks)")
        assert read_clip_imitgp(path, info.name) == read_clip_raw(path, info.start_ns, info.end_ns)
        t_imitgp = median_time(lambda: read_clip_imitgp(path, info.name), args.repeat)
        t_raw = median_time(lambda: read_clip_raw(path, info.start_ns, info.end_ns), args.repeat)
        t_scan = median_time(lambda: full_scan(path), max(1, args.repeat // 3))
    print(f"Dataset.open + clip : {t_imitgp * 1e3:8.2f} ms")
    print(f"raw mcap time range : {t_raw * 1e3:8.2f} ms")
    print(f"full scan           : {t_scan * 1e3:8.2f} ms")
    print(f"ratio imitgp / raw  : {t_imitgp / t_raw:6.2f}   (goal <= 2)")
    print(f"ratio scan / imitgp : {t_scan / t_imitgp:6.1f}   (goal >= 20)")


if __name__ == "__main__":
    main()
