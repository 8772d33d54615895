#!/usr/bin/env python3
"""Fans relabelling out over episode shards with Spark: each shard of .mcap logs is one task of
`mapInPandas`, which runs the `unbolt relabel --pool-kind delta` binary on it; every task
appends to the same Delta table at once (the table's optimistic concurrency keeps each episode
exactly once). Writes each shard's relabel summary to --summaries-dir for check.py.

    python bench/delta/spark_relabel.py --logs RUNS_DIR --table POOL --shards 4 \\
        --unbolt target/release/unbolt --summaries-dir OUT [--master local[2]]

Runs in Spark's local mode here; on a cluster, --master names the cluster and the logs, the
table and the binary must be where every executor reaches them (README.md beside this file).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def shard_logs(logs, shards):
    files = sorted(Path(logs).rglob("*.mcap"))
    out = [[] for _ in range(shards)]
    for i, f in enumerate(files):
        out[i % shards].append(str(f))
    return [s for s in out if s]


def relabel_shards(unbolt, table, confirmed_rate):
    """The mapInPandas function: one `unbolt relabel` per shard row."""

    def run(batches):
        import pandas as pd
        for batch in batches:
            results = []
            for shard, logs in zip(batch["shard"], batch["logs"]):
                with tempfile.TemporaryDirectory() as tmp:
                    # The logs under their run directory's name: provenance records the run.
                    for log in json.loads(logs):
                        run_dir = Path(tmp, "logs", Path(log).parent.name)
                        run_dir.mkdir(parents=True, exist_ok=True)
                        os.symlink(os.path.abspath(log), run_dir / Path(log).name)
                    summary = Path(tmp, "summary.json")
                    proc = subprocess.run(
                        [unbolt, "relabel", "--logs", str(Path(tmp, "logs")), "--pool", table,
                         "--pool-kind", "delta", "--confirmed-rate", str(confirmed_rate),
                         "--summary", str(summary)],
                        capture_output=True, text=True)
                    if proc.returncode != 0:
                        raise RuntimeError(f"shard {shard}: unbolt relabel exited "
                                           f"{proc.returncode}: {proc.stderr.strip()}")
                    results.append({"shard": int(shard), "summary": summary.read_text()})
            yield pd.DataFrame(results, columns=["shard", "summary"])

    return run


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--logs", required=True, help="directory of episode logs (searched)")
    p.add_argument("--table", required=True, help="the pool's Delta table: path or URL")
    p.add_argument("--shards", type=int, default=4)
    p.add_argument("--unbolt", required=True, help="the unbolt binary every executor runs")
    p.add_argument("--summaries-dir", required=True)
    p.add_argument("--confirmed-rate", type=float, default=1.0)
    p.add_argument("--master", default="local[2]")
    args = p.parse_args()

    from pyspark.sql import SparkSession
    # The Python workers run the interpreter (and environment) of the driver.
    os.environ.setdefault("PYSPARK_PYTHON", sys.executable)
    spark = (SparkSession.builder.master(args.master).appName("unbolt-relabel-shards")
             .config("spark.ui.enabled", "false").getOrCreate())
    shards = shard_logs(args.logs, args.shards)
    table = args.table if "://" in args.table else os.path.abspath(args.table)
    unbolt = os.path.abspath(args.unbolt)
    df = spark.createDataFrame([(i, json.dumps(s)) for i, s in enumerate(shards)],
                               "shard int, logs string").repartition(len(shards), "shard")
    out = df.mapInPandas(relabel_shards(unbolt, table, args.confirmed_rate),
                         "shard int, summary string").collect()
    spark.stop()
    Path(args.summaries_dir).mkdir(parents=True, exist_ok=True)
    for row in sorted(out, key=lambda r: r.shard):
        s = json.loads(row.summary)
        Path(args.summaries_dir, f"shard-{row.shard}.json").write_text(row.summary)
        print(f"shard {row.shard}: {s['logs']} logs, {s['relabelled']} relabelled, "
              f"{s['vision_rows']} vision + {s['force_rows']} force rows, table version "
              f"{s['revision']}, {s['commit_conflicts']} commits lost to another shard")


if __name__ == "__main__":
    main()
