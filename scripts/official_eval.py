#!/usr/bin/env python3
"""Re-implementation of the official R2R and REVERIE evaluators, for checking sfco-sim.

R2R: as R2R-EnvDrop / VLN-DUET `eval.py` (`Evaluation._score_item` and `score`):
networkx Dijkstra distances on the nav graph of `load_nav_graphs`; NE = d(final, goal);
oracle error = d(nearest trajectory viewpoint, goal); TL = sum of d(prev, curr);
SR = NE < 3; OSR = oracle error < 3; SPL = SR * shortest / max(TL, shortest, 0.01).

REVERIE: as the REVERIE repository's `tasks/REVERIE/eval.py` and `eval_release.py`
(and VLN-DUET `reverie/env.py`): objProposals / obj2viewpoint from the BBox files
(objects with a non-empty `visible_pos`); success = objId among the final viewpoint's
proposals; oracle success = among any trajectory viewpoint's; NE = d(final, path[-1])
(`eval_release.py`); SPL = success * d(start, path[-1]) / max(TL, d(start, path[-1]), 0.01).

The box files in the data folder are merged per scan (`reverie/bbox/<scan>.json`,
`{viewpoint: {objId: ...}}`) instead of one file per `<scan>_<viewpoint>`; keys are read
the same way.

Only the instr_ids present in the results are scored (the official scripts assert that
every instruction of the split is present; pass --complete to assert that too).

Usage:
  official_eval.py --task r2r|reverie --results results.json --split-file FILE
                   --data DIR [--instr-type instructions|instructions_l] [--complete]
Prints {"episodes", "TL", "NE", "OSR", "SR", "SPL"} as JSON (SR, OSR, SPL in percent).
"""

import argparse
import json
import os
import sys

import networkx as nx


def load_nav_graphs(connectivity_dir, scans):
    """Load connectivity graph for each scan (as the official `load_nav_graphs`)."""

    def distance(pose1, pose2):
        return ((pose1['pose'][3] - pose2['pose'][3]) ** 2
                + (pose1['pose'][7] - pose2['pose'][7]) ** 2
                + (pose1['pose'][11] - pose2['pose'][11]) ** 2) ** 0.5

    graphs = {}
    for scan in scans:
        with open(os.path.join(connectivity_dir, '%s_connectivity.json' % scan)) as f:
            G = nx.Graph()
            data = json.load(f)
            for i, item in enumerate(data):
                if item['included']:
                    for j, conn in enumerate(item['unobstructed']):
                        if conn and data[j]['included']:
                            assert data[j]['unobstructed'][i], 'Graph should be undirected'
                            G.add_edge(item['image_id'], data[j]['image_id'],
                                       weight=distance(item, data[j]))
            graphs[scan] = G
    return graphs


def mean(xs):
    return float(sum(xs)) / float(len(xs)) if xs else 0.0


