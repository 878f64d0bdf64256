"""Merge per-N ``l2o tune`` YAMLs or ``l2o eval`` JSONs run side by side (one process per
sample count, tools/device_obstacles.sh) into one document of the usual form."""

import json
import sys
from pathlib import Path

import yaml

kind, src, dst, *samples = sys.argv[1:]
if kind == "tune":
    samples = [n for n in samples if Path(f"{src}/{n}.yaml").is_file()]  # skip failed runs
    docs = [yaml.safe_load(Path(f"{src}/{n}.yaml").read_text()) for n in samples]
    out = dict(docs[0])
    out["command"] = "; ".join(d["command"] for d in docs)
    out["samples"] = {int(n): d["samples"][int(n)] for n, d in zip(samples, docs)}
    out["wall_s"] = max(d["wall_s"] for d in docs)
    out["note"] = "one `l2o tune` process per sample count, run side by side; merged"
    Path(dst).write_text(yaml.safe_dump(out, sort_keys=False))
else:
    samples = [n for n in samples if Path(f"{src}_{n}/eval.json").is_file()]  # skip failed
    docs = [json.loads(Path(f"{src}_{n}/eval.json").read_text()) for n in samples]
    out = dict(docs[0])
    out["command"] = "; ".join(d["command"] for d in docs)
    out["rows"] = [r for d in docs for r in d["rows"]]
    Path(dst).write_text(json.dumps(out, indent=1))
    for r in out["rows"]:
        print(
            r["method"],
            r["num_samples"],
            round(100 * r["success_rate"], 2),
            "collided",
            round(r.get("collided", float("nan")), 3),
            "ms/step",
            round(r["step_time_ms"], 1),
        )
