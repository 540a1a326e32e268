//! Tests against the real benchmark data in `../shared/data`.

use sfco_shared::msg::ActionKind;
use sfco_sim::agents::{run_baseline, AgentKind};
use sfco_sim::config::{DetectorConfig, EvalConfig, WorldConfig};
use sfco_sim::data::resolve_data_dir;
use sfco_sim::episodes::{load_split, scans_of, SplitSpec};
use sfco_sim::eval::score;
use sfco_sim::geom::{dist, heading_of, wrap_rad};
use sfco_sim::{EpisodeSim, SimError, World};
use std::sync::Arc;

fn world() -> World {
    World::new(
        resolve_data_dir(None).expect("data folder ../shared/data"),
        WorldConfig::default(),
    )
}

fn split(world: &World, name: &str) -> Vec<sfco_sim::Episode> {
    load_split(world.data_dir(), &SplitSpec::Named(name.into())).expect("split loads")
}

#[test]
fn shortest_scores_sr_100_and_spl_100_on_both_val_seen_splits() {
    let world = world();
    for name in ["r2r_val_seen", "reverie_val_seen"] {
        let episodes = split(&world, name);
        let records = run_baseline(
            &world,
            &episodes,
            AgentKind::Shortest,
            &DetectorConfig::default(),
            &EvalConfig::default(),
            &|_| {},
        )
        .expect("runs");
        assert_eq!(records.len(), episodes.len());
        let (scores, summary) = score(&world, &episodes, &records).expect("scores");
        assert_eq!(summary.episodes, episodes.len(), "{name}");
        assert!(
            (summary.sr - 100.0).abs() < 1e-9,
            "{name}: SR {}",
            summary.sr
        );
        assert!(
            (summary.spl - 100.0).abs() < 1e-6,
            "{name}: SPL {}",
            summary.spl
        );
        assert!(
            (summary.osr - 100.0).abs() < 1e-9,
            "{name}: OSR {}",
            summary.osr
        );
        assert!(summary.ne.abs() < 1e-9, "{name}: NE {}", summary.ne);
        // TL equals the shortest-path length of every episode.
        for s in &scores {
            assert!(s.tl_m > 0.0, "{}", s.instr_id);
            assert!((s.tl_m - s.shortest_m).abs() < 1e-6, "{}", s.instr_id);
        }
    }
}

#[test]
fn stop_and_random_agents_are_scored_below_shortest() {
    let world = world();
    let episodes: Vec<_> = split(&world, "r2r_val_seen")
        .into_iter()
        .take(200)
        .collect();
    let cfg = EvalConfig::default();
    let det = DetectorConfig::default();
    let stop = run_baseline(&world, &episodes, AgentKind::Stop, &det, &cfg, &|_| {}).unwrap();
    assert!(stop.iter().all(|r| r.trajectory.len() == 1 && r.steps == 0));
    let (_, s) = score(&world, &episodes, &stop).unwrap();
    assert_eq!(s.tl, 0.0);
    assert!(s.sr < 100.0 && s.ne > 3.0);
    let random = run_baseline(&world, &episodes, AgentKind::Random, &det, &cfg, &|_| {}).unwrap();
    assert!(random.iter().all(|r| r.steps <= 5));
    assert!(random.iter().any(|r| r.steps == 5));
    let again = run_baseline(&world, &episodes, AgentKind::Random, &det, &cfg, &|_| {}).unwrap();
    assert_eq!(
        random, again,
        "the random agent is deterministic for a seed"
    );
    let (_, r) = score(&world, &episodes, &random).unwrap();
    assert!(r.tl > 0.0 && r.sr < 100.0);
}

