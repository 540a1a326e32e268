#!/usr/bin/env python3
"""Where the line-of-sight setting of the benchmark detector changes the result.

Reads the episodes.jsonl of three `sfco-sim eval` runs of one split that differ only
in `--line-of-sight` (off, seen, all) and the data folder, and reports:

- SR / SPL / OSR / steps per variant;
- for each of seen and all against off: the episodes that succeed in one and fail in
  the other (both ways), and for each flip the stage at which the two trajectories part:
  the first move (they differ from step 0), mid-route, or the same path with a different
  stop (one trajectory is a prefix of the other);
- (REVERIE) whether the target object was reported sooner: per step, whether the
  `all` detector reports the target object (the target is annotated at the robot's
  viewpoint, or at one of its line-of-sight (`visible`) viewpoints and its triangulated
  position lies within --range-m, as sim/src/detector.rs does), against `off` (annotated
  at the robot's own viewpoint); the failing side's oracle success (passed a viewpoint
  that annotates the target);
- (REVERIE) over all episodes: the step at which the target is first reported with
  `all` and with `off`, both on each run's own trajectory and on the `off` trajectory.
- With --log VARIANT=FILE (stderr of a run with RUST_LOG=sfco_edge::episode=debug):
  the step at which the edge's goal label first appears in the labels it was given.

The triangulation repeats sim/src/scan.rs (least-squares ray intersection, fallback
range along the rays, projection into the 3 m balls around the annotating viewpoints).

Usage:
  python3 scripts/line_of_sight.py --data ../shared/data --task reverie \
      --off RUN_OFF --seen RUN_SEEN --all RUN_ALL [--log all=FILE ...] [--json OUT]

Python 3 standard library only.
"""
import argparse
import collections
import json
import math
import os
import re
import statistics
import sys

IMAGE_W, IMAGE_H, VFOV_DEG = 640.0, 480.0, 60.0
FOCAL_PX = (IMAGE_H / 2.0) / math.tan(math.radians(VFOV_DEG) / 2.0)
VARIANTS = ("off", "seen", "all")


# --------------------------------------------------------------------------- geometry
def sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def pixel_ray(view, right_px, up_px):
    vh = (view % 12) * math.radians(30.0)
    ve = (view // 12 - 1) * math.radians(30.0)
    sh, ch = math.sin(vh), math.cos(vh)
    se, ce = math.sin(ve), math.cos(ve)
    fwd = [sh * ce, ch * ce, se]
    right = [ch, -sh, 0.0]
    up = [-sh * se, -ch * se, ce]
    r, u = right_px / FOCAL_PX, up_px / FOCAL_PX
    return [fwd[k] + r * right[k] + u * up[k] for k in range(3)]


def unit_direction(d):
    """direction(heading_of(d), elevation_of(d)) of sim/src/geom.rs: d normalised."""
    h = math.atan2(d[0], d[1])
    e = math.atan2(d[2], math.hypot(d[0], d[1]))
    return [math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)]


def sighting_ray(obj):
    best = None
    for v, b in zip(obj.get("visible_pos", []), obj.get("bbox2d", [])):
        cx = b[0] + b[2] / 2.0 - IMAGE_W / 2.0
        cy = b[1] + b[3] / 2.0 - IMAGE_H / 2.0
        key = (cx * cx + cy * cy, v)
        if best is None or key < best[0]:
            best = (key, v, b)
    if best is None:
        return None
    _, v, b = best
    d = pixel_ray(v, b[0] + b[2] / 2.0 - IMAGE_W / 2.0, IMAGE_H / 2.0 - (b[1] + b[3] / 2.0))
    return unit_direction(d)


