//! What the CLI's tests share: the core tests' trained models, and scratch
//! directories.

// Each test file uses its own part of this.
#![allow(dead_code)]

use std::path::PathBuf;

#[path = "../../../core/tests/common/mod.rs"]
mod core_common;
#[allow(unused_imports)] // cli.rs needs only the scratch directories.
pub use core_common::*;

/// An empty scratch directory for this test process.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nidapbc-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}
