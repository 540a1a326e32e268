//! `sfco-sim`: see `sfco_sim::cli`.

use clap::Parser;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    sfco_net::init_tracing();
    sfco_sim::cli::run(sfco_sim::cli::Cli::parse()).await
}
