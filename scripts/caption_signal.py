#!/usr/bin/env python3
"""How much a robot's captions can tell about the way on, with no navigator at all.

Along the reference paths of r2r_train, at each viewpoint, each way on (a navigable
neighbour) gets the BLIP caption of the view towards it (captions/<scan>.json: the view
of nearest heading, in the row nearest its elevation; what sfco-sim's describer sends).
Measures, each against the chance of a random pick:

  first move:  pick the way on whose caption shares the most instruction words (function
               words left out, earlier words weigh more); how often is it the path's?
  learned:     pick the way on whose caption scores highest on a learned association of
               instruction words with caption words: the log-ratio of how often a pair
               (instruction word, caption word) is seen on the path's first way on against
               the other ways, counted on r2r_train paths outside the held-out ranges
               (paths 0..1000 and 1666..3000, the episodes fit-first-move holds out) and
               measured on the held-out paths among the first N;
  rooms:       at steps where some but not all ways on have a caption naming a room the
               instruction names, how often is the path's next viewpoint among them?

With --episodes (the episodes.jsonl of `sfco-sim eval --split r2r_train --agent sfco
--captions true`), three more, on that run's episodes:

  navigator:   the navigator's own first move, and the best mix of it with the learned
               association (its weight picked on the second half of the run's paths,
               reported on the first half); and, where the two pick different ways,
               how often each is right;
  stop room:   for instructions whose last words name a room, how often the room is in
               a candidate's caption at the stop, for stops that succeed and that fail;
               and what SR a stop rule would gain that walks back to the last way on
               whose caption named it when none does at the stop (scored by the
               geodesic distance to the goal, as R2R does);
  trigger:     the AUROC of the run's C_t for "this move kept to the path", among the
               episodes still on the path before it, move by move; and of the stop's
               C_t for success. This is the trigger's skill with the step held fixed.

With --reverie-episodes (the episodes.jsonl of `sfco-sim eval --split reverie_val_seen
--agent sfco --captions true`), one more, for its instructions that name a room (with
--limit 0, only this one):

  reverie room: how often the captions of the ways on at the stop name that room, or
               name only other rooms, for stops that succeed and that fail. A stop
               refused where other rooms are named would give up that share of the
               successes.

Usage: scripts/caption_signal.py [--data ../shared/data] [--limit 1200] [--episodes FILE]
       [--reverie-episodes FILE] [--json]
"""
import argparse
import collections
import heapq
import json
import math
import os
import re
import sys

FUNCTION = set(
    "a an the of to and in on with at into out from for by is are it its this that then go "
    "walk turn left right straight stop wait exit enter take head continue past until through "
    "towards toward you your there here next front side around down up room way area".split()
)
ROOMS = (
    "kitchen bedroom bathroom hallway hall living dining stairs staircase stairway office "
    "closet lobby patio balcony garage laundry library foyer entryway porch deck gym corridor "
    "lounge den nursery pantry"
).split()
# Episodes of r2r_train (in file order, as sfco-sim numbers them) that fit-first-move and
# fit-trigger hold out; the association is not counted on their paths.
HELD_OUT_EPISODES = [(0, 3000), (5000, 9000)]


def words(text):
    return re.findall(r"[a-z]+", text.lower())


def content(text):
    return [w for w in words(text) if w not in FUNCTION]


