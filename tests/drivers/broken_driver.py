"""A deliberately broken coils driver in plain zenoh: its acknowledgement lacks a field (wrong
reply schema) and it declares no liveliness token. The conformance suite must say so.

Usage: python broken_driver.py ENDPOINT RIG   (prints "ready"; stops on SIGTERM)
"""

import json
import signal
import sys
import threading

import zenoh

LIMITS = {
    "schema_version": 1,
    **{
        name: {"schema_version": 1, "min": lo, "max": hi}
        for name, lo, hi in (
            ("bias_current_a", -0.5, 0.5),
            ("short_current_a", -0.5, 0.5),
            ("pulse_start_after_pi_s", 0.0, 0.5),
            ("pulse_duration_s", 0.0, 0.05),
        )
    },
}


def command(query):
    request = json.loads(query.payload.to_bytes())
    request.pop("pulse_enabled", None)  # the schema violation
    query.reply(query.key_expr, json.dumps(request))


def main():
    endpoint, rig = sys.argv[1], sys.argv[2]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with zenoh.open(conf) as session:
        keep = [
            session.declare_queryable(f"gctl/{rig}/coils/cmd", command),
            session.declare_queryable(
                f"gctl/{rig}/coils/limits", lambda q: q.reply(q.key_expr, json.dumps(LIMITS))
            ),
            session.declare_queryable(
                f"gctl/{rig}/coils/info",
                lambda q: q.reply(
                    f"gctl/{rig}/coils/info", json.dumps({"schema_version": 1, "node": "broken"})
                ),
            ),
        ]
        print("ready", flush=True)
        while not stop.wait(0.1):
            pass
        keep.clear()


if __name__ == "__main__":
    main()
