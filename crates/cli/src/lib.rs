//! The pieces of the `nidapbc` command line that are more than dispatch:
//! argument parsing, CSV simulation output, the paper's figures and the
//! benchmark table. The core they drive (`nidapbc_core`) does no I/O; this
//! crate does the terminal and the files.

pub mod animate;
pub mod args;
pub mod basin;
pub mod bench_table;
pub mod export_c;
pub mod figures;
pub mod robust;
pub mod simulate;
pub mod under;