class R2REvaluation(object):
    def __init__(self, split_file, data_dir):
        self.error_margin = 3.0
        self.gt = {}
        self.instr_ids = []
        self.scans = []
        with open(split_file) as f:
            for item in json.load(f):
                self.gt[str(item['path_id'])] = item
                self.scans.append(item['scan'])
                self.instr_ids += ['%s_%d' % (item['path_id'], i)
                                   for i in range(len(item['instructions']))]
        self.data_dir = data_dir
        self.scans = set(self.scans)
        self.instr_ids = set(self.instr_ids)

    def _load_distances(self, scans):
        graphs = load_nav_graphs(os.path.join(self.data_dir, 'mp3d', 'connectivity'), scans)
        self.distances = {}
        for scan, G in graphs.items():
            self.distances[scan] = dict(nx.all_pairs_dijkstra_path_length(G))

    def _get_nearest(self, scan, goal_id, path):
        near_id = path[0][0]
        near_d = self.distances[scan][near_id][goal_id]
        for item in path:
            d = self.distances[scan][item[0]][goal_id]
            if d < near_d:
                near_id = item[0]
                near_d = d
        return near_id

    def _score_item(self, instr_id, path):
        gt = self.gt[instr_id.split('_')[-2]]
        start = gt['path'][0]
        assert start == path[0][0], 'Result trajectories should include the start position'
        goal = gt['path'][-1]
        final_position = path[-1][0]
        nearest_position = self._get_nearest(gt['scan'], goal, path)
        self.scores['nav_errors'].append(self.distances[gt['scan']][final_position][goal])
        self.scores['oracle_errors'].append(self.distances[gt['scan']][nearest_position][goal])
        self.scores['trajectory_steps'].append(len(path) - 1)
        distance = 0
        prev = path[0]
        for curr in path[1:]:
            distance += self.distances[gt['scan']][prev[0]][curr[0]]
            prev = curr
        self.scores['trajectory_lengths'].append(distance)
        self.scores['shortest_lengths'].append(self.distances[gt['scan']][start][goal])

    def score(self, results, complete):
        self.scores = {k: [] for k in ['nav_errors', 'oracle_errors', 'trajectory_steps',
                                       'trajectory_lengths', 'shortest_lengths']}
        instr_ids = set(self.instr_ids)
        items = [r for r in results if r['instr_id'] in instr_ids]
        self._load_distances(set(self.gt[r['instr_id'].split('_')[-2]]['scan'] for r in items))
        for item in items:
            if item['instr_id'] in instr_ids:
                instr_ids.remove(item['instr_id'])
                self._score_item(item['instr_id'], item['trajectory'])
        if complete:
            assert len(instr_ids) == 0, 'Missing %d of %d instruction ids' % (
                len(instr_ids), len(self.instr_ids))
        s = self.scores
        num_successes = len([i for i in s['nav_errors'] if i < self.error_margin])
        oracle_successes = len([i for i in s['oracle_errors'] if i < self.error_margin])
        spl = [float(error < self.error_margin) * l / max(l, p, 0.01)
               for error, p, l in
               zip(s['nav_errors'], s['trajectory_lengths'], s['shortest_lengths'])]
        n = len(s['nav_errors'])
        return {
            'episodes': n,
            'TL': mean(s['trajectory_lengths']),
            'NE': mean(s['nav_errors']),
            'OSR': 100.0 * oracle_successes / n if n else 0.0,
            'SR': 100.0 * num_successes / n if n else 0.0,
            'SPL': 100.0 * mean(spl),
        }