class Scans:
    """Connectivity, neighbours and captions of the scans, read once each."""

    def __init__(self, data):
        self.data = data
        self.cache = {}

    def get(self, s):
        if s not in self.cache:
            conn = json.load(open(f"{self.data}/mp3d/connectivity/{s}_connectivity.json"))
            pos = {v["image_id"]: v["pose"][3:12:4] for v in conn if v["included"]}
            nb = {
                v["image_id"]: [conn[j]["image_id"] for j, u in enumerate(v["unobstructed"]) if u and conn[j]["included"]]
                for v in conn
                if v["included"]
            }
            caps = json.load(open(f"{self.data}/captions/{s}.json"))
            self.cache[s] = {"pos": pos, "nb": nb, "caps": caps, "dist": {}}
        return self.cache[s]

    def ways(self, s, at):
        return self.get(s)["nb"][at]

    def caption(self, s, at, to):
        sc = self.get(s)
        (ax, ay, az), (bx, by, bz) = sc["pos"][at], sc["pos"][to]
        heading = math.degrees(math.atan2(bx - ax, by - ay)) % 360
        elevation = math.degrees(math.atan2(bz - az, math.hypot(bx - ax, by - ay)))
        row = 0 if elevation < -15 else (2 if elevation > 15 else 1)
        return sc["caps"][at][str(row * 12 + int(round(heading / 30)) % 12)]["global_cap"]

    def geodesic(self, s, a, goal):
        """Shortest distance over the navigation graph, metres (Dijkstra from the goal)."""
        sc = self.get(s)
        if goal not in sc["dist"]:
            d = {goal: 0.0}
            q = [(0.0, goal)]
            while q:
                du, u = heapq.heappop(q)
                if du > d.get(u, math.inf):
                    continue
                for v in sc["nb"][u]:
                    dv = du + math.dist(sc["pos"][u], sc["pos"][v])
                    if dv < d.get(v, math.inf):
                        d[v] = dv
                        heapq.heappush(q, (dv, v))
            sc["dist"][goal] = d
        return sc["dist"][goal].get(a, math.inf)


def auroc(scores, labels):
    """P(score of a positive > score of a negative), ties counted half."""
    pairs = sorted(zip(scores, labels))
    pos = sum(labels)
    neg = len(labels) - pos
    if pos == 0 or neg == 0:
        return float("nan")
    rank_sum, i = 0.0, 0
    while i < len(pairs):
        j = i
        while j < len(pairs) and pairs[j][0] == pairs[i][0]:
            j += 1
        mid = (i + j + 1) / 2  # mean 1-based rank of the tie group
        rank_sum += mid * sum(l for _, l in pairs[i:j])
        i = j
    return (rank_sum - pos * (pos + 1) / 2) / (pos * neg)


class Association:
    """Log-ratio of (instruction word, caption word) pairs on the path's first way on
    against the other ways, pairs seen at least `min_count` times."""

    def __init__(self, scans, paths, min_count=5):
        on, off = collections.Counter(), collections.Counter()
        for e in paths:
            s, p = e["scan"], e["path"]
            ways = scans.ways(s, p[0])
            if len(ways) < 2:
                continue
            for ins in e["instructions"]:
                iw = set(content(ins)[:8])
                for to in ways:
                    tally = on if to == p[1] else off
                    for b in set(content(scans.caption(s, p[0], to))):
                        for a in iw:
                            tally[(a, b)] += 1
        prior = math.log(max(sum(on.values()), 1) / max(sum(off.values()), 1))
        self.weight = {
            k: math.log((on[k] + 1) / (off[k] + 1)) - prior
            for k in set(on) | set(off)
            if on[k] + off[k] >= min_count
        }

    def score(self, instruction, caption):
        iw = set(content(instruction)[:8])
        return sum(self.weight.get((a, b), 0.0) for b in set(content(caption)) for a in iw)


def held_out_paths(train):
    """Indices of the paths with an episode in HELD_OUT_EPISODES (a path has 3 or 4)."""
    out, first = set(), 0
    for i, e in enumerate(train):
        last = first + len(e["instructions"])
        if any(first < hi and lo < last for lo, hi in HELD_OUT_EPISODES):
            out.add(i)
        first = last
    return out


