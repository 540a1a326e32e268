#!/usr/bin/env python3
"""How much a robot's captions can tell about the way on, with no navigator at all.

Along the reference paths of r2r_train, at each viewpoint, each way on (a navigable
neighbour) gets the BLIP caption of the view towards it (captions/<scan>.json: the view
of nearest heading, in the row nearest its elevation; what sfco-sim's describer sends).
Two measures, each against the chance of a random pick:

  first move: pick the way on whose caption shares the most instruction words (function
              words left out, earlier words weigh more); how often is it the path's?
  rooms:      at steps where some but not all ways on have a caption naming a room the
              instruction names, how often is the path's next viewpoint among them?

Usage: scripts/caption_signal.py [--data ../shared/data] [--limit 1200] [--json]
"""
import argparse
import collections
import json
import math
import os
import re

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


def words(text):
    return re.findall(r"[a-z]+", text.lower())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("SFCO_DATA", os.path.join(os.path.dirname(__file__), "../../shared/data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--limit", type=int, default=1200, help="first N paths of r2r_train")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    paths = json.load(open(f"{a.data}/r2r/R2R_train.json"))[: a.limit]
    scans = {}

    def scan(s):
        if s not in scans:
            conn = json.load(open(f"{a.data}/mp3d/connectivity/{s}_connectivity.json"))
            pos = {v["image_id"]: v["pose"][3:12:4] for v in conn if v["included"]}
            nb = {
                v["image_id"]: [conn[j]["image_id"] for j, u in enumerate(v["unobstructed"]) if u and conn[j]["included"]]
                for v in conn
                if v["included"]
            }
            scans[s] = (pos, nb, json.load(open(f"{a.data}/captions/{s}.json")))
        return scans[s]

    def caption(s, at, to):
        pos, _, caps = scan(s)
        (ax, ay, az), (bx, by, bz) = pos[at], pos[to]
        heading = math.degrees(math.atan2(bx - ax, by - ay)) % 360
        elevation = math.degrees(math.atan2(bz - az, math.hypot(bx - ax, by - ay)))
        row = 0 if elevation < -15 else (2 if elevation > 15 else 1)
        return caps[at][str(row * 12 + int(round(heading / 30)) % 12)]["global_cap"]

    c = collections.Counter()
    for e in paths:
        s, p = e["scan"], e["path"]
        _, nb, _ = scan(s)
        ins = e["instructions"][0]
        ways = nb[p[0]]
        if len(ways) >= 2:
            iw = [w for w in words(ins) if w not in FUNCTION]
            score = lambda to: sum(1.0 / (1 + 0.2 * k) for k, w in enumerate(iw) if w in set(words(caption(s, p[0], to))))
            best = max(ways, key=lambda to: (score(to), to))
            c["starts"] += 1
            c["first_right"] += best == p[1]
            c["first_chance"] += 1 / len(ways)
        rooms = set(words(ins)) & set(ROOMS)
        for i in range(len(p) - 1):
            ways = nb[p[i]]
            with_room = [to for to in ways if set(words(caption(s, p[i], to))) & rooms]
            if 0 < len(with_room) < len(ways):
                c["room_steps"] += 1
                c["room_right"] += p[i + 1] in with_room
                c["room_chance"] += len(with_room) / len(ways)
    out = {
        "paths": len(paths),
        "starts": c["starts"],
        "first_move_right_pct": 100 * c["first_right"] / max(c["starts"], 1),
        "first_move_chance_pct": 100 * c["first_chance"] / max(c["starts"], 1),
        "room_steps": c["room_steps"],
        "room_right_pct": 100 * c["room_right"] / max(c["room_steps"], 1),
        "room_chance_pct": 100 * c["room_chance"] / max(c["room_steps"], 1),
    }
    if a.json:
        print(json.dumps(out))
        return
    print(f"{out['paths']} paths of r2r_train")
    print(f"first move by caption words: {out['first_move_right_pct']:.1f} % right over {out['starts']} starts (chance {out['first_move_chance_pct']:.1f} %)")
    print(f"room named in the caption:   {out['room_right_pct']:.1f} % right over {out['room_steps']} steps (chance {out['room_chance_pct']:.1f} %)")


if __name__ == "__main__":
    main()
