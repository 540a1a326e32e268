//! The `sfco-sim` command line: subcommands, flags and their wiring to the library.
//!
//! `sfco-sim eval` = load split -> run agent -> score -> write and print. New agents are a
//! new [`AgentChoice`] variant plus an arm in [`run_agent`]; new subcommands a new
//! [`Command`] variant.

use crate::agents::{self, AgentKind};
use crate::config::{ReverieInstructions, SimConfig};
use crate::episodes::{self, SplitSpec};
use crate::eval::{self, EpisodeRecord, RunContext};
use crate::progress::episode_bar;
use crate::provenance::Provenance;
use crate::report;
use crate::sfco::RunFigures;
use crate::sweep::{self, SweepInfo};
use crate::world::World;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use serde::Serialize;
use sfco_shared::msg::TaskKind;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Parser)]
#[command(
    name = "sfco-sim",
    version,
    about = "Matterport3D nav-graph simulator and R2R/REVERIE benchmark harness"
)]
pub struct Cli {
    /// Data folder holding mp3d/, r2r/ and reverie/ [default: $SFCO_DATA, else
    /// ../shared/data from the current folder]
    #[arg(long, global = true, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Settings file [default: config/sim.toml when present]
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run an agent over a benchmark split and score it with the official metrics
    Eval(EvalArgs),
    /// Play one simulated robot for an external sfco-edge (one episode), then score it
    Serve(crate::serve::ServeArgs),
    /// Write the rules planner's object statistics (from the R2R training scans) to the
    /// file sfco-cloud and sfco-edge load with --stats
    Stats(StatsArgs),
    /// Fit the navigator's first-move model on R2R training starts and write it (the
    /// build embeds config/first-move.json)
    FitFirstMove(crate::fit_first_move::FitFirstMoveArgs),
    /// Fit the edge's learned trigger on R2R training episodes and write it (the build
    /// embeds config/trigger.json)
    FitTrigger(crate::fit_trigger::FitTriggerArgs),
    /// Fit the route's move budget by plan (the pacing prior) on R2R training episodes
    /// by outcome and write it (the build embeds config/pacing.json)
    FitPacing(crate::fit_pacing::FitPacingArgs),
}

#[derive(Debug, Args)]
pub struct StatsArgs {
    /// Output file
    #[arg(long, value_name = "FILE", default_value = "planner-stats.json")]
    pub out: PathBuf,
}

