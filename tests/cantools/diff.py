#!/usr/bin/env python3
"""The cantools side of tvgw's differential codec test (tests/codec_cantools.rs).

One run per DBC. Reads a JSON request on stdin:
    {"dbc": PATH, "frames": [{"msg": NAME, "data": HEX}, ...], "encode_per_message": N, "seed": S}
and writes a JSON reply on stdout:
    {"cantools": VERSION,
     "warnings": [TEXT, ...],                  # everything cantools warned or logged while loading
     "decoded": [{"signals": {NAME: VALUE}} | {"error": TEXT}, ...],   # one per request frame
     "encoded": [{"msg": NAME, "data": HEX, "values": {NAME: VALUE}}, ...]}
With {"dbc": PATH, "load_only": true} it only loads the DBC and replies
    {"cantools": VERSION, "loaded": BOOL, "error": TEXT}.
The DBC is loaded in strict mode (overlapping or out-of-frame signals are errors) unless the
request says "strict": false (cantools' lenient load, as for its own test corpus); a DBC that
does not load then gets the load_only reply. Every full reply also lists the messages:
    "messages": [{"name": NAME, "id": N, "extended": BOOL, "length": N, "fd": BOOL,
                  "signals": [NAME, ...]}, ...]. Values are
physical (scaling applied, no value-table labels). Non-finite floats are sent as the strings
"nan", "inf", "-inf" because JSON has no such numbers. Encoded frames come from random physical
values on each signal's raw grid, within its range, one multiplexer branch at a time.
"""

import io
import json
import logging
import math
import random
import struct
import sys
import warnings

import cantools


def jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (int, float)):
        return v
    # NamedSignalValue or anything else: its number.
    return getattr(v, "value", v)


def raw_bounds(sig):
    """Raw integer interval of an integer signal, kept below 2**50 in magnitude so that the
    physical value maps back to the same raw value in floating point."""
    if sig.is_signed:
        lo, hi = -(2 ** (sig.length - 1)), 2 ** (sig.length - 1) - 1
    else:
        lo, hi = 0, 2 ** sig.length - 1
    lo, hi = max(lo, -(2 ** 50)), min(hi, 2 ** 50)
    if sig.minimum is not None and sig.maximum is not None and sig.minimum < sig.maximum:
        a = (sig.minimum - sig.offset) / sig.scale
        b = (sig.maximum - sig.offset) / sig.scale
        a, b = min(a, b), max(a, b)
        a, b = max(lo, math.ceil(a - 1e-9)), min(hi, math.floor(b + 1e-9))
        # A range the raw field cannot reach (some DBCs have one) leaves the raw field's own.
        if a <= b:
            lo, hi = a, b
    return lo, hi


def random_value(sig, rng):
    if sig.is_float:
        f = rng.uniform(-1e6, 1e6)
        if sig.length == 32:
            f = struct.unpack("<f", struct.pack("<f", f))[0]
        return f * sig.scale + sig.offset
    lo, hi = raw_bounds(sig)
    raw = rng.randint(lo, hi)
    return raw * sig.scale + sig.offset


def branch_values(msg, tree, rng, values):
    """Walk cantools' signal tree, choosing one multiplexer value at each switch."""
    for node in tree:
        if isinstance(node, str):
            values[node] = random_value(msg.get_signal_by_name(node), rng)
        else:
            for switch, branches in node.items():
                choice = rng.choice(sorted(branches))
                sig = msg.get_signal_by_name(switch)
                values[switch] = choice * sig.scale + sig.offset
                branch_values(msg, branches[choice], rng, values)


def main():
    req = json.load(sys.stdin)
    strict = req.get("strict", True)
    if req.get("load_only"):
        try:
            cantools.database.load_file(req["dbc"], strict=strict)
            reply = {"loaded": True, "error": ""}
        except Exception as e:  # noqa: BLE001 - the Rust side checks that it failed
            reply = {"loaded": False, "error": str(e)}
        reply["cantools"] = cantools.__version__
        json.dump(reply, sys.stdout)
        return
    log = io.StringIO()
    handler = logging.StreamHandler(log)
    handler.setLevel(logging.WARNING)
    logging.getLogger().addHandler(handler)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            db = cantools.database.load_file(req["dbc"], strict=strict)
        except Exception as e:  # noqa: BLE001 - reported to the Rust side
            if strict:
                raise
            json.dump({"cantools": cantools.__version__, "loaded": False, "error": str(e)}, sys.stdout)
            return
    found = [str(w.message) for w in caught] + [l for l in log.getvalue().splitlines() if l.strip()]

    messages = [
        {
            "name": m.name,
            "id": m.frame_id,
            "extended": bool(m.is_extended_frame),
            "length": m.length,
            "fd": bool(m.is_fd),
            "signals": [s.name for s in m.signals],
        }
        for m in db.messages
    ]
    decoded = []
    for fr in req["frames"]:
        try:
            msg = db.get_message_by_name(fr["msg"])
            out = msg.decode(bytes.fromhex(fr["data"]), decode_choices=False, scaling=True)
            decoded.append({"signals": {k: jsonable(v) for k, v in out.items()}})
        except Exception as e:  # noqa: BLE001 - reported to the Rust side verbatim
            decoded.append({"error": f"{type(e).__name__}: {e}"})

    rng = random.Random(req.get("seed", 1))
    encoded = []
    for msg in db.messages:
        for _ in range(req.get("encode_per_message", 0)):
            values = {}
            branch_values(msg, msg.signal_tree, rng, values)
            try:
                data = msg.encode(values, scaling=True, padding=False, strict=False)
            except Exception:  # noqa: BLE001 - e.g. overlapping signals overflow the frame
                continue
            encoded.append(
                {"msg": msg.name, "data": data.hex(), "values": {k: jsonable(v) for k, v in values.items()}}
            )

    json.dump(
        {
            "cantools": cantools.__version__,
            "loaded": True,
            "warnings": found,
            "messages": messages,
            "decoded": decoded,
            "encoded": encoded,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