def path_measures(scans, paths, assoc, held_out):
    c = collections.Counter()
    for i_path, e in enumerate(paths):
        s, p = e["scan"], e["path"]
        ins = e["instructions"][0]
        ways = scans.ways(s, p[0])
        if len(ways) >= 2:
            iw = content(ins)
            caps = {to: set(words(scans.caption(s, p[0], to))) for to in ways}
            score = lambda to: sum(1.0 / (1 + 0.2 * k) for k, w in enumerate(iw) if w in caps[to])
            best = max(ways, key=lambda to: (score(to), to))
            c["starts"] += 1
            c["first_right"] += best == p[1]
            if i_path in held_out:
                learned = max(ways, key=lambda to: (assoc.score(ins, scans.caption(s, p[0], to)), to))
                c["learned_starts"] += 1
                c["learned_right"] += learned == p[1]
                c["learned_chance"] += 1 / len(ways)
            c["first_chance"] += 1 / len(ways)
        rooms = set(words(ins)) & set(ROOMS)
        for i in range(len(p) - 1):
            ways = scans.ways(s, p[i])
            with_room = [to for to in ways if set(words(scans.caption(s, p[i], to))) & rooms]
            if 0 < len(with_room) < len(ways):
                c["room_steps"] += 1
                c["room_right"] += p[i + 1] in with_room
                c["room_chance"] += len(with_room) / len(ways)
    pct = lambda a, b: 100 * c[a] / max(c[b], 1)
    return {
        "starts": c["starts"],
        "first_move_right_pct": pct("first_right", "starts"),
        "learned_starts": c["learned_starts"],
        "first_move_learned_right_pct": pct("learned_right", "learned_starts"),
        "first_move_learned_chance_pct": pct("learned_chance", "learned_starts"),
        "first_move_chance_pct": pct("first_chance", "starts"),
        "room_steps": c["room_steps"],
        "room_right_pct": pct("room_right", "room_steps"),
        "room_chance_pct": pct("room_chance", "room_steps"),
    }