/// `sfco-sim stats`: builds the statistics from the training scans and writes them.
fn stats_command(cfg: &SimConfig, args: &StatsArgs) -> Result<()> {
    let data = crate::data::resolve_data_dir(cfg.data.as_deref())?;
    let t0 = Instant::now();
    let stats = crate::stats::write_train_stats(&data, &args.out)?;
    let (scans, viewpoints) = stats.sources();
    let bytes = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    let summary = serde_json::json!({
        "out": args.out,
        "format": sfco_planner::stats::STATS_FORMAT,
        "version": sfco_planner::stats::STATS_VERSION,
        "scans": scans,
        "viewpoints": viewpoints,
        "labels": stats.vocabulary_len(),
        "rooms": stats.rooms().count(),
        "bytes": bytes,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    eprintln!(
        "wrote {} ({} labels, {} rooms, from {scans} scans / {viewpoints} viewpoints, {} KB)",
        args.out.display(),
        stats.vocabulary_len(),
        stats.rooms().count(),
        bytes / 1024
    );
    println!("{summary}");
    Ok(())
}

/// Agents the eval command can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AgentChoice {
    /// Follow the reference path (SR = SPL = 100)
    Shortest,
    /// Stop at the start
    Stop,
    /// The R2R paper's random agent
    Random,
    /// SFCo-Nav: simulated robots, sfco-edge and sfco-cloud over Zenoh
    Sfco,
}

impl AgentChoice {
    pub fn name(self) -> &'static str {
        match self {
            AgentChoice::Shortest => "shortest",
            AgentChoice::Stop => "stop",
            AgentChoice::Random => "random",
            AgentChoice::Sfco => "sfco",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TaskArg {
    R2r,
    Reverie,
}

impl From<TaskArg> for TaskKind {
    fn from(t: TaskArg) -> TaskKind {
        match t {
            TaskArg::R2r => TaskKind::R2r,
            TaskArg::Reverie => TaskKind::Reverie,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InstructionsArg {
    /// `instructions` (official REVERIE)
    Short,
    /// `instructions_l` (long, R2R-like)
    Long,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Named split: r2r_val_seen, r2r_train, reverie_val_seen
    #[arg(
        long,
        required_unless_present = "split_file",
        conflicts_with = "split_file"
    )]
    pub split: Option<String>,
    /// Any split file in the R2R or REVERIE format (with --task)
    #[arg(long, value_name = "PATH", requires = "task")]
    pub split_file: Option<PathBuf>,
    /// Task of --split-file
    #[arg(long, value_enum)]
    pub task: Option<TaskArg>,
    /// REVERIE instruction list [default: from the config, short]
    #[arg(long, value_enum)]
    pub instructions: Option<InstructionsArg>,
    /// Run only the first N episodes (after --skip)
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
    /// Skip the first N episodes of the split (with --limit, a slice: --skip 5000 --limit
    /// 1000 runs episodes 5,000-5,999)
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub skip: usize,
    /// Agent to run
    #[arg(long, value_enum, default_value = "shortest")]
    pub agent: AgentChoice,
    /// Seed of the agent and detector [default: from the config]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Step cap per episode [default: from the config]
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Detector field of view, degrees (360 = panorama)
    #[arg(long)]
    pub fov_deg: Option<f64>,
    /// Detector the robot runs: reverie, detr or both [default: from the config]
    #[arg(long)]
    pub detector: Option<crate::config::DetectorSource>,
    /// The describer: captions of the view ahead and towards each candidate, true or
    /// false [default: from the config]
    #[arg(long)]
    pub captions: Option<bool>,
    /// Which objects annotated at other viewpoints the robot reports: off (its own
    /// viewpoint's boxes only), seen (only those its own views towards them name) or all
    /// [default: from the config]
    #[arg(long, value_name = "off|seen|all")]
    pub line_of_sight: Option<crate::config::LineOfSight>,
    /// Detector range for line-of-sight objects, metres
    #[arg(long)]
    pub range_m: Option<f64>,
    /// Detector dropout probability
    #[arg(long)]
    pub dropout: Option<f64>,
    /// Detector position noise (standard deviation), metres
    #[arg(long)]
    pub noise_m: Option<f64>,
    /// The simulated robot: ideal (arrives exactly, knows its pose, sees once per step)
    /// or realistic (a Nav2 robot: goal tolerances, aborted moves, drifting odometry, a
    /// perception stream) [default: from the config, ideal]
    #[arg(long, value_enum)]
    pub robot: Option<crate::robot::Preset>,
    /// Probability that a move aborts [default: the robot preset's]
    #[arg(long, value_name = "P")]
    pub abort_p: Option<f64>,
    /// Hide the progress bar
    #[arg(long)]
    pub no_progress: bool,
    /// Output folder for results.json, summary.json and episodes.jsonl
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// [sfco] Run one setting per threshold over the same episodes, e.g.
    /// 1.0,0.95,0.85,0.6,0.4 (1.0 = SF-Nav); writes DIR/tau-<t>/, report.md, tradeoff.svg
    #[arg(long, value_name = "TAUS")]
    pub sweep: Option<String>,
    /// [sfco] Ablations at the base tau: chain, object-skill, chain+object-skill,
    /// bound-psi, memory, object-goal, pacing, clutter, free, first-move, world, progress, captions, detr, line-of-sight (own viewpoint's boxes only), line-of-sight-seen, line-of-sight-all, closed-loop (the edge's loop with the motion stack; with --robot realistic) (comma-separated); writes DIR/<no-chain|...>/ and the report
    #[arg(long, value_name = "LIST")]
    pub ablate: Option<String>,
    #[command(flatten)]
    pub sfco: crate::sfco::SfcoArgs,
}

/// Runs one parsed command line.
pub async fn run(cli: Cli) -> Result<()> {
    let mut cfg = SimConfig::load(cli.config.as_deref())?;
    if cli.data.is_some() {
        cfg.data = cli.data.clone();
    }
    match cli.command {
        Command::Eval(args) => tokio::task::spawn_blocking(move || eval_command(cfg, &args))
            .await
            .context("eval task")?,
        Command::Serve(args) => crate::serve::run(cfg, args).await,
        Command::Stats(args) => tokio::task::spawn_blocking(move || stats_command(&cfg, &args))
            .await
            .context("stats task")?,
        Command::FitFirstMove(args) => tokio::task::spawn_blocking(move || {
            crate::fit_first_move::fit_first_move_command(&cfg, &args)
        })
        .await
        .context("fit-first-move task")?,
        Command::FitTrigger(args) => tokio::task::spawn_blocking(move || {
            crate::fit_trigger::fit_trigger_command(&cfg, &args)
        })
        .await
        .context("fit-trigger task")?,
        Command::FitPacing(args) => {
            tokio::task::spawn_blocking(move || crate::fit_pacing::fit_pacing_command(&cfg, &args))
                .await
                .context("fit-pacing task")?
        }
    }
}

/// Applies the eval flags on top of the config (CLI wins).
pub fn apply_overrides(cfg: &mut SimConfig, args: &EvalArgs) -> Result<()> {
    let d = &mut cfg.detector;
    d.fov_deg = args.fov_deg.unwrap_or(d.fov_deg);
    d.source = args.detector.unwrap_or(d.source);
    d.captions = args.captions.unwrap_or(d.captions);
    d.range_m = args.range_m.unwrap_or(d.range_m);
    d.line_of_sight = args.line_of_sight.unwrap_or(d.line_of_sight);
    d.dropout = args.dropout.unwrap_or(d.dropout);
    d.position_noise_m = args.noise_m.unwrap_or(d.position_noise_m);
    cfg.robot.preset = args.robot.unwrap_or(cfg.robot.preset);
    cfg.robot.abort_p = args.abort_p.or(cfg.robot.abort_p);
    let e = &mut cfg.eval;
    if let Some(seed) = args.seed {
        e.seed = seed;
        d.seed = seed;
    }
    e.max_steps = args.max_steps.unwrap_or(e.max_steps);
    e.reverie_instructions = match args.instructions {
        Some(InstructionsArg::Short) => ReverieInstructions::Short,
        Some(InstructionsArg::Long) => ReverieInstructions::Long,
        None => e.reverie_instructions,
    };
    if args.no_progress {
        e.progress = false;
    }
    cfg.validate()?;
    Ok(())
}

/// Runs the chosen agent over the episodes (the place to add agents).
pub fn run_agent(
    choice: AgentChoice,
    world: &World,
    episodes: &[episodes::Episode],
    cfg: &SimConfig,
    on_done: &(dyn Fn(&EpisodeRecord) + Sync),
) -> Result<Vec<EpisodeRecord>> {
    let kind = match choice {
        AgentChoice::Shortest => AgentKind::Shortest,
        AgentChoice::Stop => AgentKind::Stop,
        AgentChoice::Random => AgentKind::Random,
        AgentChoice::Sfco => unreachable!("run_agent is not called for sfco"),
    };
    Ok(agents::run_baseline(
        world,
        episodes,
        kind,
        &cfg.detector,
        &cfg.eval,
        on_done,
    )?)
}

/// `sfco-sim eval`.
pub fn eval_command(mut cfg: SimConfig, args: &EvalArgs) -> Result<()> {
    apply_overrides(&mut cfg, args)?;
    let world = std::sync::Arc::new(World::open(cfg.data.as_deref(), cfg.world.clone())?);
    let spec = match (&args.split, &args.split_file, args.task) {
        (Some(name), _, _) => SplitSpec::Named(name.clone()),
        (None, Some(path), Some(task)) => SplitSpec::File {
            path: path.clone(),
            task: task.into(),
        },
        _ => anyhow::bail!("give --split NAME, or --split-file PATH with --task r2r|reverie"),
    };
    let mut episodes =
        episodes::load_split_with(world.data_dir(), &spec, cfg.eval.reverie_instructions)?;
    episodes.drain(..args.skip.min(episodes.len()));
    if let Some(n) = args.limit {
        episodes.truncate(n);
    }
    let task = episodes.first().map(|e| e.kind).unwrap_or_default();
    if args.sweep.is_some() || args.ablate.is_some() {
        return sweep_command(&cfg, args, world, &spec, &episodes, task);
    }
    tracing::info!(
        split = %spec.name(),
        episodes = episodes.len(),
        scans = episodes::scans_of(&episodes).len(),
        agent = args.agent.name(),
        data = %world.data_dir().display(),
        "eval"
    );

    let started = Instant::now();
    let bar = episode_bar(episodes.len(), cfg.eval.progress);
    bar.set_message(args.agent.name());
    let mut provenance = Provenance::of(&cfg, None);
    let (records, figures) = if args.agent == AgentChoice::Sfco {
        let world = world.clone();
        let run_cfg = args.sfco.run_config(&cfg, world.data_dir())?;
        provenance = Provenance::of(&cfg, Some(&run_cfg));
        let tick = bar.clone();
        let out = tokio::runtime::Handle::current().block_on(crate::sfco::run(
            world,
            episodes.clone(),
            run_cfg,
            move |_, _| tick.inc(1),
        ))?;
        let records = out.driven.iter().map(|(e, d)| d.record(e)).collect();
        (records, Some(crate::sfco::describe(&out)))
    } else {
        let records = run_agent(args.agent, &world, &episodes, &cfg, &|_| bar.inc(1))?;
        (records, None)
    };
    bar.finish_and_clear();
    let (scores, summary) = eval::score(&world, &episodes, &records)?;
    let wall_s = started.elapsed().as_secs_f64();

    let title = match provenance.oracle.mark() {
        Some(m) => format!("{} / {} [{m}]", spec.name(), args.agent.name()),
        None => format!("{} / {}", spec.name(), args.agent.name()),
    };
    let extra = eval::summary_fields(&EvalFields {
        context: run_context(&cfg, args, &spec, task),
        figures,
        wall_s,
        provenance,
    })?;
    eval::write_outputs(&args.out, &records, &scores, &summary, &extra)?;
    println!("{}", eval::summary_table(&title, &summary));
    println!(
        "wrote {}/{{results.json, summary.json, episodes.jsonl}} in {wall_s:.2} s",
        args.out.display()
    );
    Ok(())
}

/// The `summary.json` fields of a single eval besides its [`eval::Summary`].
#[derive(Serialize)]
struct EvalFields {
    #[serde(flatten)]
    context: RunContext,
    /// The full stack's figures (`--agent sfco` only).
    #[serde(flatten)]
    figures: Option<RunFigures>,
    wall_s: f64,
    provenance: Provenance,
}

/// What an eval runs on, for every `summary.json`.
fn run_context(cfg: &SimConfig, args: &EvalArgs, spec: &SplitSpec, task: TaskKind) -> RunContext {
    RunContext {
        split: spec.name(),
        task,
        agent: args.agent.name(),
        seed: cfg.eval.seed,
        instructions: cfg.eval.reverie_instructions.field(),
    }
}

/// `sfco-sim eval --sweep ... / --ablate ...`: every setting over the same episodes
/// ([`sweep::run_settings`]), then the report ([`report::write_all`]).
fn sweep_command(
    cfg: &SimConfig,
    args: &EvalArgs,
    world: std::sync::Arc<World>,
    spec: &SplitSpec,
    episodes: &[episodes::Episode],
    task: TaskKind,
) -> Result<()> {
    if args.agent != AgentChoice::Sfco {
        anyhow::bail!(
            "--sweep and --ablate need --agent sfco (got --agent {})",
            args.agent.name()
        );
    }
    let base = args.sfco.run_config(cfg, world.data_dir())?;
    let settings = sweep::settings(args.sweep.as_deref(), args.ablate.as_deref(), base.core.tau)?;
    tracing::info!(
        split = %spec.name(),
        episodes = episodes.len(),
        settings = ?settings.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "eval sweep"
    );
    let context = run_context(cfg, args, spec, task);
    let mut info = SweepInfo {
        split: spec.name(),
        task,
        episodes: episodes.len(),
        planner: sweep::planner_name(&base),
        seed: cfg.eval.seed,
        robots: base.robots,
        base_tau: base.core.tau,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        wall_s: 0.0,
        build: sweep::build_profile(),
    };
    let started = Instant::now();
    let results = sweep::run_settings(world, episodes, &base, &settings, &context, cfg, &args.out)?;
    info.wall_s = started.elapsed().as_secs_f64();
    let paths = report::write_all(&args.out, &info, &results)?;
    println!(
        "wrote {} settings under {} and {} in {:.2} s",
        results.len(),
        args.out.display(),
        paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        info.wall_s
    );
    Ok(())
}
