#!/usr/bin/env python3
"""Speed of the Python module against the program, in one run on one file:
    scripts/python lib/python/bench_ahrsfw.py [FILE.csv.gz] [--program build/firmware/ahrs] [--repeat 5]
Prints per sample the CPU time (user + system, best of --repeat): `ahrs replay FILE --out EST.csv` (wall time of the process:
read, estimate, write), ahrsfw.read_replay + ahrsfw.run (the same work less the CSV writing),
ahrsfw.run alone, and Estimator.update() called from a Python loop (per call), with the ratios the
issue bounds (batch <= 1.2x the CLI per sample; update() <= 3 us per call)."""
import argparse
import glob
import os
import resource
import subprocess
import tempfile
import time

import ahrsfw

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))
ap = argparse.ArgumentParser()
ap.add_argument("file", nargs="?", default=None)
ap.add_argument("--program", default=os.path.join(root, "build", "firmware", "ahrs"))
ap.add_argument("--repeat", type=int, default=5)
a = ap.parse_args()
path = a.file or sorted(glob.glob(os.path.join(os.environ.get("AHRS_BROAD_DIR", root + "/../shared/data/broad"), "02_*.csv.gz")))[0]


def cpu():  # CPU seconds of this process and its finished children (a loaded machine moves wall time)
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def best(f):
    t = []
    for _ in range(a.repeat):
        t0 = cpu()
        f()
        t.append(cpu() - t0)
    return min(t)


rec = ahrsfw.read_replay(path)
n = len(rec)
with tempfile.TemporaryDirectory() as tmp:
    out = os.path.join(tmp, "est.csv")
    cli = best(lambda: subprocess.run([a.program, "replay", path, "--out", out, "-q"], check=True,
                                      stdout=subprocess.DEVNULL))


def batch():
    r = ahrsfw.read_replay(path)
    ahrsfw.run("robust", r.t_s, r.gyr, r.acc, r.mag, mag_state=r.mag_state, mag_hold=r.mag_hold)


full = best(batch)
run_only = best(lambda: ahrsfw.run("robust", rec.t_s, rec.gyr, rec.acc, rec.mag, mag_state=rec.mag_state))
g, acc, m = rec.gyr.tolist(), rec.acc.tolist(), rec.mag.tolist()


def loop():
    e = ahrsfw.Estimator("robust", rate_hz=rec.rate_hz)
    u = e.update
    for i in range(n):
        u(g[i], acc[i], m[i])


upd = best(loop)
t = rec.t_s.tolist()


def loop_t():
    e = ahrsfw.Estimator("robust", rate_hz=rec.rate_hz)
    u = e.update
    for i in range(n):
        u(g[i], acc[i], m[i], t_s=t[i])


upd_t = best(loop_t)
ns = 1e9 / n
print(f"file: {os.path.basename(path)} ({n} samples), CPU time (user + system), best of {a.repeat}")
print(f"ahrs replay FILE --out EST.csv (process)      : {cli * ns:8.0f} ns/sample")
print(f"ahrsfw.read_replay + ahrsfw.run               : {full * ns:8.0f} ns/sample  ({full / cli:.2f}x the CLI; bound 1.2x)")
print(f"ahrsfw.run alone (arrays in memory)           : {run_only * ns:8.0f} ns/sample  ({run_only / cli:.2f}x the CLI)")
print(f"Estimator.update(gyr, acc, mag) Python loop   : {upd * ns / 1000:8.2f} us/call    (bound 3 us)")
print(f"Estimator.update(gyr, acc, mag, t_s=t)        : {upd_t * ns / 1000:8.2f} us/call    (bound 3 us)")