def episode_measures(scans, by_id, order, episodes, assoc):
    """The navigator's first move, the stop room and the trigger, on an eval's episodes."""
    # navigator against the association, mixed: one row per start with a choice
    starts = []
    for ep in episodes:
        e, ins = by_id[ep["instr_id"]]
        trace = ep["record"]["trace"]
        s, p = e["scan"], e["path"]
        ways = scans.ways(s, p[0])
        if len(ways) < 2 or len(trace) < 2:
            continue
        nav = trace[1]["viewpoint"]
        rows = [(to == p[1], to == nav, assoc.score(ins, scans.caption(s, p[0], to))) for to in ways]
        starts.append((order[e["path_id"]], rows))
    half = sorted({i for i, _ in starts})
    cut = half[len(half) // 2] if half else 0
    tune = [r for i, r in starts if i >= cut]
    test = [r for i, r in starts if i < cut]

    def right(rows_list, w):
        return sum(max(rows, key=lambda x: (x[1] + w * x[2], x[1]))[0] for rows in rows_list) / max(len(rows_list), 1)

    # where the association's own pick and the navigator's differ, who is right
    differ = collections.Counter()
    for _, rows in starts:
        own = max(range(len(rows)), key=lambda i: (rows[i][2], -i))  # the first of equals
        nav = next((i for i, x in enumerate(rows) if x[1]), None)
        if own != nav:
            differ["starts"] += 1
            differ["association"] += rows[own][0]
            differ["navigator"] += nav is not None and rows[nav][0]

    weights = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
    best_w = max(weights, key=lambda w: (right(tune, w), -w))

    # the stop room
    c = collections.Counter()
    for ep in episodes:
        e, ins = by_id[ep["instr_id"]]
        c["episodes"] += 1
        rooms = [w for w in words(ins)[-8:] if w in ROOMS]
        if not rooms:
            continue
        room, s = rooms[-1], e["scan"]
        traj = [t["viewpoint"] for t in ep["record"]["trace"]]
        goal = e["path"][-1]
        near = lambda v: scans.geodesic(s, v, goal) <= 3.0
        named = lambda v: [to for to in scans.ways(s, v) if room in words(scans.caption(s, v, to))]
        ok = ep["success"]
        key = "succ" if ok else "fail"
        c[key] += 1
        at_stop = named(traj[-1])
        c[key + "_named"] += bool(at_stop)
        new = traj[-1]
        if not at_stop:
            # the way on whose caption last named the room, walking back
            new = next((w[0] for w in map(named, reversed(traj[:-1])) if w), new)
        c["gain"] += (not ok) and near(new)
        c["loss"] += ok and not near(new)

    # the trigger, move by move
    trig = {}
    for k in (1, 2, 3):
        scores, labels = [], []
        for ep in episodes:
            e, _ = by_id[ep["instr_id"]]
            trace, p = ep["record"]["trace"], e["path"]
            traj = [t["viewpoint"] for t in trace]
            if len(traj) <= k or traj[:k] != p[:k]:
                continue
            scores.append(trace[k]["confidence"])
            labels.append(k < len(p) and traj[k] == p[k])
        trig[f"move_{k}"] = {"episodes": len(labels), "kept_pct": 100 * sum(labels) / max(len(labels), 1), "auroc": auroc(scores, labels)}
    stops = [ep["record"]["trace"][-1]["confidence"] for ep in episodes]
    trig["stop_success_auroc"] = auroc(stops, [bool(ep["success"]) for ep in episodes])

    return {
        "starts": len(starts),
        "navigator_first_move_right_pct": 100 * right(test, 0.0),
        "mixed_first_move_right_pct": 100 * right(test, best_w),
        "mix_weight": best_w,
        "test_starts": len(test),
        "differ": {
            "starts": differ["starts"],
            "of": len(starts),
            "association_right_pct": 100 * differ["association"] / max(differ["starts"], 1),
            "navigator_right_pct": 100 * differ["navigator"] / max(differ["starts"], 1),
        },
        "stop_room": {
            "with_room": c["succ"] + c["fail"],
            "success_named_pct": 100 * c["succ_named"] / max(c["succ"], 1),
            "failure_named_pct": 100 * c["fail_named"] / max(c["fail"], 1),
            "walk_back_gain": c["gain"],
            "walk_back_loss": c["loss"],
            "walk_back_net_sr": 100 * (c["gain"] - c["loss"]) / max(c["episodes"], 1),
        },
        "trigger": trig,
    }


def reverie_measures(scans, data, episodes_file):
    """At REVERIE stops, whether the captions around name the instruction's room."""
    by_id = {}
    for e in json.load(open(f"{data}/reverie/REVERIE_val_seen.json")):
        for j, ins in enumerate(e["instructions"]):
            by_id[f"{e['id']}_{j}"] = (e, ins)
    c = collections.Counter()
    for line in open(episodes_file):
        if not line.strip():
            continue
        ep = json.loads(line)
        if ep["instr_id"] not in by_id or not ep["record"]["trace"]:
            continue
        e, ins = by_id[ep["instr_id"]]
        rooms = set(words(ins)) & set(ROOMS)
        if not rooms:
            continue
        stop = ep["record"]["trace"][-1]["viewpoint"]
        named = set()
        for to in scans.ways(e["scan"], stop):
            named |= set(words(scans.caption(e["scan"], stop, to))) & set(ROOMS)
        key = "succ" if ep["success"] else "fail"
        c[key] += 1
        c[key + "_own"] += bool(named & rooms)
        c[key + "_other"] += bool(named - rooms) and not named & rooms
    pct = lambda a, b: 100 * c[a] / max(c[b], 1)
    return {
        "successes": c["succ"],
        "failures": c["fail"],
        "success_own_pct": pct("succ_own", "succ"),
        "failure_own_pct": pct("fail_own", "fail"),
        "success_other_only_pct": pct("succ_other", "succ"),
        "failure_other_only_pct": pct("fail_other", "fail"),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("SFCO_DATA", os.path.join(os.path.dirname(__file__), "../../shared/data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--limit", type=int, default=1200, help="first N paths of r2r_train (0: no path measures)")
    ap.add_argument("--episodes", help="episodes.jsonl of an `sfco-sim eval --split r2r_train` run")
    ap.add_argument("--reverie-episodes", help="episodes.jsonl of an `sfco-sim eval --split reverie_val_seen` run")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    train = json.load(open(f"{a.data}/r2r/R2R_train.json"))
    scans = Scans(a.data)
    held_out = held_out_paths(train)
    out = {"paths": min(a.limit, len(train))}
    if a.limit > 0 or a.episodes:
        assoc = Association(scans, [e for i, e in enumerate(train) if i not in held_out])
        out.update(path_measures(scans, train[: a.limit], assoc, held_out))
    if a.episodes:
        by_id = {f"{e['path_id']}_{j}": (e, ins) for e in train for j, ins in enumerate(e["instructions"])}
        order = {e["path_id"]: i for i, e in enumerate(train)}
        episodes = [json.loads(line) for line in open(a.episodes) if line.strip()]
        episodes = [ep for ep in episodes if ep["instr_id"] in by_id]
        if any(order[by_id[ep["instr_id"]][0]["path_id"]] not in held_out for ep in episodes):
            print("note: some episodes are on paths the association was counted on", file=sys.stderr)
        out["episodes"] = episode_measures(scans, by_id, order, episodes, assoc)
    if a.reverie_episodes:
        out["reverie"] = reverie_measures(scans, a.data, a.reverie_episodes)
    if a.json:
        print(json.dumps(out))
        return
    if "starts" in out:
        print(f"{out['paths']} paths of r2r_train")
        print(f"first move by caption words: {out['first_move_right_pct']:.1f} % right over {out['starts']} starts (chance {out['first_move_chance_pct']:.1f} %)")
        print(f"first move, learned words:   {out['first_move_learned_right_pct']:.1f} % right over the {out['learned_starts']} held-out starts (chance {out['first_move_learned_chance_pct']:.1f} %)")
        print(f"room named in the caption:   {out['room_right_pct']:.1f} % right over {out['room_steps']} steps (chance {out['room_chance_pct']:.1f} %)")
    if "episodes" in out:
        m = out["episodes"]
        print(f"navigator's first move:      {m['navigator_first_move_right_pct']:.1f} % right over {m['test_starts']} starts; mixed with learned words (weight {m['mix_weight']}): {m['mixed_first_move_right_pct']:.1f} %")
        d = m["differ"]
        print(f"where they pick different ways ({d['starts']} of {d['of']} starts): the navigator right {d['navigator_right_pct']:.1f} %, the learned words {d['association_right_pct']:.1f} %")
        r = m["stop_room"]
        print(f"stop room ({r['with_room']} episodes): named at the stop in {r['success_named_pct']:.1f} % of successes, {r['failure_named_pct']:.1f} % of failures; walking back to it: +{r['walk_back_gain']} -{r['walk_back_loss']} ({r['walk_back_net_sr']:+.2f} SR)")
        t = m["trigger"]
        for k in (1, 2, 3):
            x = t[f"move_{k}"]
            print(f"C_t after move {k}: AUROC {x['auroc']:.3f} for kept to the path ({x['episodes']} on the path before it, {x['kept_pct']:.1f} % kept)")
        print(f"C_t at the stop: AUROC {t['stop_success_auroc']:.3f} for success")
    if "reverie" in out:
        r = out["reverie"]
        print(f"REVERIE stops whose instruction names a room: its room named around {r['success_own_pct']:.1f} % of {r['successes']} successes and {r['failure_own_pct']:.1f} % of {r['failures']} failures; only other rooms named around {r['success_other_only_pct']:.1f} % and {r['failure_other_only_pct']:.1f} %")


if __name__ == "__main__":
    main()
