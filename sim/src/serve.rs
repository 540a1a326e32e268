//! `sfco-sim serve`: the simulator plays one robot for an external `sfco-edge`.
//!
//! It publishes an episode's task, then per step the detections and candidates, applies
//! the edge's actions, and finally scores the episodes into `--out` like `eval` does. One
//! episode (`--episode`) or a stretch of the split (`--skip`, `--limit`), one after
//! another; `summary.json` then also carries the run's system figures (the edge step as
//! the edge measured it and as the simulator saw it across the process boundary).

use crate::config::SimConfig;
use crate::drive::{drive_episode, DriveConfig, RobotLink};
use crate::env::EpisodeSim;
use crate::episodes::{self, SplitSpec};
use crate::eval;
use crate::sfco::{describe, RunOutput};
use crate::world::World;
use anyhow::{anyhow, Context};
use sfco_net::NetArgs;
use sfco_shared::keys;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Robot id the edge runs as (sfco-edge --robot ID)
    #[arg(long)]
    pub robot: String,
    /// Named split holding the episode
    #[arg(long)]
    pub split: String,
    /// Episode to play (instr_id, e.g. 4332_0); without it, the split's episodes from
    /// --skip, at most --limit of them, one after another
    #[arg(long, value_name = "INSTR_ID", conflicts_with_all = ["skip", "limit"])]
    pub episode: Option<String>,
    /// Without --episode: skip the split's first N episodes
    #[arg(long, value_name = "N")]
    pub skip: Option<usize>,
    /// Without --episode: play at most N episodes
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
    /// Hide the progress bar
    #[arg(long)]
    pub no_progress: bool,
    /// Output folder for results.json, summary.json and episodes.jsonl
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seconds to wait for the edge's liveliness token
    #[arg(long, default_value_t = 30)]
    pub wait_edge_s: u64,
    /// The simulated robot's body: ideal or realistic (`eval --robot`) [default: from the
    /// config, ideal]
    #[arg(long, value_enum)]
    pub robot_model: Option<crate::robot::Preset>,
    /// Rerun recording of the simulator's side (world/*): --rrd FILE, --rerun ADDR,
    /// --recording-id ID (the edge's id merges both into one recording)
    #[command(flatten)]
    pub record: sfco_record::RecordArgs,
    /// --ros2: play the robot on ROS 2 (rmw_zenoh) topics instead of the native keys
    #[command(flatten)]
    pub ros2: crate::serve_ros2::Ros2Args,
    #[command(flatten)]
    pub net: NetArgs,
}

pub async fn run(cfg: SimConfig, args: ServeArgs) -> anyhow::Result<()> {
    keys::validate_id(&args.robot).context("--robot")?;
    let world = World::open(cfg.data.as_deref(), cfg.world.clone())?;
    let eps = episodes::load_split_with(
        world.data_dir(),
        &SplitSpec::Named(args.split.clone()),
        cfg.eval.reverie_instructions,
    )?;
    let episodes: Vec<_> = match &args.episode {
        Some(id) => vec![eps
            .iter()
            .find(|e| &e.instr_id == id)
            .ok_or_else(|| anyhow!("no episode {id:?} in split {}", args.split))?
            .clone()],
        None => eps
            .iter()
            .skip(args.skip.unwrap_or(0))
            .take(args.limit.unwrap_or(usize::MAX))
            .cloned()
            .collect(),
    };
    if episodes.is_empty() {
        return Err(anyhow!(
            "no episodes to play: split {} has {} (--skip {})",
            args.split,
            eps.len(),
            args.skip.unwrap_or(0)
        ));
    }
    let session = sfco_net::open(&args.net).await.map_err(|e| anyhow!(e))?;
    let ros2 = args.ros2.config()?;
    let mut robot_cfg = cfg.robot.clone();
    robot_cfg.preset = args.robot_model.unwrap_or(robot_cfg.preset);
    let robot = robot_cfg.model();
    let mut ros2_robot = match ros2.enabled {
        true => {
            let closed = robot.closed_loop();
            Some(crate::serve_ros2::Ros2Robot::new(&session, &ros2, closed).await?)
        }
        false => None,
    };
    // The native keys only without --ros2: nothing would read them, and a subscriber's
    // full queue stalls the session's deliveries.
    let mut link = match ros2_robot {
        None => Some(RobotLink::new(session.clone(), &args.robot).await?),
        Some(_) => None,
    };

    // Wait for the edge (on ROS 2: a node subscribed to the waypoints).
    let alive = match &ros2_robot {
        Some(r) => r.edge_key()?,
        None => keys::edge_alive(&args.robot)?,
    };
    let wait = Duration::from_secs(args.wait_edge_s);
    if !sfco_net::wait_for_token(&session, &alive, wait)
        .await
        .map_err(|e| anyhow!(e))?
    {
        return Err(anyhow!(
            "no sfco-edge for robot {} within {} s",
            args.robot,
            args.wait_edge_s
        ));
    }
    tracing::info!(
        robot = args.robot,
        episodes = episodes.len(),
        "edge found, playing"
    );
    let drive = DriveConfig {
        max_steps: cfg.eval.max_steps + 1,
        ..DriveConfig::default()
    };
    let recorder =
        sfco_record::Recorder::open(&args.record, &sfco_record::RecorderConfig::default())?;
    let bar = crate::progress::episode_bar(episodes.len(), !args.no_progress && episodes.len() > 1);
    bar.set_message(format!("serve {}", args.robot));
    let started = Instant::now();
    let mut driven = Vec::with_capacity(episodes.len());
    let mut clock_ns = 0u64;
    for episode in &episodes {
        let sim = EpisodeSim::from_world(&world, episode, &cfg.detector, cfg.eval.seed)?
            .with_robot(
                &robot,
                cfg.eval.seed,
                &episode.instr_id,
                crate::robot::next_clock(clock_ns),
            );
        let d = match (ros2_robot.as_mut(), link.as_mut()) {
            (Some(r), _) => drive_episode(r, sim, episode, &drive, recorder.as_ref()).await?,
            (None, Some(l)) => drive_episode(l, sim, episode, &drive, recorder.as_ref()).await?,
            (None, None) => return Err(anyhow!("no robot link")),
        };
        clock_ns = d.clock_ns;
        driven.push((episode.clone(), d));
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(r) = recorder {
        r.finish_run();
    }
    let run = RunOutput {
        driven,
        edges: Vec::new(),
        cloud: None,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let records: Vec<_> = run.driven.iter().map(|(e, d)| d.record(e)).collect();
    let (scores, summary) = eval::score(&world, &episodes, &records)?;
    let mut extra = serde_json::Map::new();
    extra.insert("split".into(), args.split.clone().into());
    extra.insert("agent".into(), "sfco-external".into());
    if let Some(r) = &ros2_robot {
        extra.insert("link".into(), "ros2".into());
        extra.insert("ros2_cancels".into(), r.cancels_answered().into());
    }
    extra.insert("robot".into(), args.robot.clone().into());
    if let serde_json::Value::Object(figures) = serde_json::to_value(describe(&run))? {
        extra.extend(figures);
    }
    eval::write_outputs(&args.out, &records, &scores, &summary, &extra)?;
    let title = match &args.episode {
        Some(id) => format!("{} / {id}", args.split),
        None => format!("{} ({} episodes)", args.split, episodes.len()),
    };
    println!("{}", eval::summary_table(&title, &summary));
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(())
}
