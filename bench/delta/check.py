#!/usr/bin/env python3
"""Reads the pool's Delta table with Python `deltalake`, `polars` and (if it starts) PySpark with
delta-spark, and checks it against the summaries `unbolt relabel --summary` wrote:

- rows of kind `vision` / `force` equal the summed `vision_rows` / `force_rows`, one `episode`
  row per relabelled episode, no sample id and no episode twice;
- every sample row carries its provenance (rule, run, episode file and SHA-256, sequence,
  log time, model family/version/SHA-256) and names an episode of the table;
- rows per rule equal the summed per-rule counts;
- every reader agrees on the counts, at the latest version and at each earlier one (time
  travel), and each version holds the rows of the one before it.

    python bench/delta/check.py --table POOL --summaries s1.json s2.json ... [--no-spark]

Prints one line per check and exits 1 if any fails.
"""

import argparse
import json
import sys
from collections import Counter

PROVENANCE = ["rule", "run", "episode_file", "episode_sha256", "sequence", "log_time_ns",
              "model_family", "model_version", "model_sha256", "original", "verified"]
COLUMNS = ["kind", "sample_id", "split", "episode_rows_json"] + PROVENANCE
RULES = ["backtracking", "cross_modal", "confirmed", "verified_pose"]

failures = []


def check(ok, what):
    print(("ok    " if ok else "FAIL  ") + what)
    if not ok:
        failures.append(what)


def expected_from(summaries):
    exp = Counter()
    for s in summaries:
        exp["vision"] += s["vision_rows"]
        exp["force"] += s["force_rows"]
        exp["episode"] += s["relabelled"]
        for rule, n in s["rows"].items():
            if rule in RULES:
                exp["rule:" + rule] += n
    return exp


def counts_of(rows):
    """rows: list of dicts with kind and rule."""
    c = Counter(r["kind"] for r in rows)
    for r in rows:
        if r["kind"] != "episode":
            c["rule:" + r["rule"]] += 1
    return c


def read_deltalake(table, version=None):
    from deltalake import DeltaTable
    dt = DeltaTable(table, version=version)
    data = dt.to_pyarrow_dataset().to_table(columns=COLUMNS)
    return dt.version(), data.to_pylist()


def read_polars(table, version=None):
    import polars as pl
    frame = pl.read_delta(table, version=version, columns=COLUMNS)
    return frame


def read_spark(table, versions):
    from pyspark.sql import SparkSession
    from delta import configure_spark_with_delta_pip
    builder = (SparkSession.builder.master("local[2]").appName("unbolt-pool-check")
               .config("spark.sql.extensions", "io.delta.sql.DeltaSparkSessionExtension")
               .config("spark.sql.catalog.spark_catalog",
                       "org.apache.spark.sql.delta.catalog.DeltaCatalog")
               .config("spark.ui.enabled", "false"))
    spark = configure_spark_with_delta_pip(builder).getOrCreate()
    out = {}
    for v in versions:
        reader = spark.read.format("delta")
        if v is not None:
            reader = reader.option("versionAsOf", v)
        df = reader.load(table).select(*COLUMNS)
        out[v] = counts_of([r.asDict() for r in df.collect()])
    spark.stop()
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--table", required=True)
    p.add_argument("--summaries", nargs="+", required=True)
    p.add_argument("--no-spark", action="store_true")
    args = p.parse_args()
    summaries = [json.load(open(s)) for s in args.summaries]
    exp = expected_from(summaries)

    latest, rows = read_deltalake(args.table)
    got = counts_of(rows)
    print(f"table {args.table}: version {latest}, {len(rows)} rows "
          f"({got['vision']} vision, {got['force']} force, {got['episode']} episodes)")
    for key in ["vision", "force", "episode"] + ["rule:" + r for r in RULES]:
        check(got[key] == exp[key], f"deltalake: {key} rows {got[key]} == summaries {exp[key]}")
    samples = [r for r in rows if r["kind"] != "episode"]
    episodes = [r["episode_sha256"] for r in rows if r["kind"] == "episode"]
    ids = [r["sample_id"] for r in samples]
    check(len(ids) == len(set(ids)), f"no sample id twice ({len(ids)} samples)")
    check(len(episodes) == len(set(episodes)), f"no episode twice ({len(episodes)} episodes)")
    missing = [c for c in PROVENANCE if any(r[c] is None for r in samples)]
    check(not missing, f"every sample row has its provenance (null in: {missing or 'none'})")
    orphans = {r["episode_sha256"] for r in samples} - set(episodes)
    check(not orphans, f"every sample row names an episode of the table ({len(orphans)} do not)")

    import polars as pl
    frame = read_polars(args.table)
    pc = Counter(dict(frame.group_by("kind").len().iter_rows()))
    for kind in ["vision", "force", "episode"]:
        check(pc[kind] == got[kind], f"polars: {kind} rows {pc[kind]} == deltalake {got[kind]}")

    history = {}
    previous = set()
    for v in range(latest + 1):
        _, rows_v = read_deltalake(args.table, v)
        ids_v = {(r["kind"], r["sample_id"], r["episode_sha256"]) for r in rows_v}
        history[v] = counts_of(rows_v)
        fv = read_polars(args.table, v)
        check(fv.height == len(rows_v) and previous <= ids_v,
              f"version {v}: {len(rows_v)} rows (polars {fv.height})"
              + (f", every row of version {v - 1} among them" if v else ""))
        previous = ids_v

    if not args.no_spark:
        try:
            spark = read_spark(args.table, [None] + list(range(latest + 1)))
        except Exception as e:  # noqa: BLE001 - report why Spark did not run, keep the rest
            first = str(e).strip().splitlines()
            check(False, f"pyspark + delta-spark did not run: {type(e).__name__}: "
                         f"{first[0] if first else ''}")
        else:
            for key in ["vision", "force", "episode"]:
                check(spark[None][key] == got[key],
                      f"spark: {key} rows {spark[None][key]} == deltalake {got[key]}")
            for v in range(latest + 1):
                check(spark[v] == history[v], f"spark versionAsOf {v} == deltalake")

    print(f"{len(failures)} failed" if failures else "all checks passed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
