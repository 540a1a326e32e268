use clap::Parser;
use std::process::ExitCode;

#[tokio::main]
async fn main() -> ExitCode {
    sfco_net::init_tracing();
    match sfco_cloud::cli::run(sfco_cloud::cli::Cli::parse()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sfco-cloud: {e:#}");
            ExitCode::from(2)
        }
    }
}
