#!/usr/bin/env python3
"""A minimal robot node for sfco-edge: publishes JSON detections and candidates and
prints the actions that come back. Replace detect() and waypoints() with the robot's
detector (e.g. a Grounding-DINO wrapper) and waypoint generator.

    pip install eclipse-zenoh
    python3 examples/robot_node.py --robot spot1 --connect tcp/127.0.0.1:7447
"""
import argparse
import json
import math
import time

import zenoh


def detect(step):
    """Objects seen now: label, score, position in the agent frame (x fwd, y left, z up)."""
    x, y, z = 2.0, 0.5, 0.0
    return [{
        "label": "couch", "score": 0.9, "position_m": [x, y, z],
        "dist_m": math.dist((0, 0, 0), (x, y, z)), "bearing_rad": math.atan2(y, x),
        "elevation_rad": 0.0,
    }]


def waypoints(step):
    """Navigable waypoints around the robot, with stable ids."""
    out = []
    for i, bearing in enumerate([0.0, 1.57, -1.57]):
        x, y = 1.5 * math.cos(bearing), 1.5 * math.sin(bearing)
        out.append({"id": f"wp-{step}-{i}", "position_m": [x, y, 0.0], "dist_m": 1.5,
                    "bearing_rad": bearing, "elevation_rad": 0.0})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="robot1")
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    ap.add_argument("--instruction", default="Walk to the couch and stop.")
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    root = f"sfco/robot/{args.robot}"
    actions = session.declare_subscriber(f"{root}/action")
    enc = zenoh.Encoding.APPLICATION_JSON

    def put(leaf, msg):
        session.put(f"{root}/{leaf}", json.dumps({"version": 6, **msg}), encoding=enc)

    put("task", {"robot": args.robot, "episode": "demo-1", "instruction": args.instruction})
    for step in range(args.steps):
        now = time.time_ns()
        put("detections", {"robot": args.robot, "step": step, "stamp_ns": now,
                           "objects": detect(step), "detect_s": 0.0, "vision_tokens": 0})
        put("candidates", {"robot": args.robot, "step": step, "stamp_ns": now,
                           "at": f"wp-{step}", "candidates": waypoints(step)})
        # Run the edge with --json-outputs so actions arrive as JSON.
        action = json.loads(actions.recv().payload.to_bytes())
        print(f"step {step}: {action['kind']}")
        if action["kind"] == "Stop":
            break
    session.close()


if __name__ == "__main__":
    main()
