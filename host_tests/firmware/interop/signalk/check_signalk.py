"""Compares what a SignalK server shows (its REST API's navigation tree, saved as JSON) with what
`ahrs run` sent it: the last SignalK delta and the last NMEA sentences of the run's file copy of both
outputs. Values from our deltas must equal the printed ones; those the server made of our NMEA
sentences must equal the printed degrees (per minute) converted to radians (per second).
Usage: check_signalk.py NAVIGATION.json SENT.txt DELTA_PROVIDER NMEA_PROVIDER"""
import json
import math
import sys

nav = json.load(open(sys.argv[1]))
lines = open(sys.argv[2], encoding="utf-8").read().splitlines()
delta_id, nmea_id = sys.argv[3], sys.argv[4]
errors = []


def by_source(node, provider):
    """The value the server holds for `node` from the provider's source ($source "<provider>.<...>")."""
    if node is None:
        return None
    values = node.get("values") or {}
    for src, v in values.items():
        if src.split(".")[0] == provider:
            return v.get("value")
    if str(node.get("$source", "")).split(".")[0] == provider:
        return node.get("value")
    return None


def near(what, got, want, tol=1e-9):
    if got is None:
        errors.append("%s: not shown by the server" % what)
    elif abs(got - want) > tol:
        errors.append("%s: the server shows %.9f, we sent %.9f" % (what, got, want))
    else:
        print("  %-34s %.6f (sent %.6f)" % (what, got, want))


last_delta = [json.loads(l) for l in lines if l.startswith("{")][-1]
sent = {v["path"]: v["value"] for v in last_delta["updates"][0]["values"]}
label = last_delta["updates"][0]["source"]["label"]
print("SignalK delta (source.label %s):" % label)
att = by_source(nav.get("attitude"), delta_id) or {}
for k in ("roll", "pitch", "yaw"):
    near("navigation.attitude." + k, att.get(k), sent["navigation.attitude"][k])
for p in ("headingMagnetic", "headingTrue", "rateOfTurn"):
    near("navigation." + p, by_source(nav.get(p), delta_id), sent["navigation." + p])

last = {}
for l in lines:
    if l.startswith("$"):
        last[l[3:6]] = l.split("*")[0].split(",")
print("NMEA 0183 (the server's parser):")
d2r = math.pi / 180.0
near("HDM -> navigation.headingMagnetic", by_source(nav.get("headingMagnetic"), nmea_id), float(last["HDM"][1]) * d2r)
near("HDT -> navigation.headingTrue", by_source(nav.get("headingTrue"), nmea_id), float(last["HDT"][1]) * d2r)
near("ROT -> navigation.rateOfTurn", by_source(nav.get("rateOfTurn"), nmea_id), float(last["ROT"][1]) * d2r / 60.0)
xdr = by_source(nav.get("attitude"), nmea_id)
if xdr is None:
    print("  XDR (PTCH, ROLL): this server's parser makes no navigation.attitude of them (not checked)")
else:
    near("XDR PTCH -> navigation.attitude.pitch", xdr.get("pitch"), float(last["XDR"][2]) * d2r, 1e-6)
    near("XDR ROLL -> navigation.attitude.roll", xdr.get("roll"), float(last["XDR"][6]) * d2r, 1e-6)
if errors:
    print("\n".join(errors))
    sys.exit(1)
