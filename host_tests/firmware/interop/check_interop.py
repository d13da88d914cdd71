#!/usr/bin/env python3
"""Compares what independent clients decoded (node-mavlink, gpsd) with the estimate CSV of the same run.

The expected attitude is computed here from the estimate CSV of `ahrs run` (body -> ENU quaternion,
or the compensated ZYX Euler angles in ENU; the body frame is the sensor's turned by the mount, FRD
with the default config) in plain Python, independently of the firmware's C++ code:
  R_nb = R_NED<-ENU * R(q_body_enu)
  roll = atan2(R21, R22), pitch = -asin(R20), yaw = atan2(R10, R00).

  check_interop.py mavlink DECODED.jsonl EST.csv [--min N]
  check_interop.py gpsd GPSPIPE.json EST.csv [--min N]
"""
import argparse
import json
import math
import sys


NED_FROM_ENU = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]


def mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def quat_to_matrix(q):
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def euler_to_matrix(rpy_deg):
    r, p, y = (math.radians(a) for a in rpy_deg)
    rx = [[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]]
    ry = [[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]]
    rz = [[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]]
    return mul(rz, mul(ry, rx))


def body_ned(r_enu):
    r = mul(NED_FROM_ENU, r_enu)
    roll = math.atan2(r[2][1], r[2][2])
    pitch = -math.asin(max(-1.0, min(1.0, r[2][0])))
    yaw = math.atan2(r[1][0], r[0][0])
    return r, roll, pitch, yaw


def load_estimates(path, compensated):
    rows = []
    header = None
    with open(path) as f:
        for line in f:
            if line.startswith('#'):
                continue
            if header is None:
                header = line.strip().split(',')
                continue
            v = dict(zip(header, line.strip().split(',')))
            flags = int(v['flags'])
            if flags & 1:  # initialising: not streamed
                continue
            if compensated:
                r_enu = euler_to_matrix([float(v['roll_comp_deg']), float(v['pitch_comp_deg']), float(v['yaw_comp_deg'])])
            else:
                r_enu = quat_to_matrix([float(v[k]) for k in ('qw', 'qx', 'qy', 'qz')])
            rows.append((float(v['t_s']), body_ned(r_enu)))
    return rows


def angdiff_deg(a, b):
    d = (a - b + 180.0) % 360.0 - 180.0
    return abs(d)


def check_mavlink(args):
    est = load_estimates(args.estimates, args.compensated)
    times = [t for t, _ in est]
    import bisect
    summary = None
    att, attq, hb = [], [], []
    seqs = []
    with open(args.decoded) as f:
        for line in f:
            o = json.loads(line)
            if 'summary' in o:
                summary = o['summary']
                continue
            seqs.append(o['seq'])
            if o['magic'] != 0xFD:
                return fail('packet with magic %r (not MAVLink v2)' % o['magic'])
            if o['sysid'] != args.sysid or o['compid'] != args.compid:
                return fail('ids %d/%d, expected %d/%d' % (o['sysid'], o['compid'], args.sysid, args.compid))
            {30: att, 31: attq, 0: hb}.get(o['msgid'], []).append(o)
    if summary is None:
        return fail('decoder summary missing')
    print('node-mavlink: %s' % json.dumps(summary))
    if summary['crcErrors'] != 0:
        return fail('%d CRC errors' % summary['crcErrors'])
    unknown = set(summary['counts']) - {'0', '30', '31', '105'}
    if unknown:
        return fail('unexpected message ids %s' % sorted(unknown))
    if len(att) < args.min or len(attq) < args.min:
        return fail('only %d ATTITUDE / %d ATTITUDE_QUATERNION (expected >= %d)' % (len(att), len(attq), args.min))
    if not hb:
        return fail('no HEARTBEAT')
    # sequence numbers increase by one (mod 256) from packet to packet
    gaps = sum(1 for a, b in zip(seqs, seqs[1:]) if (a + 1) % 256 != b)
    if gaps:
        return fail('%d sequence discontinuities' % gaps)
    worst = 0.0
    worst_q = 0.0
    for a, q in zip(att, attq):
        if a['timeBootMs'] != q['timeBootMs']:
            return fail('ATTITUDE / ATTITUDE_QUATERNION pairs out of step')
        t = a['timeBootMs'] / 1000.0
        j = bisect.bisect_left(times, t)
        i = min((k for k in (j - 1, j) if 0 <= k < len(times)), key=lambda k: abs(times[k] - t))
        if abs(times[i] - a['timeBootMs'] / 1000.0) > 0.0011:
            return fail('no estimate row at t = %.3f s' % (a['timeBootMs'] / 1000.0))
        r, roll, pitch, yaw = est[i][1]
        d = max(angdiff_deg(math.degrees(a['roll']), math.degrees(roll)),
                angdiff_deg(math.degrees(a['pitch']), math.degrees(pitch)),
                angdiff_deg(math.degrees(a['yaw']), math.degrees(yaw)))
        worst = max(worst, d)
        rq = quat_to_matrix([q['q1'], q['q2'], q['q3'], q['q4']])
        # small-angle difference of the two rotations: ||Rq - R||_F / sqrt(2) [rad] (acos of the
        # trace is too coarse near 1 for float32 input)
        fro = math.sqrt(sum((rq[i][j] - r[i][j]) ** 2 for i in range(3) for j in range(3)))
        ang = math.degrees(fro / math.sqrt(2.0))
        worst_q = max(worst_q, ang)
    print('compared %d ATTITUDE + ATTITUDE_QUATERNION pairs with the estimates: worst Euler diff %.4f deg, '
          'worst quaternion angle %.4f deg' % (len(att), worst, worst_q))
    if worst > args.tol or worst_q > args.tol:
        return fail('values differ from the estimates by more than %.3f deg' % args.tol)
    print('OK')
    return 0


