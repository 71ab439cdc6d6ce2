use std::path::PathBuf;

use crate::models::{self, ModelError, ModelFile, ModelPackage, Wheel};

/// sha256 of "hello\n".
const HELLO: &str = "5891b5b522d5df086d0ff0b110fbd9d21bb4fc7163af34d08286a2e846f6be03";

const TOY: ModelPackage = ModelPackage {
    name: "toy",
    role: "test",
    wheels: &[Wheel {
        requirement: "toy==0",
        file: "toy.whl",
        sha256: HELLO,
    }],
    default: true,
    files: &[ModelFile {
        members: &["toy/hello.txt"],
        name: "hello.txt",
        sha256: HELLO,
    }],
};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sayzen-skills-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn verify_accepts_good_files_and_names_missing_and_corrupt_ones() {
    let dir = temp("verify");
    let err = models::verify(&TOY, &dir).unwrap_err();
    assert!(matches!(err, ModelError::Bad { .. }));
    let msg = err.to_string();
    assert!(
        msg.contains("hello.txt") && msg.contains("missing"),
        "{msg}"
    );
    assert!(msg.contains("sayzen models fetch toy"), "{msg}");

    std::fs::write(dir.join("hello.txt"), "hello\n").unwrap();
    models::verify(&TOY, &dir).unwrap();
    // Verified once: the stamp remembers it.
    assert!(dir.join(".verified").exists());
    models::verify(&TOY, &dir).unwrap();

    // Cut short (a partial download) and then damaged in place: both caught.
    std::fs::write(dir.join("hello.txt"), "hel").unwrap();
    let msg = models::verify(&TOY, &dir).unwrap_err().to_string();
    assert!(msg.contains("corrupt or partial"), "{msg}");
    // Same size as the good file: only its new mtime sends it to be hashed again (file
    // times are coarse, so let one clock tick pass first).
    std::thread::sleep(std::time::Duration::from_millis(50));
    std::fs::write(dir.join("hello.txt"), "jello\n").unwrap();
    let msg = models::verify(&TOY, &dir).unwrap_err().to_string();
    assert!(
        msg.contains("corrupt or partial") && msg.contains(HELLO),
        "{msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_models_are_named() {
    let msg = models::package("gpt-9").unwrap_err().to_string();
    assert!(
        msg.contains("gpt-9") && msg.contains("all-minilm-l6-v2"),
        "{msg}"
    );
}
