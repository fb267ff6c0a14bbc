//! Gives the crate a fingerprint of the gait model's source (`SRS_MODEL_SOURCE`), so
//! that the model cache (`src/model/cache.rs`) never returns a prediction that an
//! earlier build of the same version computed with other code.

use std::path::Path;

fn main() {
    let dir = Path::new("src/model");
    println!("cargo:rerun-if-changed=src/model");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map(|entries| entries.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    files.retain(|p| p.extension().is_some_and(|e| e == "rs"));
    files.sort();
    // FNV-1a, 64 bits, over each file's name and bytes.
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut feed = |bytes: &[u8]| {
        for &b in bytes {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for path in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        feed(path.to_string_lossy().as_bytes());
        feed(&std::fs::read(path).unwrap_or_default());
    }
    println!("cargo:rustc-env=SRS_MODEL_SOURCE={hash:016x}");
}
