//! Readers of the benchmark data files: [`sfco_benchdata`]'s, under the simulator's
//! paths (see that crate for the files and the data folder's precedence).

pub use sfco_benchdata::boxes::{boxes_path, load_boxes, BoxObject, ScanBoxes};
pub use sfco_benchdata::connectivity::{
    connectivity_path, load_connectivity, load_scans, ConnectivityEntry,
};
pub use sfco_benchdata::tasks::{load_r2r, load_reverie, R2rPath, ReveriePath};
pub use sfco_benchdata::{read_json, resolve_data_dir, DataError};