def check_gpsd(args):
    est = load_estimates(args.estimates, args.compensated)
    exp = [(math.degrees(y) % 360.0, math.degrees(p), math.degrees(r)) for _, (_, r, p, y) in est]
    atts = []
    with open(args.decoded) as f:
        for line in f:
            line = line.strip()
            if not line.startswith('{'):
                continue
            o = json.loads(line)
            if o.get('class') == 'ATT' and all(k in o for k in ('heading', 'pitch', 'roll')):
                atts.append(o)
    print('gpsd: %d ATT reports with heading, pitch, roll' % len(atts))
    if len(atts) < args.min:
        return fail('only %d ATT reports (expected >= %d)' % (len(atts), args.min))
    # Each output slot sends $HCHDT then $PTNTHTM with the same heading. gpsd reports an ATT for
    # both; the one after $HCHDT carries the new heading with the previous slot's pitch/roll.
    # So: every report's heading matches an estimate, and each report that repeats the previous
    # report's heading (the $PTNTHTM one) matches an estimate row in heading, pitch and roll.
    worst_h = 0.0
    worst = 0.0
    full = 0
    for k, o in enumerate(atts):
        h, p, r = o['heading'], o['pitch'], o['roll']
        worst_h = max(worst_h, min(angdiff_deg(e[0], h) for e in exp))
        if k > 0 and atts[k - 1]['heading'] == h:
            full += 1
            d = min(max(angdiff_deg(e[0], h), abs(e[1] - p), abs(e[2] - r)) for e in exp)
            worst = max(worst, d)
    print('heading of every ATT report within %.4f deg of an estimate; %d $PTNTHTM reports matched an estimate '
          'row within %.4f deg in heading, pitch and roll' % (worst_h, full, worst))
    if full < args.min // 2:
        return fail('only %d complete $PTNTHTM reports' % full)
    worst = max(worst, worst_h)
    if worst > args.tol:
        return fail('an ATT report matches no estimate within %.3f deg' % args.tol)
    print('OK')
    return 0


def fail(msg):
    print('FAIL: ' + msg)
    return 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('mode', choices=['mavlink', 'gpsd'])
    ap.add_argument('decoded')
    ap.add_argument('estimates')
    ap.add_argument('--min', type=int, default=50)
    ap.add_argument('--tol', type=float, default=None)
    ap.add_argument('--sysid', type=int, default=1)
    ap.add_argument('--compid', type=int, default=200)
    ap.add_argument('--compensated', action='store_true', help='compare with the compensated Euler columns')
    args = ap.parse_args()
    if args.mode == 'mavlink':
        if args.tol is None:
            args.tol = 0.01  # float32 on the wire vs CSV digits
        return check_mavlink(args)
    if args.tol is None:
        args.tol = 0.051  # one decimal in the sentences
    return check_gpsd(args)


if __name__ == '__main__':
    sys.exit(main())