class ReverieEvaluation(object):
    def __init__(self, split_file, data_dir, instr_type):
        self.error_margin = 3.0
        self.gt = {}
        self.instr_ids = []
        self.scans = []
        with open(split_file) as f:
            for item in json.load(f):
                self.gt[str(item['path_id']) + '_' + str(item['objId'])] = item
                self.scans.append(item['scan'])
                self.instr_ids += ['%s_%s_%d' % (item['path_id'], item['objId'], i)
                                   for i in range(len(item[instr_type]))]
        self.data_dir = data_dir
        self.instr_ids = set(self.instr_ids)

    def _load(self, scans):
        graphs = load_nav_graphs(os.path.join(self.data_dir, 'mp3d', 'connectivity'), scans)
        self.distances = {}
        for scan, G in graphs.items():
            self.distances[scan] = dict(nx.all_pairs_dijkstra_path_length(G))
        self.objProposals, self.obj2viewpoint = self.loadObjProposals(scans)

    def loadObjProposals(self, scans):
        objProposals = {}
        obj2viewpoint = {}
        bbox_dir = os.path.join(self.data_dir, 'reverie', 'bbox')
        for scan in sorted(scans):
            path = os.path.join(bbox_dir, '%s.json' % scan)
            if not os.path.exists(path):
                continue
            with open(path) as f:
                data = json.load(f)
            for vp, vv in data.items():
                scanvp = scan + '_' + vp
                for objid, objinfo in vv.items():
                    if objinfo['visible_pos']:
                        obj2viewpoint.setdefault(scan + '_' + objid, [])
                        if vp not in obj2viewpoint[scan + '_' + objid]:
                            obj2viewpoint[scan + '_' + objid].append(vp)
                        if scanvp in objProposals:
                            for ii, bbox in enumerate(objinfo['bbox2d']):
                                objProposals[scanvp]['bbox'].append(bbox)
                                objProposals[scanvp]['visible_pos'].append(objinfo['visible_pos'][ii])
                                objProposals[scanvp]['objId'].append(objid)
                        else:
                            objProposals[scanvp] = {'bbox': list(objinfo['bbox2d']),
                                                    'visible_pos': list(objinfo['visible_pos'])}
                            objProposals[scanvp]['objId'] = []
                            for _ in objinfo['visible_pos']:
                                objProposals[scanvp]['objId'].append(objid)
        return objProposals, obj2viewpoint

    def _score_item(self, instr_id, path):
        gt = self.gt[instr_id.split('_')[0] + '_' + instr_id.split('_')[1]]
        objId = instr_id.split('_')[1]
        start = gt['path'][0]
        assert start == path[0][0], 'Result trajectories should include the start position'
        goal = gt['path'][-1]
        scan = gt['scan']
        final_position = path[-1][0]
        if scan + '_' + final_position in self.objProposals and \
                objId in self.objProposals[scan + '_' + final_position]['objId']:
            self.scores['visible'].append(1)
        else:
            self.scores['visible'].append(0)
        oracle_succ = 0
        for passvp in path:
            key = scan + '_' + passvp[0]
            if key in self.objProposals and objId in self.objProposals[key]['objId']:
                oracle_succ = 1
                break
        self.scores['oracle_visible'].append(oracle_succ)
        self.scores['nav_errors'].append(self.distances[scan][final_position][goal])
        self.scores['trajectory_steps'].append(len(path) - 1)
        distance = 0
        prev = path[0]
        for curr in path[1:]:
            distance += self.distances[scan][prev[0]][curr[0]]
            prev = curr
        self.scores['trajectory_lengths'].append(distance)
        self.scores['shortest_lengths'].append(self.distances[scan][start][goal])

    def score(self, results, complete):
        self.scores = {k: [] for k in ['visible', 'oracle_visible', 'nav_errors',
                                       'trajectory_steps', 'trajectory_lengths',
                                       'shortest_lengths']}
        instr_ids = set(self.instr_ids)
        items = [r for r in results if r['instr_id'] in instr_ids]
        key = lambda i: i.split('_')[0] + '_' + i.split('_')[1]
        self._load(set(self.gt[key(r['instr_id'])]['scan'] for r in items))
        for item in items:
            if item['instr_id'] in instr_ids:
                instr_ids.remove(item['instr_id'])
                self._score_item(item['instr_id'], item['trajectory'])
        if complete:
            assert len(instr_ids) == 0, 'Missing %d of %d instruction ids' % (
                len(instr_ids), len(self.instr_ids))
        s = self.scores
        spl = [float(visible == 1) * l / max(l, p, 0.01)
               for visible, p, l in
               zip(s['visible'], s['trajectory_lengths'], s['shortest_lengths'])]
        n = len(s['visible'])
        return {
            'episodes': n,
            'TL': mean(s['trajectory_lengths']),
            'NE': mean(s['nav_errors']),
            'OSR': 100.0 * sum(s['oracle_visible']) / n if n else 0.0,
            'SR': 100.0 * sum(s['visible']) / n if n else 0.0,
            'SPL': 100.0 * mean(spl),
        }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--task', choices=['r2r', 'reverie'], required=True)
    ap.add_argument('--results', required=True, help='results.json (official format)')
    ap.add_argument('--split-file', required=True, help='the split the results are for')
    ap.add_argument('--data', required=True, help='data folder (mp3d/, reverie/)')
    ap.add_argument('--instr-type', default='instructions',
                    choices=['instructions', 'instructions_l'])
    ap.add_argument('--complete', action='store_true',
                    help='assert that every instruction of the split is scored')
    args = ap.parse_args()
    with open(args.results) as f:
        results = json.load(f)
    if isinstance(results, dict):
        results = list(results.values())
    if args.task == 'r2r':
        ev = R2REvaluation(args.split_file, args.data)
    else:
        ev = ReverieEvaluation(args.split_file, args.data, args.instr_type)
    json.dump(ev.score(results, args.complete), sys.stdout, indent=2)
    sys.stdout.write('\n')


if __name__ == '__main__':
    main()
