"""Reads a granrheo .rrd with the Rerun SDK's own reader and prints a JSON
summary: recordings, per-entity row counts and timelines, and the values of
the scalar series asked for on the command line (step, sim_time, value)."""

import json
import sys

from rerun.experimental import RrdReader


def main() -> None:
    path = sys.argv[1]
    wanted = set(sys.argv[2:])
    rd = RrdReader(path)
    out = {
        "recordings": [
            {"application_id": r.application_id, "recording_id": r.recording_id}
            for r in rd.recordings()
        ],
        "entities": {},
        "series": {w: [] for w in wanted},
    }
    for ch in rd.stream():
        e = out["entities"].setdefault(
            ch.entity_path, {"rows": 0, "static": False, "timelines": [], "columns": []}
        )
        if ch.is_static:
            e["static"] = True
        else:
            e["rows"] += ch.num_rows
        for t in ch.timeline_names:
            if t not in e["timelines"]:
                e["timelines"].append(t)
        rb = ch.to_record_batch()
        for c in rb.schema.names:
            if c not in e["columns"] and not c.startswith("rerun.controls"):
                e["columns"].append(c)
        if ch.entity_path in wanted and not ch.is_static:
            steps = rb.column("step").to_pylist()
            times = rb.column("sim_time").cast("int64").to_pylist()
            values = rb.column("Scalars:scalars").to_pylist()
            for s, t, v in zip(steps, times, values):
                # repr: the shortest string that reads back to the same f64.
                out["series"][ch.entity_path].append([s, t / 1e9, repr(v[0])])
    for rows in out["series"].values():
        rows.sort(key=lambda r: (r[1], r[0]))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
