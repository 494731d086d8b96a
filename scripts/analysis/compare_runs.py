#!/usr/bin/env python3
"""Are two ipress run directories (or two files) the same experiment's outputs?

  compare_runs.py RUN_A RUN_B

Used to check that a refactoring changed no result. For every HDF5 file in both: every dataset's
values and every attribute equal. For every safetensors file: the same tensors (names, shapes,
bytes) and metadata. For run.json: equal but for times and the commit. Paths are compared with each
run's own directory replaced by RUN/, and content hashes of files that hold such paths
(fnv1a64:...) are not compared (a path inside a checkpoint changes its hash). Exit 1 on any
difference. Needs h5py and numpy (dev-time tool; ipress itself never needs Python)."""
import json, os, re, struct, sys

import h5py
import numpy as np

HASH = re.compile(r"fnv1a64:[0-9a-f]{16}")


def norm(value, root):
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        return HASH.sub("HASH", value.replace(os.path.abspath(root) + "/", "RUN/").replace(root.rstrip("/") + "/", "RUN/"))
    if isinstance(value, np.ndarray):
        return [norm(v, root) for v in value.tolist()] if value.dtype.kind in "OSU" else value.tolist()
    return value


def h5(a, b, ra, rb):
    out = []
    fa, fb = h5py.File(a, "r"), h5py.File(b, "r")
    names_a, names_b = [], []
    fa.visit(names_a.append)
    fb.visit(names_b.append)
    if sorted(names_a) != sorted(names_b):
        out.append("objects differ: %s" % sorted(set(names_a) ^ set(names_b))[:5])
    for name in [""] + sorted(set(names_a) & set(names_b)):
        oa, ob = (fa[name], fb[name]) if name else (fa, fb)
        if isinstance(oa, h5py.Dataset) and not np.array_equal(oa[()], ob[()]):
            out.append("/%s: values differ" % name)
        ka, kb = set(oa.attrs), set(ob.attrs)
        if ka != kb:
            out.append("/%s: attributes %s" % (name, sorted(ka ^ kb)))
        for k in ka & kb:
            if norm(oa.attrs[k], ra) != norm(ob.attrs[k], rb):
                out.append("/%s@%s: %.60s != %.60s" % (name, k, oa.attrs[k], ob.attrs[k]))
    return out


def safetensors(a, b, ra, rb):
    def load(p):
        raw = open(p, "rb").read()
        n = struct.unpack("<Q", raw[:8])[0]
        return json.loads(raw[8:8 + n]), raw[8 + n:]
    (ha, da), (hb, db) = load(a), load(b)
    ma, mb = ha.pop("__metadata__", {}), hb.pop("__metadata__", {})
    out = []
    if ha.keys() != hb.keys():
        out.append("tensor names differ")
    for k in ha.keys() & hb.keys():
        (s0, s1), (t0, t1) = ha[k]["data_offsets"], hb[k]["data_offsets"]
        if ha[k]["shape"] != hb[k]["shape"] or ha[k]["dtype"] != hb[k]["dtype"] or da[s0:s1] != db[t0:t1]:
            out.append("tensor %s differs" % k)
    for k in ma.keys() | mb.keys():
        if norm(ma.get(k), ra) != norm(mb.get(k), rb):
            out.append("metadata %s: %.60s != %.60s" % (k, ma.get(k), mb.get(k)))
    return out


def run_json(a, b, ra, rb):
    skip = {"seconds", "total_seconds", "started_utc", "updated_utc", "commit", "command", "finished_utc"}
    out = []
    def walk(x, y, path):
        if isinstance(x, dict) and isinstance(y, dict):
            for k in x.keys() | y.keys():
                if k not in skip:
                    walk(x.get(k), y.get(k), path + "/" + k)
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y)):
                walk(u, v, "%s[%d]" % (path, i))
        elif norm(x, ra) != norm(y, rb):
            out.append("%s: %.60s != %.60s" % (path, x, y))
    walk(json.load(open(a)), json.load(open(b)), "")
    return out


def main():
    a, b = sys.argv[1], sys.argv[2]
    pairs = []
    if os.path.isdir(a):
        for dirpath, _, files in os.walk(a):
            for f in files:
                rel = os.path.relpath(os.path.join(dirpath, f), a)
                pairs.append((os.path.join(a, rel), os.path.join(b, rel), rel))
        ra, rb = a, b
    else:
        pairs, ra, rb = [(a, b, os.path.basename(a))], os.path.dirname(a), os.path.dirname(b)
    bad = checked = 0
    for pa, pb, rel in sorted(pairs):
        kind = ("h5" if rel.endswith(".h5") else "st" if rel.endswith(".safetensors")
                else "run" if rel.endswith("run.json") else None)
        if kind is None:
            continue
        if not os.path.exists(pb):
            print("%s: missing in %s" % (rel, b)); bad += 1; continue
        diffs = {"h5": h5, "st": safetensors, "run": run_json}[kind](pa, pb, ra, rb)
        checked += 1
        if diffs:
            bad += 1
            print("%s: %d difference(s)\n  %s" % (rel, len(diffs), "\n  ".join(diffs[:8])))
    print("%d files compared, %d differ" % (checked, bad))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