#[test]
fn candidate_headings_agree_with_positions() {
    let world = world();
    let episodes = split(&world, "r2r_val_seen");
    let mut checked = 0;
    for scan_id in scans_of(&episodes).iter().take(10) {
        let scan = world.scan(scan_id).unwrap();
        for at in 0..scan.len() {
            let agent_heading = 0.7 * at as f64;
            for c in scan.candidates(at, agent_heading) {
                let p = scan.positions_m[at];
                let q = scan.positions_m[c.vp];
                // Simulator heading atan2(dx, dy) of the true positions.
                let h = (q[0] - p[0]).atan2(q[1] - p[1]);
                assert!(wrap_rad(c.heading_rad - h).abs() < 1e-9);
                assert!(wrap_rad(c.rel_heading_rad - (h - agent_heading)).abs() < 1e-9);
                assert!((c.dist_m - dist(p, q)).abs() < 1e-9);
                let horiz = (q[0] - p[0]).hypot(q[1] - p[1]);
                assert!((c.elevation_rad - (q[2] - p[2]).atan2(horiz)).abs() < 1e-9);
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked}");

    // The same through the shared messages: agent frame, left positive.
    let e = &episodes[0];
    let mut sim = EpisodeSim::from_world(&world, e, &DetectorConfig::default(), 0).unwrap();
    let (_, cands) = sim.observe("r0", 0);
    assert_eq!(cands.at, e.start);
    let scan = sim.scan().clone();
    let at = scan.require(&e.start).unwrap();
    for c in &cands.candidates {
        let q = scan.positions_m[scan.require(&c.id).unwrap()];
        let p = scan.positions_m[at];
        let target = heading_of([q[0] - p[0], q[1] - p[1], 0.0]);
        let bearing = -wrap_rad(target - e.heading_rad);
        assert!((f64::from(c.bearing_rad) - bearing).abs() < 1e-5);
        let (x, y) = (f64::from(c.position_m[0]), f64::from(c.position_m[1]));
        assert!((y.atan2(x) - bearing).abs() < 1e-4, "bearing = atan2(y, x)");
        assert!(c.view_labels.is_empty());
    }
    // Moving: a non-neighbour is refused and the agent stays; a neighbour is entered
    // and faced.
    let far = scan
        .viewpoints
        .iter()
        .enumerate()
        .find(|(i, _)| *i != at && !scan.is_neighbour(at, *i))
        .map(|(_, v)| v.clone())
        .unwrap();
    let bad = ActionKind::MoveTo {
        candidate: far,
        position_m: [0.0; 3],
        bearing_rad: 0.0,
    };
    assert!(matches!(
        sim.apply(&bad),
        Err(SimError::NotANeighbour { .. })
    ));
    assert_eq!(sim.viewpoint(), e.start);
    let next = &e.reference_path[1];
    let c = cands.candidates.iter().find(|c| &c.id == next).unwrap();
    let go = ActionKind::MoveTo {
        candidate: c.id.clone(),
        position_m: c.position_m,
        bearing_rad: c.bearing_rad,
    };
    assert!(!sim.apply(&go).unwrap());
    assert_eq!(sim.viewpoint(), next);
    let q = scan.positions_m[scan.require(next).unwrap()];
    let p = scan.positions_m[at];
    let moved = heading_of([q[0] - p[0], q[1] - p[1], 0.0]);
    assert!(wrap_rad(sim.heading_rad() - moved).abs() < 1e-9);
    assert!(sim.apply(&ActionKind::Stop).unwrap());
    assert!(matches!(
        sim.apply(&ActionKind::Stop),
        Err(SimError::EpisodeOver)
    ));
    assert_eq!(sim.trajectory().len(), 2);
    assert_eq!(sim.trajectory()[0].0, e.start);
}

#[test]
fn triangulated_positions_lie_within_3_m_of_the_viewpoints_that_see_them() {
    let world = world();
    let episodes = split(&world, "reverie_val_seen");
    let (mut multi, mut accepted, mut single) = (0usize, 0usize, 0usize);
    for scan_id in scans_of(&episodes) {
        let scan = world.scan(&scan_id).unwrap();
        for obj in scan.objects.values() {
            assert!(!obj.seen_from.is_empty());
            if obj.seen_from.len() == 1 {
                single += 1;
            } else {
                multi += 1;
                accepted += usize::from(obj.triangulated);
            }
            for &v in &obj.seen_from {
                let d = dist(obj.position_m, scan.positions_m[v]);
                assert!(
                    d <= 3.0 + 1e-6,
                    "{scan_id} object {} is {d:.2} m from viewpoint {}",
                    obj.id,
                    scan.viewpoints[v]
                );
            }
        }
    }
    assert!(single > 0 && multi > 0);
    // The least-squares intersection itself (not the fallback) places most objects.
    assert!(
        accepted as f64 > 0.8 * multi as f64,
        "{accepted} of {multi} multi-view objects triangulated"
    );
}

#[test]
fn the_detector_reports_the_boxes_and_is_deterministic_by_default() {
    let world = world();
    let episodes = split(&world, "reverie_val_seen");
    let e = &episodes[0];
    let scan = world.scan(&e.scan).unwrap();
    let obj = e.target_obj.clone().unwrap();
    let goal = scan.require(e.goal()).unwrap();
    let mut ep = e.clone();
    ep.start = e.goal().to_owned();
    let det = DetectorConfig::default();
    let mut a = EpisodeSim::new(Arc::clone(&scan), &ep, &det, 1).unwrap();
    let mut b = EpisodeSim::new(Arc::clone(&scan), &ep, &det, 2).unwrap();
    let (da, _) = a.observe("r0", 0);
    let (db, _) = b.observe("r0", 0);
    let strip = |d: &sfco_shared::msg::Detections| d.objects.clone();
    assert_eq!(strip(&da), strip(&db), "default detector is deterministic");
    assert!(da.detect_s > 0.0 && a.v_time_s() == da.detect_s);
    let target = da
        .objects
        .iter()
        .find(|d| (d.track_id.as_deref()).and_then(|t| a.object_of_track(t)) == Some(obj.as_str()))
        .expect("the goal viewpoint sees the target");
    assert_eq!(target.label, scan.objects[&obj].label);
    assert_eq!(
        target.label,
        sfco_shared::labels::normalize(&scan.objects[&obj].raw_name)
    );
    // Every object annotated at the viewpoint is reported.
    assert!(scan.sightings[goal]
        .iter()
        .filter(|s| !scan.objects[&s.object_id].label.is_empty())
        .all(|s| da.objects.iter().any(|d| (d.track_id.as_deref())
            .and_then(|t| a.object_of_track(t))
            == Some(s.object_id.as_str()))));
    for d in &da.objects {
        let (x, y) = (f64::from(d.position_m[0]), f64::from(d.position_m[1]));
        assert!((y.atan2(x) - f64::from(d.bearing_rad)).abs() < 1e-3);
    }
    // A narrow field of view keeps only what is ahead.
    let narrow = DetectorConfig {
        fov_deg: 60.0,
        ..DetectorConfig::default()
    };
    let mut c = EpisodeSim::new(Arc::clone(&scan), &ep, &narrow, 1).unwrap();
    let (dc, _) = c.observe("r0", 0);
    assert!(dc.objects.len() <= da.objects.len());
    assert!(dc
        .objects
        .iter()
        .all(|d| f64::from(d.bearing_rad).abs() <= 30f64.to_radians() + 1e-5));
}

#[test]
fn a_corrupt_connectivity_file_is_an_error_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("sfco-sim-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("mp3d/connectivity")).unwrap();
    let file = dir.join("mp3d/connectivity/bad1_connectivity.json");
    let world = World::new(&dir, WorldConfig::default());
    for text in [
        "[{\"image_id\": \"a\", \"pose\": [1, 2",
        "{\"not\": \"a list\"}",
        r#"[{"image_id":"a","pose":[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1],"included":true,"unobstructed":[true,false],"visible":[true]}]"#,
    ] {
        std::fs::write(&file, text).unwrap();
        let err = world.scan("bad1").unwrap_err();
        assert!(err.to_string().contains("bad1_connectivity.json"), "{err}");
    }
    let err = world.scan("missing").unwrap_err().to_string();
    assert!(err.contains("missing_connectivity.json"), "{err}");
    let err = world.scan("../etc").unwrap_err().to_string();
    assert!(err.contains("letters and digits"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_agent_led_along_the_path_sees_only_its_next_viewpoint_until_it_leaves_it() {
    let world = world();
    let episodes = split(&world, "r2r_val_seen");
    let det = DetectorConfig::default();
    let mut checked = 0;
    for ep in episodes.iter().take(50) {
        let ids = |sim: &mut EpisodeSim| -> Vec<String> {
            let (_, c) = sim.observe("r", 0);
            c.candidates.into_iter().map(|c| c.id).collect()
        };
        let mut free = EpisodeSim::from_world(&world, ep, &det, 0).unwrap();
        let all = ids(&mut free);
        if all.len() < 2 {
            continue;
        }
        checked += 1;
        let mut led = EpisodeSim::from_world(&world, ep, &det, 0)
            .unwrap()
            .lead_along(ep, 1);
        assert_eq!(
            ids(&mut led),
            vec![ep.reference_path[1].clone()],
            "{}",
            ep.instr_id
        );
        // One move along the path: the lead is used up, every candidate is back.
        led.move_to(led.scan().index_of(&ep.reference_path[1]).unwrap())
            .unwrap();
        free.move_to(free.scan().index_of(&ep.reference_path[1]).unwrap())
            .unwrap();
        assert_eq!(ids(&mut led), ids(&mut free), "{}", ep.instr_id);
        // Led for the whole path but stepped off it at once: every candidate, always.
        let off = all.iter().find(|c| **c != ep.reference_path[1]).unwrap();
        let mut strayed = EpisodeSim::from_world(&world, ep, &det, 0)
            .unwrap()
            .lead_along(ep, ep.reference_path.len());
        let mut free = EpisodeSim::from_world(&world, ep, &det, 0).unwrap();
        for sim in [&mut strayed, &mut free] {
            let to = sim.scan().index_of(off).unwrap();
            sim.move_to(to).unwrap();
        }
        assert_eq!(ids(&mut strayed), ids(&mut free), "{}", ep.instr_id);
    }
    assert!(
        checked >= 20,
        "only {checked} episodes with a choice at the start"
    );
}