def sym_min_eigenvalue(a):
    """Smallest eigenvalue of a symmetric 3x3 matrix (closed form)."""
    p1 = a[0][1] ** 2 + a[0][2] ** 2 + a[1][2] ** 2
    if p1 == 0:
        return min(a[0][0], a[1][1], a[2][2])
    q = (a[0][0] + a[1][1] + a[2][2]) / 3.0
    p2 = sum((a[i][i] - q) ** 2 for i in range(3)) + 2 * p1
    p = math.sqrt(p2 / 6.0)
    b = [[(a[i][j] - (q if i == j else 0.0)) / p for j in range(3)] for i in range(3)]
    det = (b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
           - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
           + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]))
    r = max(-1.0, min(1.0, det / 2.0))
    phi = math.acos(r) / 3.0
    e1 = q + 2 * p * math.cos(phi)
    e3 = q + 2 * p * math.cos(phi + 2 * math.pi / 3)
    return min(e1, e3, 3 * q - e1 - e3)


def solve3(a, b):
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(3):
        piv = max(range(c, 3), key=lambda r: abs(m[r][c]))
        if abs(m[piv][c]) < 1e-12:
            return None
        m[c], m[piv] = m[piv], m[c]
        for r in range(3):
            if r != c:
                f = m[r][c] / m[c][c]
                for k in range(c, 4):
                    m[r][k] -= f * m[c][k]
    return [m[i][3] / m[i][i] for i in range(3)]


def triangulate(rays, fallback_m=1.5, max_sight_m=3.0):
    """rays: [(position, unit direction)]; as sim/src/scan.rs `triangulate`."""
    x = None
    if len(rays) >= 2:
        a = [[0.0] * 3 for _ in range(3)]
        b = [0.0] * 3
        for p, d in rays:
            m = [[(1.0 if i == j else 0.0) - d[i] * d[j] for j in range(3)] for i in range(3)]
            for i in range(3):
                for j in range(3):
                    a[i][j] += m[i][j]
                b[i] += sum(m[i][j] * p[j] for j in range(3))
        if sym_min_eigenvalue(a) >= 1e-3 * len(rays):
            x = solve3(a, b)
            if x is not None and not all(
                    sum(o * dd for o, dd in zip(sub(x, p), d)) > 0.0 for p, d in rays):
                x = None
    if x is None:
        n = max(len(rays), 1)
        x = [sum(p[k] + fallback_m * d[k] for p, d in rays) / n for k in range(3)]
    centres = [p for p, _ in rays]

    def inside(y):
        return all(norm(sub(y, c)) <= max_sight_m for c in centres)

    if inside(x):
        return x
    r_in = max_sight_m * (1.0 - 1e-9)
    for _ in range(1000):
        for c in centres:
            off = sub(x, c)
            d = norm(off)
            if d > r_in:
                s = r_in / d
                x = [c[k] + off[k] * s for k in range(3)]
        if inside(x):
            break
    return x


class Scan:
    def __init__(self, data, scan_id):
        with open(os.path.join(data, "mp3d", "connectivity", f"{scan_id}_connectivity.json")) as f:
            entries = json.load(f)
        self.pos, self.visible = {}, collections.defaultdict(set)
        ids = [e["image_id"] for e in entries]
        for e in entries:
            if e["included"]:
                p = e["pose"]
                self.pos[e["image_id"]] = [p[3], p[7], p[11]]
        for e in entries:
            if not e["included"]:
                continue
            for j, vis in enumerate(e["visible"]):
                if vis and ids[j] in self.pos and ids[j] != e["image_id"]:
                    self.visible[e["image_id"]].add(ids[j])
        with open(os.path.join(data, "reverie", "bbox", f"{scan_id}.json")) as f:
            boxes = json.load(f)
        self.annotated = collections.defaultdict(set)  # object id -> viewpoints
        rays = collections.defaultdict(list)
        for vp, objs in boxes.items():
            if vp not in self.pos:
                continue
            for oid, obj in objs.items():
                d = sighting_ray(obj)
                if d is None:
                    continue
                self.annotated[str(oid)].add(vp)
                rays[str(oid)].append((vp, d))
        self.rays = rays
        self._obj_pos = {}

    def obj_pos(self, oid):
        if oid not in self._obj_pos:
            rs = sorted(self.rays.get(oid, []))
            self._obj_pos[oid] = triangulate([(self.pos[v], d) for v, d in rs]) if rs else None
        return self._obj_pos[oid]

    def reported_off(self, vp, oid):
        return vp in self.annotated.get(oid, ())

    def reported_all(self, vp, oid, range_m):
        ann = self.annotated.get(oid, set())
        if vp in ann:
            return True
        if vp not in self.pos or not (self.visible[vp] & ann):
            return False
        p = self.obj_pos(oid)
        return p is not None and norm(sub(p, self.pos[vp])) <= range_m


