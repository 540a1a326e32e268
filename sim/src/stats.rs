//! The rules planner's object statistics from the R2R training scans
//! ([`sfco_benchdata::stats`], under the simulator's paths).

pub use sfco_benchdata::stats::{
    route_prior, stats_of_scans, train_scans, train_stats, write_train_stats, WriteStatsError,
};
