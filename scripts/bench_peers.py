"""Decode the same files with the widely used Python readers (one core, into memory) and print
one JSON line per reader: best wall time of REPEATS runs. Used by scripts/bench-peers.sh."""

import json
import os
import sys
import time
from pathlib import Path


def best(fn, repeats):
    """Best CPU time (all threads of the process) and best wall time of `repeats` runs."""
    t, w, n = float("inf"), float("inf"), 0
    for _ in range(repeats):
        s, c = time.perf_counter(), time.process_time()
        n = fn()
        t = min(t, time.process_time() - c)
        w = min(w, time.perf_counter() - s)
    return t, w, n


def numpy_aedat2(path):
    import numpy as np

    data = Path(path).read_bytes()
    # The header is the '#' lines; a DVS128 record's first byte is 0.
    pos = 0
    while data[pos : pos + 1] == b"#":
        pos = data.index(b"\n", pos) + 1
    rec = np.frombuffer(data, dtype=">u4", offset=pos).reshape(-1, 2)
    addr, t = rec[:, 0], rec[:, 1].astype(np.int32)
    x = 127 - ((addr >> 1) & 0x7F)
    y = 127 - ((addr >> 8) & 0x7F)
    p = (addr & 1) == 0
    return len(np.stack([x, y, p.astype(np.uint32)])[0])


def dv_aedat4(path):
    import dv_processing as dv

    rec = dv.io.MonoCameraRecording(str(path))
    store = dv.EventStore()
    while rec.isRunning():
        b = rec.getNextEventBatch()
        if b is not None:
            store.add(b)
    return len(store.numpy())


def faery_text(path):
    """faery decodes every event, chunk by chunk, and keeps no chunk (as the docs use it)."""
    import faery

    props = faery.file_decoder.CsvProperties(
        has_header=False, separator=b" ", t_index=0, x_index=1, y_index=2, on_index=3,
        t_scale=1e6, on_value=b"1", off_value=b"0", skip_errors=False,
    )
    n = 0
    for chunk in faery.events_stream_from_file(
        path, file_type="csv", csv_properties=props, dimensions_fallback=(128, 128),
    ):
        n += len(chunk)
    return n


def faery_file(path):
    import faery

    n = 0
    for chunk in faery.events_stream_from_file(path, dimensions_fallback=(128, 128)):
        n += len(chunk)
    return n


def expelliarmus(path, encoding):
    from expelliarmus import Wizard

    return len(Wizard(encoding=encoding).read(str(path)))


