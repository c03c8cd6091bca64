"""Check evade's MCAP (ROS 2 bag) reader and writer against the reference Python packages,
`mcap` and `mcap-ros2-support` (pip install mcap mcap-ros2-support), which decode CDR from the
schema text alone. Not needed by the Rust tests; run by hand:

    python3 scripts/check_mcap.py target/debug/evade RECORDING

1. `evade convert RECORDING out.mcap`, then every message decoded with mcap-ros2-support (from
   the ros2msg schema evade wrote) must give the events `evade convert out.mcap out.txt` gives.
2. An MCAP file written by mcap-ros2-support, with `dvs_msgs/msg/EventArray` on one topic and
   `event_camera_msgs/msg/EventPacket` (`mono`, `trigger`) on two others, must read in evade
   as the events the script put in.

Prints one line per check and exits non-zero on a mismatch."""

import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
SEP = "=" * 80 + "\n"
EVENT_ARRAY = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nEvent[] events\n"
    + SEP + "MSG: dvs_msgs/Event\nuint16 x\nuint16 y\nbuiltin_interfaces/Time ts\nbool polarity\n"
    + SEP + "MSG: std_msgs/Header\n" + HEADER
    + SEP + "MSG: builtin_interfaces/Time\n" + TIME
)
EVENT_PACKET = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nuint64 seq\nuint64 time_base\n"
    "string encoding\nbool is_bigendian\nuint8[] events\n"
    + SEP + "MSG: std_msgs/Header\n" + HEADER
    + SEP + "MSG: builtin_interfaces/Time\n" + TIME
)


def run(*args):
    subprocess.run(args, check=True, capture_output=True)


def text_events(evade, path, tmp, topic=""):
    """The (t_us, x, y, p) events evade reads from `path`, through its text writer."""
    out = Path(tmp) / (Path(path).stem + topic.replace("/", "_") + ".txt")
    run(evade, "convert", f"{path}{'#' + topic if topic else ''}", str(out))
    events = []
    for line in out.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        t, x, y, p = line.split()
        events.append((round(float(t) * 1e6), int(x), int(y), int(p)))
    return events


def check_writer(evade, recording, tmp):
    out = Path(tmp) / "evade.mcap"
    run(evade, "convert", recording, str(out))
    got = []
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert schema.name == "dvs_msgs/msg/EventArray", schema.name
            assert channel.message_encoding == "cdr"
            for e in msg.events:
                t = e.ts.sec * 1_000_000 + e.ts.nanosec // 1000
                got.append((t, e.x, e.y, 1 if e.polarity else 0))
    want = text_events(evade, out, tmp)
    ok = got == want
    print(f"writer: {len(got)} events decoded by mcap-ros2-support, {len(want)} by evade:",
          "same" if ok else "DIFFERENT")
    return ok


def mono(on, y, x, dt):
    return (on << 63 | y << 48 | x << 32 | dt).to_bytes(8, "little")


def check_reader(evade, tmp):
    path = Path(tmp) / "python.mcap"
    arrays, monos = [], []
    with open(path, "wb") as f:
        w = Writer(f)
        sa = w.register_msgdef("dvs_msgs/msg/EventArray", EVENT_ARRAY)
        sp = w.register_msgdef("event_camera_msgs/msg/EventPacket", EVENT_PACKET)
        for k in range(20):
            evs = []
            for i in range(50):
                t = 7_000_000 + (k * 50 + i) * 37
                e = (t, (i * 13 + k) % 346, (i * 7) % 260, (i + k) % 2)
                arrays.append(e)
                evs.append({"x": e[1], "y": e[2], "ts": {"sec": t // 1_000_000,
                            "nanosec": t % 1_000_000 * 1000}, "polarity": bool(e[3])})
            last = arrays[-1][0]
            hdr = {"stamp": {"sec": last // 1_000_000, "nanosec": last % 1_000_000 * 1000},
                   "frame_id": "dvs"}
            w.write_message("/dvs/events", sa, {"header": hdr, "height": 260, "width": 346,
                                                "events": evs}, log_time=last * 1000)
            base = 9_000_000_000 + k * 1_000_000
            words = b""
            for i in range(30):
                dt = i * 20_000 + 1_500
                e = ((base + dt) // 1000, (i * 11) % 640, (i * 5) % 480, i % 2)
                monos.append(e)
                words += mono(e[3], e[2], e[1], dt)
            pkt = {"header": {"stamp": {"sec": base // 10**9, "nanosec": base % 10**9},
                              "frame_id": "cam"},
                   "height": 480, "width": 640, "seq": k, "time_base": base,
                   "encoding": "mono", "is_bigendian": False, "events": words}
            w.write_message("/event_camera/events", sp, pkt, log_time=base)
            trig = dict(pkt, encoding="trigger", events=(1 << 63 | 5_000).to_bytes(8, "little"))
            w.write_message("/event_camera/triggers", sp, trig, log_time=base)
        w.finish()
    ok = True
    for topic, want in [("/dvs/events", arrays), ("/event_camera/events", monos)]:
        got = text_events(evade, path, tmp, topic)
        same = got == want
        ok &= same
        print(f"reader {topic}: {len(got)} events read by evade, {len(want)} written:",
              "same" if same else "DIFFERENT")
    info = subprocess.run([evade, "info", "--json", str(path) + "#/event_camera/triggers"],
                          check=True, capture_output=True, text=True).stdout
    same = '"special":20' in info and '"events":0' in info
    ok &= same
    print("reader /event_camera/triggers: 20 trigger edges:", "yes" if same else "NO")
    return ok


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    evade, recording = sys.argv[1], sys.argv[2]
    with tempfile.TemporaryDirectory() as tmp:
        ok = check_writer(evade, recording, tmp)
        ok &= check_reader(evade, tmp)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
