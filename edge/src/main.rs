use clap::Parser;
use sfco_edge::cli::{Cli, Command};
use std::process::ExitCode;

#[tokio::main]
async fn main() -> ExitCode {
    sfco_net::init_tracing();
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Confidence { input, bound }) => {
            match sfco_edge::cli::confidence::from_file(&input, bound) {
                Ok(report) => match serde_json::to_string(&report) {
                    Ok(json) => {
                        println!("{json}");
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(&e.to_string()),
                },
                Err(e) => fail(&e.to_string()),
            }
        }
        None => match sfco_edge::cli::run(cli.run).await {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(&format!("{e:#}")),
        },
    }
}

fn fail(msg: &str) -> ExitCode {
    eprintln!("sfco-edge: {msg}");
    ExitCode::from(2)
}
