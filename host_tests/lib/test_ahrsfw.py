#!/usr/bin/env python3
"""The Python module ahrsfw against the program: test_ahrsfw.py [EMULATOR...] AHRS_PROGRAM
(cross builds: the program under qemu-user, e.g. qemu-aarch64 -L /usr/aarch64-linux-gnu build-arm64/firmware/ahrs)

1. ahrsfw.run over a BROAD file = `ahrs replay FILE --out EST.csv` on every row (quaternion to
   1e-6, flags equal), for each estimator (robust on two files);
2. Estimator.update() in a Python loop = ahrsfw.run (exactly), with timestamps, and with dt and
   6-axis against run(mag=None) on synthetic timestamps;
3. errors (bad name, shapes, duplicate timestamp) raise ValueError with the reason; help texts.
Prints one line per check; exits 1 on a failure."""
import glob
import os
import subprocess
import sys
import tempfile

import numpy as np

import ahrsfw

prog = sys.argv[1:]
broad = os.environ.get("AHRS_BROAD_DIR", "")
files = sorted(glob.glob(os.path.join(broad, "*.csv.gz")))
if len(files) < 2:
    print(f"SKIP: no BROAD files in AHRS_BROAD_DIR={broad!r}")
    sys.exit(0)
failed = 0


def check(ok, what):
    global failed
    print(("PASS: " if ok else "FAIL: ") + what)
    failed += 0 if ok else 1


def cli_estimates(path, name, tmp):
    out = os.path.join(tmp, "est.csv")
    subprocess.run([*prog, "replay", path, "--estimator", name, "--out", out, "-q"], check=True,
                   stdout=subprocess.DEVNULL)
    lines = [l for l in open(out) if not l.startswith("#")]
    hdr = lines[0].strip().split(",")
    d = np.loadtxt(lines[1:], delimiter=",", ndmin=2)  # NumPy's parser: fast under qemu-user too
    return d[:, [hdr.index(c) for c in ("qw", "qx", "qy", "qz")]], d[:, hdr.index("flags")].astype(np.uint32)


recs = {}
with tempfile.TemporaryDirectory() as tmp:
    for path, name in ((files[0], "robust"), (files[0], "ekf"), (files[0], "ekf+comp"), (files[-1], "robust")):
        if path not in recs:  # each file read once (reading is slow under qemu-user)
            recs[path] = ahrsfw.read_replay(path)
        rec = recs[path]
        res = ahrsfw.run(name, rec.t_s, rec.gyr, rec.acc, rec.mag, mag_state=rec.mag_state, mag_hold=rec.mag_hold)
        q, flags = cli_estimates(path, name, tmp)
        n = len(rec)
        diff = float(np.abs(q - res.quat).max()) if len(q) == n else float("inf")
        check(len(q) == n and diff <= 1e-6 and bool((flags == res.flags).all()),
              f"{os.path.basename(path)} {name}: run() = ahrs replay --out on all {n} rows "
              f"(max |dq| {diff:.2g} <= 1e-6, flags equal)")

    rec = recs[files[0]]
    res = ahrsfw.run("robust", rec.t_s, rec.gyr, rec.acc, rec.mag, mag_state=rec.mag_state)
    est = ahrsfw.Estimator("robust", rate_hz=rec.rate_hz)
    g, a, m, t = rec.gyr.tolist(), rec.acc.tolist(), rec.mag.tolist(), rec.t_s.tolist()
    loop = np.array([est.update(g[i], a[i], m[i], t_s=t[i]) for i in range(len(t))], dtype=np.float32)
    check(bool((loop == res.quat).all()), f"Estimator.update(t_s=...) loop = run() on all {len(t)} rows, exactly")
    check(est.flags == int(res.flags[-1]) and est.health.flags == est.flags, "Estimator.flags/health = run()'s last flags")

    # dt steps and 6-axis: synthetic timestamps k / rate, mag None on both sides.
    k = 20000
    ts = np.arange(k) / 200.0
    est = ahrsfw.Estimator("robust", rate_hz=200.0)
    gl, al = rec.gyr[:k].tolist(), rec.acc[:k].tolist()
    loop = np.array([est.update(gl[i], al[i]) for i in range(k)], dtype=np.float32)
    res6 = ahrsfw.run("robust", ts, rec.gyr[:k], rec.acc[:k])
    check(bool((loop == res6.quat).all()), "Estimator.update() with dt = 1/rate_hz, 6-axis = run(mag=None) on timestamps k/rate")
    check(bool((res6.flags & ahrsfw.FLAG_NO_HEADING).all()), "robust 6-axis: every sample flagged FLAG_NO_HEADING")
    ekf6 = ahrsfw.run("ekf", ts, rec.gyr[:k], rec.acc[:k])
    check(bool((ekf6.flags & ahrsfw.FLAG_INITIALISING).all()), "ekf 6-axis: initialising throughout (TRIAD needs the field)")

    rmse = ahrsfw.broad_rmse(res.quat, rec.ref_q, rec.moving)
    check(0.0 < rmse["total_deg"] < 10.0 and rmse["n"] > 1000, f"broad_rmse: total {rmse['total_deg']:.3f} deg over {rmse['n']} samples")


def raises(f, text):
    try:
        f()
    except ValueError as e:
        return text in str(e)
    return False


check(raises(lambda: ahrsfw.Estimator("vqf"), "expected ekf|ekf+comp|robust, found 'vqf'"), "unknown name: ValueError naming the choices")
check(raises(lambda: ahrsfw.Estimator("robust", rate_hz=0), "rate_hz"), "rate_hz 0: ValueError")
check(raises(lambda: ahrsfw.run("robust", np.zeros(3), np.zeros((3, 2)), np.zeros((3, 3))), "gyr: expected an (N, 3) array"), "bad shape: ValueError")
check(raises(lambda: ahrsfw.run("robust", np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))), "row 2"), "duplicate timestamp: ValueError with the row")
check(raises(lambda: ahrsfw.read_replay("/nonexistent.csv"), "/nonexistent.csv"), "missing file: ValueError with the path")
e = ahrsfw.Estimator()
e.update((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), t_s=1.0)
check(raises(lambda: e.update((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), t_s=1.0), "within 1 ns"), "update() duplicate t_s: ValueError")
check(all(s in (ahrsfw.__doc__ or "") for s in ("rad/s", "m/s^2", "uT", "ENU")) and "body -> ENU" in ahrsfw.RunResult.quat.__doc__
      and "rad/s" in ahrsfw.Estimator.update.__doc__, "docstrings give units and frames")
print(f"{failed} failed")
sys.exit(1 if failed else 0)
