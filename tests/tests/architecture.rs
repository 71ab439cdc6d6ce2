//! The crates' layering (docs/ARCHITECTURE.md, the column "never"), read from `cargo
//! tree`: the pure crates' dependency trees hold no zenoh or tokio, the planner's no
//! sim or skills, and the integer kernels' nothing of the model's (no candle), so that
//! they build for another target in seconds.

use std::collections::BTreeSet;
use std::process::Command;

/// `krate`'s normal (non-dev, non-build) dependencies by name, transitively, for this
/// host (`cargo tree`, which reads the lock file and needs no network).
fn tree(krate: &str) -> BTreeSet<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO"))
        .args(["tree", "-p", krate, "-e", "normal", "--prefix", "none"])
        .args(["-f", "{p}", "--locked", "--offline"])
        .current_dir(root)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {krate}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != krate)
        .map(str::to_string)
        .collect()
}

#[test]
fn the_pure_crates_depend_only_downwards() {
    let never: [(&str, &[&str]); 6] = [
        (
            "sayzen-schemas",
            &["zenoh", "tokio", "candle-core", "rapier3d"],
        ),
        ("sayzen-sim", &["zenoh", "tokio", "candle-core"]),
        ("sayzen-skills", &["zenoh", "tokio", "sayzen-planner"]),
        (
            "sayzen-planner",
            &["sayzen-sim", "sayzen-skills", "zenoh", "tokio", "rapier3d"],
        ),
        ("sayzen-recorder", &["zenoh", "tokio", "candle-core"]),
        (
            "sayzen-kernels",
            &["candle-core", "zenoh", "tokio", "sayzen-schemas"],
        ),
    ];
    for (krate, banned) in never {
        let tree = tree(krate);
        for b in banned {
            assert!(!tree.contains(*b), "{krate} depends on {b}");
        }
    }
    // The kernels stay small: what they build on, all of it.
    let kernels = tree("sayzen-kernels");
    assert!(kernels.len() <= 20, "sayzen-kernels pulls in {kernels:?}");
    // The layering itself: the planner builds on the kernels, the actors on everything.
    assert!(tree("sayzen-planner").contains("sayzen-kernels"));
    let actors = tree("sayzen");
    for k in [
        "sayzen-sim",
        "sayzen-skills",
        "sayzen-planner",
        "sayzen-recorder",
    ] {
        assert!(actors.contains(k), "sayzen on {k}");
    }
}