def rosbags_dvs(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    import numpy as np

    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("uint16 x\nuint16 y\ntime ts\nbool polarity", "dvs_msgs/msg/Event"))
    store.register(get_types_from_msg(
        "std_msgs/Header header\nuint32 height\nuint32 width\ndvs_msgs/Event[] events",
        "dvs_msgs/msg/EventArray"))
    n = 0
    parts = []
    with AnyReader([Path(path)], default_typestore=store) as r:
        for conn, _, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            parts.append(np.array([(e.x, e.y, e.ts.sec * 1_000_000 + e.ts.nanosec // 1000, e.polarity) for e in m.events]))
            n += len(m.events)
    return n


def mcap_dvs(path):
    # The MCAP format's own Python reader (Foxglove's `mcap`) with its ROS 2 decoder.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    import numpy as np

    n = 0
    parts = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages():
            parts.append(np.array([(e.x, e.y, e.ts.sec * 1_000_000 + e.ts.nanosec // 1000, e.polarity) for e in m.events]))
            n += len(m.events)
    return n


READERS = {
    "aedat2": [("numpy", numpy_aedat2)],
    "aedat4": [("dv-processing EventStore", dv_aedat4), ("faery", faery_file)],
    "txt": [("faery", faery_text)],
    "evt2": [("expelliarmus", lambda p: expelliarmus(p, "evt2")), ("faery", faery_file)],
    "evt3": [("expelliarmus", lambda p: expelliarmus(p, "evt3")), ("faery", faery_file)],
    "dat": [("expelliarmus", lambda p: expelliarmus(p, "dat")), ("faery", faery_file)],
    "bag": [("rosbags", rosbags_dvs)],
    "mcap": [("mcap + mcap-ros2-support", mcap_dvs)],
}


ROUNDS = 3

FILES = {
    "aedat2": "events.aedat", "aedat4": "events.aedat4", "txt": "events.txt",
    "evt2": "events_evt2.raw", "evt3": "events_evt3.raw", "dat": "events.dat", "bag": "events.bag",
    "mcap": "events.mcap",
}


def child_cpu(cmd):
    """CPU time (user + sys) and wall time of a child command; its stdout."""
    import resource
    import subprocess

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    s = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    w = time.perf_counter() - s
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), w, out


def table(bench_dir, example, evade_bin, repeats, baseline=None):
    """The side-by-side markdown table: evade's reader, `evade info`, and every peer; with a
    `baseline` read_speed binary (an older evade), also its reader's time, measured in the same
    run on the same files."""
    rows = []
    for fmt, name in FILES.items():
        path = str(Path(bench_dir) / name)
        # This machine runs in phases: now and then a process (or every process for a few
        # seconds) runs 2-4x slower, whoever it is. So each format is measured in rounds, and
        # each round times evade's reader in its own process (best of `repeats`), then
        # `evade info`, then every peer (best of `repeats`); each side's best round counts, so
        # a slow phase cannot fall on one side only. Every round's figures go to stderr. A
        # format whose fastest peer takes over two seconds (the bag readers) gets one round.
        # Each round starts with an untimed read: the first process after the peers (which
        # free hundreds of MB) often runs at 4 KiB-page speed, 3-4x slower, whoever it is.

        def process(binary, *flags):
            return json.loads(child_cpu([binary, "read", path, str(repeats), *flags])[2])

        ours_runs, drain_runs, before_runs, info_runs = [], [], [], []
        peer_best = {}
        for _ in range(ROUNDS):
            child_cpu([example, "read", path, "1"])
            ours_runs.append(process(example))
            # faery streams chunks and keeps none: evade's like for like is batch by batch.
            drain_runs.append(process(example, "--drain")["best_cpu_s"])
            if baseline:
                before_runs.append(process(baseline)["best_cpu_s"])
            if evade_bin:
                info_runs.append(min(child_cpu([evade_bin, "info", path])[0] for _ in range(repeats)))
            for peer, fn in READERS[fmt]:
                try:
                    t, _, n = best(lambda: fn(path), repeats)
                    old = peer_best.get(peer)
                    peer_best[peer] = (t, n) if old is None or old[0] is None or t < old[0] else old
                except Exception as e:  # noqa: BLE001 - reported in the table
                    peer_best.setdefault(peer, (None, f"{type(e).__name__}"))
            timed = [t for t, _ in peer_best.values() if t is not None]
            if not timed or min(timed) > 2.0:
                break
        out = min(ours_runs, key=lambda r: r["best_cpu_s"])
        ours = out["best_cpu_s"]
        def listed(times):
            return ", ".join(f"{t:.4f}" for t in times)

        # With each process's huge-page memory at its end (the events still held), which
        # says whether its output was on 2 MiB pages.
        ours_list = ", ".join(
            f"{r['best_cpu_s']:.4f} ({r.get('anon_huge_kb', 0) // 1024} MiB on huge pages)"
            for r in ours_runs)
        print(f"{fmt}: evade read_all per round {ours_list} s; "
              f"batch by batch, nothing kept {listed(drain_runs)} s"
              + (f"; evade before {listed(before_runs)} s" if before_runs else ""),
              file=sys.stderr)
        info = min(info_runs) if info_runs else None
        peers = [(p, t, n) for p, (t, n) in peer_best.items()]
        timed = [p for p in peers if p[1] is not None]
        fastest = min(timed, key=lambda p: p[1]) if timed else None
        rows.append((fmt, out["events"], ours, info, peers, fastest))
    print("| format | events | evade reader, CPU s | evade info, CPU s | peers, CPU s | fastest peer / evade reader | fastest peer / evade info |")
    print("|---|---|---|---|---|---|---|")
    for fmt, n, ours, info, peers, fastest in rows:
        # A peer that decoded another number of events than evade is flagged with its count.
        ptxt = "; ".join(
            (f"{p}: {t:.3f}" + ("" if c == n else f" ({c:,} events!)")) if t is not None
            else f"{p}: failed ({c})"
            for p, t, c in peers)
        r1 = f"{fastest[1] / ours:.1f}x ({fastest[0]})" if fastest else "-"
        r2 = f"{fastest[1] / info:.2f}x" if fastest and info else "-"
        itxt = f"{info:.3f}" if info else "-"
        print(f"| {fmt} | {n:,} | {ours:.3f} | {itxt} | {ptxt} | {r1} | {r2} |")


def main():
    if sys.argv[1] == "table":
        evade_bin = sys.argv[4] if len(sys.argv) > 4 and sys.argv[4] != "-" else None
        table(sys.argv[2], sys.argv[3], evade_bin, int(sys.argv[5]) if len(sys.argv) > 5 else 3,
              os.environ.get("BENCH_BASELINE"))
        return
    fmt, path, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
    for name, fn in READERS[fmt]:
        try:
            t, w, n = best(lambda: fn(path), repeats)
            print(json.dumps({"format": fmt, "reader": name, "events": n, "best_cpu_s": t, "best_wall_s": w}))
        except Exception as e:  # a peer that cannot read the file is reported, not fatal
            print(json.dumps({"format": fmt, "reader": name, "error": f"{type(e).__name__}: {e}"[:200]}))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
