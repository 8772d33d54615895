#!/usr/bin/env bash
# The Delta pool end to end, outside CI: smoke models, two lines' episodes, two concurrent
# `unbolt relabel --pool-kind delta` jobs plus a replay into one table, the readers' check
# (check.py: deltalake, polars, PySpark + delta-spark), then the Spark driver fanning the same
# logs out over shards into a second table, checked the same way.
#
#   bash bench/delta/setup.sh && bash bench/delta/run.sh [WORK_DIR]
#
# UNBOLT=... names the binary (default target/debug/unbolt, built with `--features delta` if
# missing; one built without it refuses the Delta pool); VENV=... the environment of setup.sh
# (default bench/delta/.venv); NO_SPARK=1 skips Spark's reader.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
work="${1:-target/delta-demo}"
venv="${VENV:-$here/.venv}"
unbolt="${UNBOLT:-target/debug/unbolt}"
spark_flag=()
[ -n "${NO_SPARK:-}" ] && spark_flag=(--no-spark)

[ -x "$unbolt" ] || cargo build --features delta --bin unbolt
models=target/smoke/predicates/models
if [ ! -e "$models/vision/current" ] || [ ! -e "$models/force/current" ]; then
    "$unbolt" train vision --config experiments/predicates/vision.smoke.toml > /dev/null
    "$unbolt" train force --config experiments/predicates/force.smoke.toml > /dev/null
fi
rm -rf "$work"
mkdir -p "$work"
# A lenient sleeve, so that smoke-trained networks get heads captured and rows to relabel.
printf '[cell]\ncapture_lateral_m = 0.012\ncapture_tilt_rad = 0.2\n' > "$work/line.toml"
for line in 1 2; do
    "$unbolt" run --scenario line --config "$work/line.toml" --models "$models" \
        --episodes 8 --seed "$line" --out "$work/runs/line-$line" > /dev/null
done

relabel() {  # logs, table, summary
    "$unbolt" relabel --logs "$1" --pool "$2" --pool-kind delta --confirmed-rate 1 \
        --summary "$3"
}
echo "== two lines relabelled into one table at once, a replay of line 1 racing them"
relabel "$work/runs/line-1" "$work/pool" "$work/summary-1.json" &
relabel "$work/runs/line-2" "$work/pool" "$work/summary-2.json" &
relabel "$work/runs/line-1" "$work/pool" "$work/summary-1-replay.json" &
wait
echo "== the readers"
"$venv/bin/python" "$here/check.py" --table "$work/pool" "${spark_flag[@]}" \
    --summaries "$work"/summary-*.json

echo "== the Spark driver: the same logs in 3 shards, mapInPandas, into a second table"
"$venv/bin/python" "$here/spark_relabel.py" --logs "$work/runs" --table "$work/pool-spark" \
    --shards 3 --unbolt "$unbolt" --summaries-dir "$work/spark-summaries"
"$venv/bin/python" "$here/check.py" --table "$work/pool-spark" "${spark_flag[@]}" \
    --summaries "$work"/spark-summaries/*.json