# --------------------------------------------------------------------------- inputs
def load_run(folder):
    out = {}
    with open(os.path.join(folder, "episodes.jsonl")) as f:
        for line in f:
            e = json.loads(line)
            out[e["instr_id"]] = e
    return out


def viewpoints(e):
    """Viewpoint per step (trajectory entries, consecutive repeats collapsed)."""
    seq = []
    for vp, *_ in e["record"]["trajectory"]:
        if not seq or seq[-1] != vp:
            seq.append(vp)
    return seq


LOG_RE = re.compile(r'step episode="([^"]+)" step=(\d+) at="([^"]+)".*? goal="([^"]*)".*? seen=\[(.*?)\] decision=')


def load_log(path):
    """agent_episode -> {step: (goal, [labels])}"""
    out = collections.defaultdict(dict)
    strip = re.compile(r"\x1b\[[0-9;]*m")
    with open(path, errors="replace") as f:
        for line in f:
            if "step episode=" not in line:
                continue
            m = LOG_RE.search(strip.sub("", line))
            if not m:
                continue
            labels = re.findall(r'"([^"]*)"', m.group(5))
            out[m.group(1)][int(m.group(2))] = (m.group(4), labels)
    return out


def first_goal_label_step(log, e):
    steps = log.get(e["record"].get("agent_episode"), {})
    for k in sorted(steps):
        goal, labels = steps[k]
        if goal and goal in labels:
            return k
    return None


def goal_label_by(log, e, step):
    """True when the edge's goal label was among the labels given at some step <= step
    (None without a log line for the episode)."""
    steps = log.get(e["record"].get("agent_episode"))
    if not steps:
        return None
    return any(goal and goal in labels for k, (goal, labels) in steps.items() if k <= step)


def divergence(a, b):
    """(stage, step): 'same', 'prefix' (same path, one stops elsewhere along it),
    'first-move' (differ at step 1, i.e. the decision at step 0), 'mid-route'."""
    n = min(len(a), len(b))
    k = next((i for i in range(n) if a[i] != b[i]), None)
    if k is None:
        return ("same" if len(a) == len(b) else "prefix"), n - 1
    return ("first-move" if k == 1 else "mid-route"), k - 1  # k == 0 cannot happen (same start)


def first_true(seq, pred):
    return next((i for i, v in enumerate(seq) if pred(v)), None)


def pct(n, d):
    return f"{100.0 * n / d:.1f} %" if d else "-"


def med(xs):
    return statistics.median(xs) if xs else float("nan")


