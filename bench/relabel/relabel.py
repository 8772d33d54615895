#!/usr/bin/env python3
"""The read-decode-write of `unbolt relabel` in Python, timed: the other side of
`unbolt bench relabel --python`.

Reads every MCAP episode log under --logs with the `mcap` package (indexed reader, chunk CRCs
checked), decodes every message's JSON, applies the backward-correction rules of
relabel/src/extract.rs (ported below, row for row), decodes the frames (base64, then PNG with
Pillow) and writes the rows into a fresh pool with pyarrow: vision and force Parquet files in
the dataset's schema (PNG re-encoded), a provenance Parquet file, a manifest and pool.json,
each written atomically. It does that --repeats times, each into a new pool, and writes the
timings and row counts as JSON in the fields `unbolt bench relabel` reads (see README.md
beside this file).

    .venv/bin/python bench/relabel/relabel.py --logs runs/ --out bench/relabel/results.json
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import io
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import mcap
import numpy as np
import PIL
import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader
from PIL import Image

# relabel/src/extract.rs `RelabelConfig::default()` and datasets' `SplitFractions::default()`.
DEFAULT_CONFIRMED_RATE = 0.25
SPLITS = (0.8, 0.1, 0.1)
# runtime/src/episode/log.rs: simulated time 0 as an MCAP log time, the metadata record.
SIM_EPOCH_NS = 1_767_225_600_000_000_000
METADATA_NAME = "unbolt"
# datasets/src/depth.rs `DEPTH_UNIT_M`.
DEPTH_UNIT_M = 1e-4
# relabel/src/pool.rs.
ROWS_PER_FILE = 512
POOL_FILE = "pool.json"
# datasets/src/labels.rs: 1.5 mm, 2°.
ALIGNED_LATERAL_M = 0.0015
ALIGNED_TILT_RAD = 2.0 * math.pi / 180.0
# `ScrewClass::ALL` order: name, sleeve, yaw period.
CLASSES = (
    ("hex", "hex_socket_13", math.pi / 3.0),
    ("flange_hex", "hex_socket_10", math.pi / 3.0),
    ("socket_cap", "hex_bit_5", math.pi / 3.0),
    ("torx_button", "torx_t30", math.pi / 3.0),
    ("phillips_pan", "phillips_ph3", math.pi / 2.0),
    ("slotted_cheese", "slot_bit", math.pi),
)
RUST_LEVELS = ("none", "surface", "severe")
MASK64 = (1 << 64) - 1


class LogError(Exception):
    """A log that cannot be read, or a message that is not what its schema says."""


# --- store/src/seed.rs ----------------------------------------------------------------------


def mix64(a: int, b: int) -> int:
    z = (a + b * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def of_text(seed: int, text: str) -> int:
    return int(hashlib.sha256(f"{seed}:{text}".encode()).hexdigest()[:16], 16)


def unit_f64(h: int) -> float:
    return (h >> 11) * (1.0 / (1 << 53))


def draw_key(metadata: dict) -> str:
    # relabel/src/extract.rs `draw_key`: the metadata without the producer stamp.
    text = "".join(
        f"{k}={v}\n"
        for k, v in sorted(metadata.items())
        if k not in ("producer", "commit", "version")
    )
    return hashlib.sha256(text.encode()).hexdigest()


def split_of(key: str, sequence: int) -> str:
    # datasets/src/distribution.rs `Split::assign`.
    u = unit_f64(mix64(of_text(0x0073_706C_6974, key) ^ 0x5151_7A7A_0000_0001, sequence))
    if u < SPLITS[0]:
        return "train"
    if u < SPLITS[0] + SPLITS[1]:
        return "val"
    return "test"


# --- runtime/src/episode/log.rs `read_episode` ------------------------------------------------


@dataclass
class Message:
    topic: str
    sequence: int
    sim_ns: int
    data: dict


def read_episode(path: Path, raw: bytes) -> tuple[dict, list[Message]]:
    """Metadata and messages of one log, in log-time order (file order among equal times)."""
    try:
        reader = make_reader(io.BytesIO(raw), validate_crcs=True)
        metadata = {}
        for record in reader.iter_metadata():
            if record.name == METADATA_NAME:
                metadata = dict(record.metadata)
        messages = []
        last: dict[int, int] = {}
        for schema, channel, m in reader.iter_messages(log_time_order=False):
            if schema is None or schema.encoding != "jsonschema":
                raise LogError(f"channel {channel.topic} has no JSON schema")
            if m.sequence != last.get(channel.id, 0) + 1:
                raise LogError(
                    f"channel {channel.topic}: sequence {m.sequence} after "
                    f"{last.get(channel.id, 0)}"
                )
            last[channel.id] = m.sequence
            if m.log_time < SIM_EPOCH_NS or m.publish_time != m.log_time:
                raise LogError(
                    f"channel {channel.topic} message {m.sequence}: log time {m.log_time} / "
                    f"publish time {m.publish_time}"
                )
            try:
                data = json.loads(m.data)
            except ValueError as e:
                raise LogError(f"channel {channel.topic} message {m.sequence}: not JSON: {e}")
            messages.append(Message(channel.topic, m.sequence, m.log_time - SIM_EPOCH_NS, data))
    except LogError as e:
        raise LogError(f"{path}: {e}") from None
    except Exception as e:  # the mcap package's own errors: truncated, bad CRC, bad record
        raise LogError(f"{path}: not a readable MCAP episode log: {e}") from None
    messages.sort(key=lambda m: m.sim_ns)  # stable, as the Rust reader's sort
    return metadata, messages


# --- relabel/src/extract.rs -----------------------------------------------------------------


class Bad:
    """Errors naming the file, the message and what was wrong."""

    def __init__(self, path: Path):
        self.path = path

    def __call__(self, m: Message, reason: str) -> LogError:
        return LogError(f"{self.path}: {m.topic} message {m.sequence}: {reason}")

    def field(self, m: Message, key: str):
        if key not in m.data:
            raise self(m, f"no `{key}`")
        return m.data[key]

    def number(self, m: Message, v, what: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self(m, f"`{what}` is not a number")
        return float(v)

    def four(self, m: Message, v, what: str) -> list[float]:
        if not isinstance(v, list) or len(v) != 4:
            raise self(m, f"`{what}` is not 4 numbers")
        return [self.number(m, x, what) for x in v]

    def count(self, m: Message, key: str) -> int:
        v = self.field(m, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise self(m, f"`{key}` is not a count")
        return v

    def argmax(self, m: Message, key: str) -> int:
        probs = self.field(m, key)
        if not isinstance(probs, list):
            raise self(m, f"`{key}` is not an array")
        best, best_p = 0, -math.inf
        for i, p in enumerate(probs):
            p = self.number(m, p, key)
            if p > best_p:
                best, best_p = i, p
        return best

    def png(self, m: Message, what: str) -> Image.Image:
        text = self.field(m, "data")
        try:
            raw = base64.b64decode(text if isinstance(text, str) else "", validate=True)
        except ValueError as e:
            raise self(m, f"data is not base64: {e}")
        try:
            img = Image.open(io.BytesIO(raw), formats=["PNG"])
            img.load()
        except Exception as e:
            raise self(m, f"{what} is not a PNG: {e}")
        return img


def has_symbol(m: Message, symbol: str) -> bool:
    s = m.data.get("symbols")
    return isinstance(s, list) and symbol in s


def yaw_modulo(yaw: float, period: float) -> float:
    # Rust's `rem_euclid` for a positive period.
    r = math.fmod(yaw + period / 2.0, period)
    if r < 0.0:
        r += period
    return r - period / 2.0


def tilt(tx: float, ty: float) -> float:
    return math.acos(max(-1.0, min(1.0, math.cos(tx) * math.cos(ty))))


def provenance(bad, m, kind, sample_id, sequence, verified, rule, run, file, sha256):
    model = bad.field(m, "model")

    def text(k):
        v = model.get(k) if isinstance(model, dict) else None
        return v if isinstance(v, str) else ""

    original = json.dumps(
        {"phi": m.data.get("phi"), "symbols": m.data.get("symbols")}, separators=(",", ":")
    )
    return {
        "sample_id": sample_id,
        "kind": kind,
        "rule": rule,
        "run": run,
        "episode_file": file,
        "episode_sha256": sha256,
        "sequence": sequence,
        "log_time_ns": m.sim_ns,
        "model_family": text("family"),
        "model_version": text("version"),
        "model_sha256": text("weights_sha256"),
        "original": original,
        "verified": verified,
    }


def extract(path: Path, sha256: str, metadata: dict, messages: list[Message], rate: float):
    """Rows (vision, force, provenance) and counts per rule of one episode."""
    bad = Bad(path)
    engagements: dict[int, list[tuple[str, Message]]] = {}
    colors, depths, wrenches = {}, {}, {}
    for m in messages:
        kind = {
            "/perception/vision": "frame",
            "/perception/force": "trace",
            "/cell/insertion": "insertion",
        }.get(m.topic)
        if kind is None:
            if m.topic == "/camera/color":
                colors[m.sequence] = m
            elif m.topic == "/camera/depth":
                depths[m.sequence] = m
            elif m.topic == "/force/wrench":
                wrenches[m.sequence] = m
            continue
        engagements.setdefault(bad.count(m, "engagement"), []).append((kind, m))
    try:
        unit_m = float(metadata["depth_unit_m"])
    except (KeyError, ValueError):
        unit_m = DEPTH_UNIT_M
    run, file = path.parent.name, path.name
    key = draw_key(metadata)
    episode_seed = of_text(0x0072_656C_6162_656C, key)
    counts: dict[str, int] = {}
    vision, force, prov = [], [], []

    def count(key):
        counts[key] = counts.get(key, 0) + 1

    for number in sorted(engagements):
        events = engagements[number]
        verified = next(
            (
                i
                for i, (k, m) in enumerate(events)
                if k == "insertion"
                and m.data.get("captured") is True
                and isinstance(m.data.get("seated"), dict)
            ),
            None,
        )

        def missed_after(i, until):
            return any(
                k == "insertion" and m.data.get("captured") is False
                for k, m in events[i + 1 : until]
            )

        for i, (kind, m) in enumerate(events):
            if verified is None:
                if kind == "frame" and has_symbol(m, "target_aim") and missed_after(i, len(events)):
                    count("backtracking_unverified")
                continue
            if i >= verified:
                continue
            ins = events[verified][1]
            tool_at = bad.four(ins, bad.field(ins, "tool_offset"), "tool_offset")
            seated = bad.field(ins, "seated")
            deflection = bad.four(ins, seated.get("offset"), "seated.offset")
            z_m = bad.number(ins, seated.get("z_m"), "seated.z_m")
            arrival = [tool_at[k] + deflection[k] for k in range(4)]
            if kind == "frame":
                forced = any(k == "trace" for k, _ in events[:verified])
                if has_symbol(m, "target_aim") and missed_after(i, verified):
                    rule = "backtracking"
                elif forced or missed_after(i, verified):
                    rule = "cross_modal"
                else:
                    seq = m.data.get("color_sequence")
                    seq = seq if isinstance(seq, int) and not isinstance(seq, bool) else 0
                    if unit_f64(mix64(episode_seed, seq)) >= rate:
                        count("confirmed_skipped")
                        continue
                    rule = "confirmed"
                tool = bad.four(m, bad.field(m, "tool_offset"), "tool_offset")
                row, p = vision_row(
                    bad, m, colors, depths, unit_m, arrival, tool, z_m, rule, run, file, sha256, key
                )
                count(rule)
                vision.append(row)
                prov.append(p)
            elif kind == "trace":
                tool = bad.four(m, bad.field(m, "tool_offset"), "tool_offset")
                row, p = force_row(bad, m, wrenches, arrival, tool, run, file, sha256, key)
                count("verified_pose")
                force.append(row)
                prov.append(p)
    return vision, force, prov, counts


def vision_row(bad, m, colors, depths, unit_m, arrival, tool, z_m, rule, run, file, sha256, key):
    seq = bad.count(m, "color_sequence")
    color = colors.get(seq)
    if color is None:
        raise bad(m, f"names /camera/color {seq}, which is not in the log")
    # Any PNG colour type becomes 8-bit RGB, as `RgbImage::from_png`.
    image = bad.png(color, f"/camera/color {seq}").convert("RGB")
    depth = None
    d = m.data.get("depth_sequence")
    if isinstance(d, int) and not isinstance(d, bool):
        msg = depths.get(d)
        if msg is None:
            raise bad(m, f"names /camera/depth {d}, which is not in the log")
        depth = bad.png(msg, f"/camera/depth {d}")
        if depth.mode not in ("I;16", "I;16B", "I;16L"):
            raise bad(m, f"/camera/depth {d} is not a PNG: expected 16-bit greyscale, found {depth.mode}")
    pose = bad.field(m, "pose")
    yaw = bad.number(m, pose.get("yaw") if isinstance(pose, dict) else None, "pose.yaw")
    class_index = bad.argmax(m, "class_probs")
    if class_index >= len(CLASSES):
        class_index = 0
    class_name, sleeve, period = CLASSES[class_index]
    x, y = arrival[0] - tool[0], arrival[1] - tool[1]
    tx, ty = arrival[2] - tool[2], arrival[3] - tool[3]
    yaw = yaw_modulo(yaw, period)
    rust_index = bad.argmax(m, "rust_probs")
    if rust_index >= len(RUST_LEVELS):
        rust_index = 0
    lateral, t = math.hypot(x, y), tilt(tx, ty)
    sample_id = f"vision-relabel-{sha256[:16]}-{seq:07d}"
    row = {
        "sample_id": sample_id,
        "source": f"relabel:{rule}",
        "split": split_of(key, seq),
        "image_png": png_bytes(image),
        "image_width": image.width,
        "image_height": image.height,
        "depth_png": png_bytes(depth) if depth is not None else None,
        "depth_unit_m": unit_m if depth is not None else None,
        "screw_x_m": x,
        "screw_y_m": y,
        "screw_z_m": z_m,
        "screw_tilt_x_rad": tx,
        "screw_tilt_y_rad": ty,
        "screw_yaw_rad": yaw,
        "class_index": class_index,
        "class": class_name,
        "sleeve": sleeve,
        "rust_index": rust_index,
        "rust": RUST_LEVELS[rust_index],
        "aligned": lateral <= ALIGNED_LATERAL_M and t <= ALIGNED_TILT_RAD,
        "alignment_quality": math.exp(
            -0.5 * ((lateral / ALIGNED_LATERAL_M) ** 2 + (t / ALIGNED_TILT_RAD) ** 2)
        ),
    }
    p = provenance(
        bad, m, "vision", sample_id, seq, "x, y, z, tilt_x, tilt_y, aligned, obstructed",
        rule, run, file, sha256,
    )
    return row, p


def force_row(bad, m, wrenches, arrival, tool, run, file, sha256, key):
    first = bad.count(m, "first_wrench_sequence")
    samples = bad.count(m, "samples")
    wrench = np.empty((samples, 6), dtype=np.float32)
    for k, s in enumerate(range(first, first + samples)):
        w = wrenches.get(s)
        if w is None:
            raise bad(m, f"names /force/wrench {s}, which is not in the log")
        ww = w.data.get("wrench") or {}
        f, t = ww.get("force") or {}, ww.get("torque") or {}
        wrench[k] = [
            bad.number(w, f.get("x"), "wrench"),
            bad.number(w, f.get("y"), "wrench"),
            bad.number(w, f.get("z"), "wrench"),
            bad.number(w, t.get("x"), "wrench"),
            bad.number(w, t.get("y"), "wrench"),
            bad.number(w, t.get("z"), "wrench"),
        ]
    est = bad.field(m, "misalignment")
    est = est if isinstance(est, dict) else {}
    seated = has_symbol(m, "clamped")
    sample_id = f"force-relabel-{sha256[:16]}-{first:07d}"
    row = {
        "sample_id": sample_id,
        "source": "relabel:verified_pose",
        "split": split_of(key, first),
        "steps": samples,
        "wrench": wrench,
        "dx_m": arrival[0] - tool[0],
        "dy_m": arrival[1] - tool[1],
        "dz_m": bad.number(m, est.get("z"), "misalignment.z"),
        "tilt_x_rad": arrival[2] - tool[2],
        "tilt_y_rad": arrival[3] - tool[3],
        "yaw_rad": bad.number(m, est.get("yaw"), "misalignment.yaw"),
        "outcome": "seated" if seated else "not_seated",
        "seated": seated,
    }
    p = provenance(bad, m, "force", sample_id, first, "dx, dy, tilt_x, tilt_y", "verified_pose",
                   run, file, sha256)
    return row, p


def png_bytes(img: Image.Image) -> bytes:
    # The Rust encoder's "fast" compression: zlib level 1.
    out = io.BytesIO()
    img.save(out, format="PNG", compress_level=1)
    return out.getvalue()


# --- datasets/src/table.rs: the dataset's Parquet schema -------------------------------------


def _meta(kind: str) -> dict:
    return {b"unbolt.kind": kind.encode(), b"unbolt.schema_version": b"2"}


def _f(name, t, nullable=False):
    return pa.field(name, t, nullable=nullable)


VISION_SCHEMA = pa.schema(
    [
        _f("sample_id", pa.string()), _f("source", pa.string()), _f("split", pa.string()),
        _f("seed", pa.uint64(), True), _f("index", pa.uint64(), True),
        _f("image_png", pa.binary()), _f("image_width", pa.uint32()),
        _f("image_height", pa.uint32()), _f("depth_png", pa.binary(), True),
        _f("depth_unit_m", pa.float64(), True),
        _f("screw_x_m", pa.float64()), _f("screw_y_m", pa.float64()),
        _f("screw_z_m", pa.float64()), _f("screw_tilt_x_rad", pa.float64()),
        _f("screw_tilt_y_rad", pa.float64()), _f("screw_yaw_rad", pa.float64()),
        _f("class_index", pa.int32()), _f("class", pa.string()), _f("sleeve", pa.string()),
        _f("rust_index", pa.int32()), _f("rust", pa.string()),
        _f("rust_coverage", pa.float32()), _f("obstacle", pa.string()),
        _f("obstructed", pa.bool_()), _f("obstacle_coverage", pa.float32()),
        _f("aligned", pa.bool_()), _f("alignment_quality", pa.float32()),
        _f("pattern_visible", pa.bool_()), _f("head_in_frame", pa.float32()),
        _f("params_json", pa.string(), True),
    ],
    metadata=_meta("vision"),
)
WRENCH_TYPE = pa.list_(
    pa.field("item", pa.list_(pa.field("item", pa.float32(), nullable=False), 6), nullable=False)
)
FORCE_SCHEMA = pa.schema(
    [
        _f("sample_id", pa.string()), _f("source", pa.string()), _f("split", pa.string()),
        _f("seed", pa.uint64(), True), _f("index", pa.uint64(), True),
        _f("steps", pa.uint32()), _f("wrench", WRENCH_TYPE),
        _f("dx_m", pa.float64()), _f("dy_m", pa.float64()), _f("dz_m", pa.float64()),
        _f("tilt_x_rad", pa.float64()), _f("tilt_y_rad", pa.float64()),
        _f("yaw_rad", pa.float64()), _f("outcome", pa.string()), _f("seated", pa.bool_()),
        _f("screw_out", pa.bool_()), _f("seated_step", pa.int32(), True),
        _f("params_json", pa.string(), True),
    ],
    metadata=_meta("force"),
)
PROVENANCE_SCHEMA = pa.schema(
    [_f(n, pa.string()) for n in ("sample_id", "kind", "rule", "run", "episode_file",
                                  "episode_sha256")]
    + [_f("sequence", pa.uint32()), _f("log_time_ns", pa.uint64())]
    + [_f(n, pa.string()) for n in ("model_family", "model_version", "model_sha256",
                                    "original", "verified")]
)


def vision_table(rows: list[dict]) -> pa.Table:
    n = len(rows)
    col = lambda k: [r[k] for r in rows]
    cols = {k: col(k) for k in rows[0]}
    cols.update(
        seed=[None] * n, index=[None] * n, params_json=[None] * n,
        rust_coverage=[0.0] * n, obstacle=["none"] * n, obstructed=[False] * n,
        obstacle_coverage=[0.0] * n, pattern_visible=[True] * n, head_in_frame=[1.0] * n,
    )
    return pa.table({f.name: pa.array(cols[f.name], f.type) for f in VISION_SCHEMA},
                    schema=VISION_SCHEMA)


def force_table(rows: list[dict]) -> pa.Table:
    n = len(rows)
    flat = np.concatenate([r["wrench"] for r in rows]).reshape(-1)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float32()), 6)
    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum([r["steps"] for r in rows], out=offsets[1:])
    wrench = pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), inner).cast(WRENCH_TYPE)
    cols = {k: [r[k] for r in rows] for k in rows[0] if k != "wrench"}
    cols.update(seed=[None] * n, index=[None] * n, params_json=[None] * n,
                screw_out=[False] * n, seated_step=[None] * n)
    arrays = [wrench if f.name == "wrench" else pa.array(cols[f.name], f.type)
              for f in FORCE_SCHEMA]
    return pa.Table.from_arrays(arrays, schema=FORCE_SCHEMA)


WRENCH_LEAF = "wrench.list.element.list.element"


def parquet_bytes(table: pa.Table, kind: str) -> bytes:
    # datasets/src/table.rs `parquet_bytes`: zstd 3, PNG columns neither compressed nor
    # dictionary-encoded, the wrench floats byte-stream-split; row groups of 1024.
    leaves = _leaf_paths(table.schema)
    uncompressed = ["image_png", "depth_png"] if kind == "vision" else []
    no_dict = ["params_json"] + uncompressed
    kw = {}
    if kind == "force":
        no_dict.append(WRENCH_LEAF)
        kw["column_encoding"] = {WRENCH_LEAF: "BYTE_STREAM_SPLIT"}
    sink = pa.BufferOutputStream()
    pq.write_table(
        table,
        sink,
        compression={c: "none" if c in uncompressed else "zstd" for c in leaves},
        compression_level={c: 3 for c in leaves if c not in uncompressed},
        use_dictionary=[c for c in leaves if c not in no_dict],
        row_group_size=1024,
        **kw,
    )
    return sink.getvalue().to_pybytes()


def _leaf_paths(schema: pa.Schema) -> list[str]:
    out = []
    for f in schema:
        if pa.types.is_list(f.type):
            out.append(WRENCH_LEAF)
        else:
            out.append(f.name)
    return out


def write_atomic(path: Path, data: bytes) -> None:
    # store/src/atomic.rs: a temporary file, fsync, rename, fsync of the directory.
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# --- relabel/src/pool.rs `relabel` ------------------------------------------------------------


def log_files(logs: Path) -> list[Path]:
    if logs.is_file():
        return [logs]
    return sorted(p for p in logs.rglob("*.mcap") if p.is_file())


def relabel(logs: Path, pool: Path, rate: float) -> dict:
    """One relabel of every log under `logs` into the new pool `pool`."""
    files = log_files(logs)
    pool.mkdir(parents=True)
    consumed, episodes = set(), {}
    vision, force, prov, totals = [], [], [], {}
    for path in files:
        raw = path.read_bytes()
        sha = hashlib.sha256(raw).hexdigest()
        if sha in consumed:
            continue
        consumed.add(sha)
        metadata, messages = read_episode(path, raw)
        v, f, p, counts = extract(path, sha, metadata, messages, rate)
        for key, n in counts.items():
            totals[key] = totals.get(key, 0) + n
        vision += [(r, sha) for r in v]
        force += [(r, sha) for r in f]
        prov += p
        episodes[sha] = {"sha256": sha, "run": path.parent.name, "file": path.name,
                         "rows": dict(sorted(counts.items()))}
    manifest = {"format": "unbolt-dataset", "dataset": pool.name, "revision": 0, "files": []}
    number = 0
    for kind, rows, to_table in (("vision", vision, vision_table), ("force", force, force_table)):
        for start in range(0, len(rows), ROWS_PER_FILE):
            chunk = rows[start : start + ROWS_PER_FILE]
            number += 1
            name = f"{kind}-{number:05d}.parquet"
            data = parquet_bytes(to_table([r for r, _ in chunk]), kind)
            write_atomic(pool / name, data)
            splits = {}
            for r, _ in chunk:
                splits[r["split"]] = splits.get(r["split"], 0) + 1
            manifest["files"].append({
                "path": name, "kind": kind, "rows": len(chunk), "bytes": len(data),
                "sha256": hashlib.sha256(data).hexdigest(), "source": "relabel",
                "source_runs": sorted({sha for _, sha in chunk}), "splits": splits,
            })
    if prov:
        manifest["revision"] = 1
        table = pa.Table.from_pylist(prov, schema=PROVENANCE_SCHEMA)
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink, compression="zstd", compression_level=3)
        write_atomic(pool / "provenance" / "provenance-0001.parquet",
                     sink.getvalue().to_pybytes())
        write_atomic(pool / "manifest.json", json.dumps(manifest, indent=2).encode())
    if episodes:
        record = {"format": "unbolt-pool", "revision": manifest["revision"],
                  "episodes": dict(sorted(episodes.items()))}
        write_atomic(pool / POOL_FILE, json.dumps(record, indent=2).encode())
    return {"episodes": len(episodes), "vision_rows": len(vision), "force_rows": len(force),
            "counts": dict(sorted(totals.items()))}


# --- the measurement --------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def git_commit(root: Path) -> str | None:
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def relative(root: Path, path: Path) -> str:
    if root.is_file():
        return path.name
    return path.relative_to(root).as_posix()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=Path, required=True,
                    help="an episode log, or a directory searched for .mcap files")
    ap.add_argument("--repeats", type=int, default=3, help="timed relabels, each into a new pool")
    ap.add_argument("--confirmed-rate", type=float, default=DEFAULT_CONFIRMED_RATE,
                    help="share of `confirmed` frames kept, in [0, 1]")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results.json",
                    help="where the JSON goes (written atomically)")
    ap.add_argument("--work", type=Path, default=None,
                    help="scratch directory of the pools (default: a new temporary directory)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats: at least one repeat is needed")
    if not 0.0 <= args.confirmed_rate <= 1.0:
        ap.error(f"--confirmed-rate: {args.confirmed_rate} is not a probability")
    files = log_files(args.logs) if args.logs.exists() else []
    if not files:
        print(f"error: {args.logs}: no .mcap episode logs found", file=sys.stderr)
        return 1
    # Hashed once before the clock runs, which also puts them in the page cache (as the Rust
    # bench does).
    listed = []
    for path in files:
        raw = path.read_bytes()
        listed.append({"path": relative(args.logs, path), "bytes": len(raw),
                       "sha256": hashlib.sha256(raw).hexdigest()})
    input_bytes = sum(l["bytes"] for l in listed)
    scratch = args.work or Path(tempfile.mkdtemp(prefix="unbolt-relabel-py-"))
    samples, first = [], None
    try:
        for k in range(args.repeats):
            pool = scratch / f"pool-{k}"
            shutil.rmtree(pool, ignore_errors=True)
            started = time.perf_counter()
            result = relabel(args.logs, pool, args.confirmed_rate)
            samples.append(time.perf_counter() - started)
            shutil.rmtree(pool, ignore_errors=True)
            if first is None:
                first = result
            elif result != first:
                print(f"error: repeat {k + 1} gave {result}, the first {first}", file=sys.stderr)
                return 1
            print(f"repeat {k + 1}/{args.repeats}: {samples[-1]:.3f} s", file=sys.stderr)
    except LogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    finally:
        if args.work is None:
            shutil.rmtree(scratch, ignore_errors=True)
    median = statistics.median(samples)
    rows = first["vision_rows"] + first["force_rows"]
    out = {
        "implementation": "python",
        "versions": {"python": platform.python_version(), "mcap": mcap.__version__,
                     "pyarrow": pa.__version__, "pillow": PIL.__version__,
                     "numpy": np.__version__},
        "commit": git_commit(Path(__file__).resolve().parent),
        "cpu": cpu_model(),
        "command": " ".join([Path(sys.executable).name] + sys.argv),
        "confirmed_rate": args.confirmed_rate,
        "logs": listed,
        "input_bytes": input_bytes,
        "episodes": first["episodes"],
        "rows": rows,
        "vision_rows": first["vision_rows"],
        "force_rows": first["force_rows"],
        "counts": first["counts"],
        "samples_s": samples,
        "median_s": median,
        "mb_per_s": input_bytes / 1e6 / median,
        "rows_per_s": rows / median,
    }
    write_atomic(args.out, (json.dumps(out, indent=2) + "\n").encode())
    print(f"python: {len(listed)} logs, {input_bytes / 1e6:.2f} MB, {rows} rows; median "
          f"{median:.3f} s of {args.repeats}: {out['mb_per_s']:.2f} MB/s, "
          f"{out['rows_per_s']:.1f} rows/s\n{args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
