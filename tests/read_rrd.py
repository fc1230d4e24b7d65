"""Reads a granrheo .rrd with the Rerun SDK's own reader and prints a JSON
summary: recordings, per-entity row counts and timelines, and the values of
the scalar series asked for on the command line (step, sim_time, value).
With `--chains`, also the force chains' contact values per step:
{step: [[i, j, normal_force, tangential_force, sliding], ...]}. Text
documents (the run's parameters) come under "texts", the last one logged."""

import json
import sys

from rerun.experimental import RrdReader


def main() -> None:
    path = sys.argv[1]
    chains = "--chains" in sys.argv[2:]
    wanted = set(a for a in sys.argv[2:] if a != "--chains")
    rd = RrdReader(path)
    out = {
        "recordings": [
            {"application_id": r.application_id, "recording_id": r.recording_id}
            for r in rd.recordings()
        ],
        "entities": {},
        "series": {w: [] for w in wanted},
        "chains": {},
        "texts": {},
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
        text_col = next((n for n in rb.schema.names if n.endswith("TextDocument:text")), None)
        if text_col is not None:
            # The last logged document of the entity (a later one replaces it).
            texts = [t for t in rb.column(text_col).to_pylist() if t]
            if texts:
                out["texts"][ch.entity_path] = texts[-1][0] if isinstance(texts[-1], list) else texts[-1]
        if chains and ch.entity_path == "/packing/chains" and not ch.is_static:
            names = {n.split(":")[-1]: n for n in rb.schema.names}
            fields = ["i", "j", "normal_force", "tangential_force", "sliding"]
            if all(f in names for f in fields):
                steps = rb.column("step").to_pylist()
                cols = [rb.column(names[f]).to_pylist() for f in fields]
                for r, s in enumerate(steps):
                    out["chains"][str(s)] = [list(t) for t in zip(*(c[r] for c in cols))]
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
