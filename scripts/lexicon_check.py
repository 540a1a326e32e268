#!/usr/bin/env python3
"""Is every word of the rules planner justified by the training data?

Lists every word and phrase of every list in planner/lexicon.toml and counts how often it
occurs in the R2R train instructions (tuning is allowed there), and, for comparison, in
the REVERIE val-seen and R2R val-seen instructions (reporting splits: a word that occurs
there and never in r2r_train was likely chosen on them). The words with no r2r_train
occurrence are the suspects.

Matching, as the planner does (planner/src/grammar/sentences.rs and
sfco_shared::labels):
  * An instruction is lower-cased, apostrophes are dropped ("don't" -> "dont") and it is
    split into runs of letters; digits and punctuation split words.
  * A single-word list (cues, acts, clauses, not_landmarks, not_object_words) is matched
    word for word, exactly: the planner compares tokens with no singular, so "opens" is
    not "open".
  * A phrase or room word ([landmarks] phrases and rooms, the room_seeds' objects) is
    matched after putting every word in the singular with the planner's rule (ported
    from sfco_shared::labels::singular: "-ies" -> "-y", "-ches/-shes/-sses/-xes" drop
    "es", a final "s" goes except after "ss/us/is", a few irregular and kept words), as
    a sequence of words: "entrances" counts for "entrance", "bed rooms" for "bed room".
    Every occurrence counts, also one inside a longer phrase ("guest bedroom" counts for
    "bedroom"), and the synonym table is not applied: an entry is justified by its own
    words.
  * REVERIE counts the official short `instructions` (what `--split reverie_val_seen`
    runs); `--reverie-long` adds `instructions_l`.

Two lists are matched against Matterport object labels, not instructions:
[labels] not_object_words (words of raw labels) and the room_seeds' objects (vocabulary
labels). For them the table also gives `labels`, the number of distinct raw labels in
reverie/bbox (all 90 scans, the environment, no split) that hold the word or phrase; a
word of these lists is a suspect only when it occurs in neither r2r_train nor the labels.

Usage:
  python3 scripts/lexicon_check.py                 # table of every word
  python3 scripts/lexicon_check.py --suspects      # only the suspects
  python3 scripts/lexicon_check.py --json          # for programs
  python3 scripts/lexicon_check.py --lexicon FILE --data DIR
"""

import argparse
import collections
import json
import os
import re
import sys
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# sfco_shared::labels (shared/src/labels.rs): words whose final "s" is no plural, and
# irregular plurals.
KEEP = {
    "alias", "atlas", "bias", "blinds", "bus", "canvas", "chaos", "clothes", "dais", "gas",
    "glass", "jeans", "lens", "news", "pants", "scissors", "series", "shorts", "species",
    "stairs", "tennis", "trellis", "vas",
}
IRREGULAR = {
    "children": "child", "cookies": "cookie", "feet": "foot", "halves": "half",
    "knives": "knife", "leaves": "leaf", "men": "man", "mice": "mouse", "movies": "movie",
    "people": "person", "scarves": "scarf", "shelves": "shelf", "shoes": "shoe",
    "teeth": "tooth", "women": "woman",
}

# Lists matched against object labels rather than instructions.
LABEL_LISTS = {"labels.not_object_words", "room_seeds.objects"}


def singular(word):
    """sfco_shared::labels::singular."""
    if word in IRREGULAR:
        return IRREGULAR[word]
    if len(word) <= 3 or word in KEEP:
        return word
    if word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith("shelves"):
        return word[: -len("shelves")] + "shelf"
    for suffix in ("ches", "shes", "sses", "xes", "zzes"):
        if word.endswith(suffix):
            return word[:-2]
    if word.endswith(("ss", "us", "is")):
        return word
    return word[:-1] if word.endswith("s") else word


WORD = re.compile(r"[^\W\d_]+")


def tokens(text):
    """The planner's words of an instruction: lower case, apostrophes dropped, letters."""
    text = text.lower().replace("'", "").replace("\u2019", "")
    return WORD.findall(text)


def label_words(raw):
    """A raw Matterport label's words, as sfco_shared::labels::normalize cleans them."""
    return tokens(re.sub(r"[#_/\\-]", " ", raw))


def entries(lex):
    """(list name, word or phrase, kind, note) for every entry of the lexicon, in file
    order; kind is "word" (matched exactly) or "phrase" (matched in the singular)."""
    out = []
    for section, lists in lex.items():
        if section == "room_seeds":
            seen = set()
            for seed in lists:
                for obj in seed["objects"]:
                    if obj not in seen:
                        seen.add(obj)
                        out.append(("room_seeds.objects", obj, "phrase", seed["room"]))
            continue
        for name, values in lists.items():
            full = f"{section}.{name}"
            for v in values:
                if isinstance(v, list):
                    out.append((full, v[0], "phrase", "-> " + v[1]))
                else:
                    out.append((full, v, "word", ""))
    return out