# --------------------------------------------------------------------------- analysis
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--task", choices=("reverie", "r2r"), required=True)
    ap.add_argument("--off", required=True)
    ap.add_argument("--seen", required=True)
    ap.add_argument("--all", required=True, dest="all_")
    ap.add_argument("--split-file", help="REVERIE split (default: reverie/REVERIE_val_seen.json)")
    ap.add_argument("--range-m", type=float, default=5.0)
    ap.add_argument("--log", action="append", default=[], help="VARIANT=FILE, debug stderr of that run")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()

    runs = {"off": load_run(args.off), "seen": load_run(args.seen), "all": load_run(args.all_)}
    ids = sorted(set(runs["off"]) & set(runs["seen"]) & set(runs["all"]))
    if len(ids) != len(runs["off"]):
        print(f"warning: {len(ids)} common episodes of {len(runs['off'])}", file=sys.stderr)
    logs = {}
    for spec in args.log:
        v, _, path = spec.partition("=")
        logs[v] = load_log(path)
    seqs = {v: {i: viewpoints(runs[v][i]) for i in ids} for v in VARIANTS}
    result = {"task": args.task, "episodes": len(ids), "variants": {}, "flips": {}}

    print(f"# {args.task}: {len(ids)} episodes\n")
    print("| variant | SR | SPL | OSR | steps | success but OSR-only lost |")
    print("|---|---|---|---|---|---|")
    for v in VARIANTS:
        r = runs[v]
        sr = 100 * statistics.mean(r[i]["success"] for i in ids)
        spl = 100 * statistics.mean(r[i]["spl"] for i in ids)
        osr = 100 * statistics.mean(r[i]["oracle_success"] for i in ids)
        steps = statistics.mean(r[i]["record"]["steps"] for i in ids)
        ofail = sum(r[i]["oracle_success"] and not r[i]["success"] for i in ids)
        result["variants"][v] = dict(SR=sr, SPL=spl, OSR=osr, steps=steps, oracle_not_success=ofail)
        print(f"| {v} | {sr:.2f} | {spl:.2f} | {osr:.2f} | {steps:.2f} | {ofail} |")
    print()

    target = {}
    scans = {}
    if args.task == "reverie":
        split = args.split_file or os.path.join(args.data, "reverie", "REVERIE_val_seen.json")
        with open(split) as f:
            for ep in json.load(f):
                for k in range(len(ep["instructions"])):
                    target[f"{ep['id']}_{k}"] = (ep["scan"], str(ep["objId"]))

        def scan_of(i):
            s = target[i][0]
            if s not in scans:
                scans[s] = Scan(args.data, s)
            return scans[s]

        def rep_all(i, vp):
            return scan_of(i).reported_all(vp, target[i][1], args.range_m)

        def rep_off(i, vp):
            return scan_of(i).reported_off(vp, target[i][1])

    for x in ("seen", "all"):
        flips = {"gain": [], "loss": []}
        for i in ids:
            a, b = runs[x][i], runs["off"][i]
            if a["success"] and not b["success"]:
                flips["gain"].append(i)
            elif b["success"] and not a["success"]:
                flips["loss"].append(i)
        same = sum(seqs[x][i] == seqs["off"][i] for i in ids)
        stages_all = collections.Counter(divergence(seqs[x][i], seqs["off"][i])[0] for i in ids)
        fr = {"gain": len(flips["gain"]), "loss": len(flips["loss"]),
              "net": len(flips["gain"]) - len(flips["loss"]),
              "identical_trajectories": same, "divergence_all_episodes": dict(stages_all)}
        print(f"## {x} vs off\n")
        print(f"- identical trajectories: {same} of {len(ids)}; where they part (all episodes): "
              + ", ".join(f"{k} {n}" for k, n in sorted(stages_all.items())))
        print(f"- succeed with {x} only: {fr['gain']}; with off only: {fr['loss']}; "
              f"net {fr['net']:+d} = {100 * fr['net'] / len(ids):+.2f} SR points\n")
        for kind in ("gain", "loss"):
            winner, loser = (x, "off") if kind == "gain" else ("off", x)
            rows = []
            for i in flips[kind]:
                stage, step = divergence(seqs[x][i], seqs["off"][i])
                row = {"instr_id": i, "stage": stage, "step": step,
                       "loser_oracle": bool(runs[loser][i]["oracle_success"]),
                       "winner_steps": len(seqs[winner][i]) - 1, "loser_steps": len(seqs[loser][i]) - 1}
                if stage == "prefix":
                    row["loser_stopped"] = "earlier" if len(seqs[loser][i]) < len(seqs[winner][i]) else "later"
                if args.task == "reverie":
                    common = seqs["off"][i][: step + 1]  # shared viewpoints up to the parting decision
                    row["all_reported_by_parting"] = any(rep_all(i, vp) for vp in common)
                    row["off_reported_by_parting"] = any(rep_off(i, vp) for vp in common)
                    # target reported, on the x trajectory, only through line of sight at the parting step
                    row["los_only_by_parting"] = row["all_reported_by_parting"] and not row["off_reported_by_parting"]
                    first_los = first_true(common, lambda vp: rep_all(i, vp))
                    row["los_at_parting"] = rep_all(i, common[-1]) and not rep_off(i, common[-1])
                    row["los_lead_steps"] = (step - first_los) if row["los_only_by_parting"] else None
                    row["winner_first_all"] = first_true(seqs[winner][i], lambda vp: rep_all(i, vp))
                    row["winner_first_own"] = first_true(seqs[winner][i], lambda vp: rep_off(i, vp))
                for v, lg in logs.items():
                    row[f"goal_label_first_{v}"] = first_goal_label_step(lg, runs[v][i])
                    row[f"goal_label_by_parting_{v}"] = goal_label_by(lg, runs[v][i], step)
                row["other_success"] = {v: bool(runs[v][i]["success"]) for v in VARIANTS}
                # One class per flip: the first move; the same path with another stop; mid-route
                # after the target was reported only through line of sight (REVERIE: by the
                # `all` rule on the shared path; the x run's goal label in its given labels when
                # a log of x is read); mid-route otherwise.
                if stage in ("first-move", "prefix"):
                    row["class"] = stage
                elif args.task == "reverie" and row["los_only_by_parting"] and (
                        x not in logs or row.get(f"goal_label_by_parting_{x}")):
                    row["class"] = "target-sooner"
                else:
                    row["class"] = "mid-route-other"
                rows.append(row)
            fr[kind + "_rows"] = rows
            n = len(rows)
            if not n:
                continue
            st = collections.Counter(r["stage"] for r in rows)
            print(f"### {kind}: succeed with {winner}, fail with {loser} ({n})\n")
            print("| where the trajectories part | episodes |\n|---|---|")
            for k in ("first-move", "mid-route", "prefix"):
                extra = ""
                if k == "prefix" and st[k]:
                    c = collections.Counter(r["loser_stopped"] for r in rows if r["stage"] == "prefix")
                    extra = f" ({loser} stopped earlier {c['earlier']}, later {c['later']})"
                print(f"| {k} | {st[k]} ({pct(st[k], n)}){extra} |")
            cl = collections.Counter(r["class"] for r in rows)
            print("\n| class (one per flip) | episodes | the failing run without oracle success |\n|---|---|---|")
            for k in ("first-move", "target-sooner", "mid-route-other", "prefix"):
                nn = sum(r["class"] == k and not r["loser_oracle"] for r in rows)
                print(f"| {k} | {cl[k]} ({pct(cl[k], n)}) | {nn} |")
            if x == "all":
                for k in ("first-move", "target-sooner", "mid-route-other", "prefix"):
                    sub_ = [r for r in rows if r["class"] == k]
                    if sub_:
                        s_ok = sum(r["other_success"]["seen"] for r in sub_)
                        print(f"  - {k}: seen succeeds too in {s_ok} of {len(sub_)}")
            print()
            lo = sum(r["loser_oracle"] for r in rows)
            where = "a viewpoint that annotates the target" if args.task == "reverie" else "within 3 m of the goal"
            print(f"- {loser} passed {where} (oracle success) in {lo} ({pct(lo, n)}); never in {n - lo}")
            if args.task == "reverie":
                los = [r for r in rows if r["los_only_by_parting"]]
                print(f"- by the step where they part, the `all` detector would already have reported the target "
                      f"(at some viewpoint of the shared path) while no shared viewpoint annotates it: {len(los)} "
                      f"({pct(len(los), n)}); by stage: "
                      + ", ".join(f"{k} {sum(r['stage'] == k for r in los)}" for k in ("first-move", "mid-route", "prefix")))
                at = sum(r["los_at_parting"] for r in rows)
                leads = [r["los_lead_steps"] for r in los]
                print(f"- reported through line of sight at the parting viewpoint itself: {at} ({pct(at, n)}); "
                      f"steps from the first such report to the parting: median {med(leads)}, "
                      f"0 in {sum(l == 0 for l in leads)}, 1 in {sum(l == 1 for l in leads)}, >1 in {sum(l > 1 for l in leads)}")
                anyall = sum(r["all_reported_by_parting"] for r in rows)
                print(f"- `all` reports the target at some shared viewpoint by the parting step: {anyall} ({pct(anyall, n)})")
            for v in logs:
                key = f"goal_label_by_parting_{v}"
                got = sum(bool(r[key]) for r in rows)
                print(f"- edge's goal label among the labels given by the parting step ({v} run): {got} of {n}")
            for v in logs:
                key = f"goal_label_first_{v}"
                got = [r[key] for r in rows if r[key] is not None]
                print(f"- edge's goal label in the labels given ({v} run): {len(got)} of {n}, median first step {med(got)}")
            print()
        result["flips"][x] = fr

    # all against seen: what the camera check removes.
    g = [i for i in ids if runs["all"][i]["success"] and not runs["seen"][i]["success"]]
    l_ = [i for i in ids if runs["seen"][i]["success"] and not runs["all"][i]["success"]]
    print(f"## all vs seen\n\n- succeed with all only: {len(g)}; with seen only: {len(l_)}; net {len(g) - len(l_):+d} "
          f"= {100 * (len(g) - len(l_)) / len(ids):+.2f} SR points")
    if args.task == "reverie":
        los_g = [i for i in g if any(rep_all(i, vp) and not rep_off(i, vp) for vp in seqs["all"][i])]
        print(f"- of the {len(g)}, the all run was told of the target through line of sight (at a viewpoint that does "
              f"not annotate it) in {len(los_g)}; the seen run's goal label ever given: "
              + (f"{sum(bool(first_goal_label_step(logs['seen'], runs['seen'][i]) is not None) for i in g)}" if "seen" in logs else "-"))
    print()
    result["all_vs_seen"] = {"gain": len(g), "loss": len(l_)}

    if args.task == "reverie":
        # When is the target first reported, over all episodes.
        print("## When the target is first reported (all episodes)\n")
        own = {}
        for v, fn in (("off", rep_off), ("all", rep_all)):
            fs = [first_true(seqs[v][i], lambda vp: fn(i, vp)) for i in ids]
            own[v] = fs
        on_off_all = [first_true(seqs["off"][i], lambda vp: rep_all(i, vp)) for i in ids]
        on_off_own = own["off"]
        at_start_all = sum(f == 0 for f in on_off_all)
        at_start_own = sum(f == 0 for f in on_off_own)
        both = [(a, b) for a, b in zip(on_off_all, on_off_own) if b is not None]
        only_all = sum(a is not None and b is None for a, b in zip(on_off_all, on_off_own))
        sooner = [b - a for a, b in both]
        lines = [
            f"- own trajectory of each run: target reported at some step in off {sum(f is not None for f in own['off'])}, "
            f"all {sum(f is not None for f in own['all'])} of {len(ids)} episodes; median first step off "
            f"{med([f for f in own['off'] if f is not None])}, all {med([f for f in own['all'] if f is not None])}",
            f"- at the start viewpoint (step 0): annotated (off) {at_start_own}, reported by all {at_start_all}",
            f"- on the off trajectory: reported by all at some step in {sum(f is not None for f in on_off_all)}, "
            f"annotated at the robot's viewpoint in {len(both)}; only by all (the robot passes within line of "
            f"sight but never at an annotating viewpoint) {only_all}",
            f"- where both: all reports it {statistics.mean(sooner):.2f} steps sooner on average (median {med(sooner)}), "
            f"sooner in {sum(s > 0 for s in sooner)} of {len(sooner)}",
        ]
        for v, lg in logs.items():
            fs = [first_goal_label_step(lg, runs[v][i]) for i in ids]
            got = [f for f in fs if f is not None]
            lines.append(f"- edge's goal label first in the labels given, {v} run: {len(got)} episodes, "
                         f"at step 0 in {sum(f == 0 for f in got)}, median step {med(got)}")
        print("\n".join(lines) + "\n")
        result["first_reported"] = {
            "own_off_found": sum(f is not None for f in own["off"]),
            "own_all_found": sum(f is not None for f in own["all"]),
            "own_off_median": med([f for f in own["off"] if f is not None]),
            "own_all_median": med([f for f in own["all"] if f is not None]),
            "start_annotated": at_start_own, "start_all": at_start_all,
            "offtraj_all_found": sum(f is not None for f in on_off_all), "offtraj_own_found": len(both),
            "offtraj_only_all": only_all, "offtraj_sooner_mean": statistics.mean(sooner) if sooner else None,
            "offtraj_sooner_median": med(sooner), "offtraj_sooner_count": sum(s > 0 for s in sooner),
        }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
