#!/usr/bin/env python3
"""Reads an unbolt dataset (data/<name>/) with pyarrow, polars and duckdb and checks row counts,
columns, split counts and content hashes against its manifest.json.

    pip install pyarrow polars duckdb
    python3 datasets/scripts/check_parquet.py data/lab

Exits non-zero on the first mismatch.
"""

import hashlib
import json
import sys
from pathlib import Path

import duckdb
import polars as pl
import pyarrow.parquet as pq

VISION_COLUMNS = [
    "sample_id", "source", "split", "seed", "index", "image_png", "image_width", "image_height",
    "screw_x_m", "screw_y_m", "screw_z_m", "screw_tilt_x_rad", "screw_tilt_y_rad", "screw_yaw_rad",
    "class_index", "class", "sleeve", "rust_index", "rust", "rust_coverage", "obstacle",
    "obstructed", "obstacle_coverage", "aligned", "alignment_quality", "pattern_visible",
    "head_in_frame", "params_json",
]
FORCE_COLUMNS = [
    "sample_id", "source", "split", "seed", "index", "steps", "wrench", "dx_m", "dy_m", "dz_m",
    "tilt_x_rad", "tilt_y_rad", "yaw_rad", "outcome", "seated", "screw_out", "seated_step",
    "params_json",
]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def main():
    if len(sys.argv) != 2:
        fail("usage: check_parquet.py <dataset dir>")
    root = Path(sys.argv[1])
    manifest = json.loads((root / "manifest.json").read_text())
    print(f"dataset {manifest['dataset']} revision {manifest['revision']}: "
          f"{len(manifest['files'])} files")
    con = duckdb.connect()
    for kind, columns in (("vision", VISION_COLUMNS), ("force", FORCE_COLUMNS)):
        files = [f for f in manifest["files"] if f["kind"] == kind]
        if not files:
            continue
        total = 0
        for f in files:
            path = root / f["path"]
            data = path.read_bytes()
            digest = hashlib.sha256(data).hexdigest()
            if digest != f["sha256"]:
                fail(f"{path}: sha256 {digest} != manifest {f['sha256']}")
            # pyarrow
            table = pq.read_table(path)
            meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
            if meta.get("unbolt.kind") != kind:
                fail(f"{path}: unbolt.kind = {meta.get('unbolt.kind')}")
            if table.num_rows != f["rows"]:
                fail(f"{path}: pyarrow reads {table.num_rows} rows, manifest {f['rows']}")
            if table.column_names != columns:
                fail(f"{path}: pyarrow columns {table.column_names}")
            # polars
            df = pl.read_parquet(path)
            if df.height != f["rows"] or df.columns != columns:
                fail(f"{path}: polars reads {df.shape}, columns {df.columns}")
            splits = df.group_by("split").len().to_dict(as_series=False)
            got = dict(zip(splits["split"], splits["len"]))
            want = {k: v for k, v in f["splits"].items() if v}
            if got != want:
                fail(f"{path}: polars split counts {got} != manifest {want}")
            if kind == "vision":
                if not all(b[:8] == PNG_MAGIC for b in df["image_png"].to_list()):
                    fail(f"{path}: an image_png is not a PNG")
            else:
                lens = df["wrench"].list.len()
                if not (lens == df["steps"].cast(lens.dtype)).all():
                    fail(f"{path}: wrench lengths differ from steps")
            total += f["rows"]
            print(f"  {f['path']}: {f['rows']} rows, {f['bytes']} bytes, sha256 ok, "
                  f"pyarrow {table.num_rows} x {table.num_columns} "
                  f"({table.schema.field('wrench' if kind == 'force' else 'image_png').type}), "
                  f"polars {df.height} x {df.width}, splits {got}")
        # duckdb over all files of the kind at once
        glob = str(root / f"{kind}-*.parquet")
        listed = [str(root / f["path"]) for f in files]
        rows, ids = con.execute(
            "SELECT count(*), count(DISTINCT sample_id) FROM read_parquet(?)", [listed]
        ).fetchone()
        if rows != total or ids != total:
            fail(f"duckdb {glob}: {rows} rows, {ids} distinct ids, manifest {total}")
        if kind == "vision":
            stats = con.execute(
                "SELECT class, count(*) FROM read_parquet(?) GROUP BY class ORDER BY class",
                [listed],
            ).fetchall()
            extra = ", ".join(f"{c}={n}" for c, n in stats)
        else:
            lo, hi, seated = con.execute(
                "SELECT min(len(wrench)), max(len(wrench)), avg(seated::INT) "
                "FROM read_parquet(?)",
                [listed],
            ).fetchone()
            extra = f"wrench steps {lo}..{hi}, seated fraction {seated:.3f}"
        print(f"{kind}: {total} rows in {len(files)} files; duckdb {rows} rows, "
              f"{ids} distinct sample ids; {extra}")
    print("OK")


if __name__ == "__main__":
    main()
