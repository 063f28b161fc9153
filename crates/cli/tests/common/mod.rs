//! What the CLI's tests share: the core tests' trained models, and scratch
//! directories.

// Each test file uses its own part of this: what one leaves unused is
// dead code there and not in another, so no `expect` fits (inner
// attributes are exempt from `allow_attributes`).
#![allow(dead_code, reason = "each test file uses its own part of this")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "../../../core/tests/common/mod.rs"]
pub mod core_common;

/// Runs the `nidapbc` binary of this build with `args`.
pub fn nidapbc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nidapbc"))
        .args(args)
        .output()
        .expect("run nidapbc")
}

/// A command's output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A path as an argument.
pub fn path_str(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 path")
}

/// An empty scratch directory for this test process.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nidapbc-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Walks the PNG chunk structure (signature, IHDR first, CRC of every
/// chunk, at least one IDAT, IEND last) and returns (width, height).
pub fn png_dimensions(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("PNG readable");
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    let mut at = 8;
    let mut chunks = Vec::new();
    let mut size = (0, 0);
    while at < bytes.len() {
        let len = be(&bytes[at..]) as usize;
        let kind = &bytes[at + 4..at + 8];
        let data = &bytes[at + 8..at + 8 + len];
        let crc = be(&bytes[at + 8 + len..]);
        assert_eq!(crc32(&bytes[at + 4..at + 8 + len]), crc, "bad CRC");
        if kind == b"IHDR" {
            size = (be(&data[0..]), be(&data[4..]));
        }
        chunks.push(kind.to_vec());
        at += 12 + len;
    }
    assert_eq!(at, bytes.len(), "trailing bytes");
    assert_eq!(
        chunks.first().map(Vec::as_slice),
        Some(&b"IHDR"[..]),
        "IHDR comes first"
    );
    assert_eq!(
        chunks.last().map(Vec::as_slice),
        Some(&b"IEND"[..]),
        "IEND comes last"
    );
    assert!(chunks.iter().any(|c| c == b"IDAT"), "image data present");
    size
}