class Counter:
    """Occurrences of words and phrases in one set of instructions."""

    def __init__(self, instructions):
        self.n = len(instructions)
        self.words = collections.Counter()
        self.sing = []  # singular word sequences
        for text in instructions:
            t = tokens(text)
            self.words.update(t)
            self.sing.append(" " + " ".join(singular(w) for w in t) + " ")

    def count(self, entry, kind):
        if kind == "word":
            return self.words[entry]
        key = " " + " ".join(singular(w) for w in tokens(entry)) + " "
        return sum(s.count(key) for s in self.sing)


def load_instructions(path, long=False):
    with open(path) as f:
        data = json.load(f)
    out = []
    for ep in data:
        out.extend(ep["instructions"])
        if long:
            out.extend(ep.get("instructions_l", []))
    return out


def load_labels(bbox_dir):
    """Distinct raw object labels of every scan, as singular word strings."""
    names = set()
    if not os.path.isdir(bbox_dir):
        return None
    for fn in sorted(os.listdir(bbox_dir)):
        if not fn.endswith(".json"):
            continue
        with open(os.path.join(bbox_dir, fn)) as f:
            for objs in json.load(f).values():
                for o in objs.values():
                    names.add(o["name"])
    return [" " + " ".join(singular(w) for w in label_words(n)) + " " for n in names]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lexicon", default=os.path.join(ROOT, "planner", "lexicon.toml"))
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"),
                    help="the benchmark data (default ../shared/data from the project root)")
    ap.add_argument("--json", action="store_true", help="JSON for programs")
    ap.add_argument("--suspects", action="store_true",
                    help="only the words with no r2r_train occurrence")
    ap.add_argument("--reverie-long", action="store_true",
                    help="also count REVERIE's long instructions (instructions_l)")
    args = ap.parse_args()

    data = args.data
    if not os.path.isdir(data) and os.path.isdir("/work/shared/data"):
        data = "/work/shared/data"
    with open(args.lexicon, "rb") as f:
        lex = tomllib.load(f)

    splits = {
        "r2r_train": Counter(load_instructions(os.path.join(data, "r2r", "R2R_train.json"))),
        "reverie_val_seen": Counter(load_instructions(
            os.path.join(data, "reverie", "REVERIE_val_seen.json"), args.reverie_long)),
        "r2r_val_seen": Counter(load_instructions(
            os.path.join(data, "r2r", "R2R_val_seen.json"))),
    }
    labels = load_labels(os.path.join(data, "reverie", "bbox"))

    rows = []
    for lst, entry, kind, note in entries(lex):
        row = {"list": lst, "entry": entry, "match": kind, "maps_to": note}
        for name, c in splits.items():
            row[name] = c.count(entry, kind)
        if lst in LABEL_LISTS and labels is not None:
            key = " " + " ".join(singular(w) for w in tokens(entry)) + " "
            row["labels"] = sum(1 for l in labels if key in l)
        in_labels = row.get("labels", 0) > 0
        row["suspect"] = row["r2r_train"] == 0 and not in_labels
        rows.append(row)

    per_list = collections.OrderedDict()
    for r in rows:
        s = per_list.setdefault(r["list"], {"entries": 0, "suspects": 0,
                                            "suspects_in_reverie_val_seen": 0})
        s["entries"] += 1
        if r["suspect"]:
            s["suspects"] += 1
            if r["reverie_val_seen"] > 0:
                s["suspects_in_reverie_val_seen"] += 1

    shown = [r for r in rows if r["suspect"]] if args.suspects else rows
    if args.json:
        json.dump({
            "lexicon": os.path.relpath(args.lexicon, ROOT),
            "instructions": {k: c.n for k, c in splits.items()},
            "lists": per_list,
            "suspects": sum(s["suspects"] for s in per_list.values()),
            "entries": shown,
        }, sys.stdout, indent=1)
        print()
        return

    print("instructions: " + ", ".join(f"{k} {c.n}" for k, c in splits.items()))
    w = max(len(r["entry"]) for r in shown) if shown else 10
    hdr = f"{'list':<26} {'entry':<{w}} {'r2r_train':>9} {'reverie_vs':>10} {'r2r_vs':>6} {'labels':>6}  "
    print(hdr + "maps to")
    for r in shown:
        mark = "  SUSPECT" if r["suspect"] else ""
        lab = r.get("labels", "")
        print(f"{r['list']:<26} {r['entry']:<{w}} {r['r2r_train']:>9} "
              f"{r['reverie_val_seen']:>10} {r['r2r_val_seen']:>6} {lab!s:>6}  "
              f"{r['maps_to']}{mark}")
    print()
    print(f"{'list':<26} {'entries':>7} {'suspects':>8} {'of them in reverie_vs':>21}")
    for name, s in per_list.items():
        print(f"{name:<26} {s['entries']:>7} {s['suspects']:>8} "
              f"{s['suspects_in_reverie_val_seen']:>21}")
    total = sum(s["suspects"] for s in per_list.values())
    print(f"{'total':<26} {sum(s['entries'] for s in per_list.values()):>7} {total:>8} "
          f"{sum(s['suspects_in_reverie_val_seen'] for s in per_list.values()):>21}")


if __name__ == "__main__":
    main()
