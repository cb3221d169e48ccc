//! The engine knows nothing of RL: its normal dependencies include neither `ndarray` nor
//! `flow-stages`.

#[test]
fn engine_does_not_depend_on_rl_code() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            "flow-engine",
            "-e",
            "normal",
            "--prefix",
            "none",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(
        tree.contains("flow-cache"),
        "sanity: the tree lists the engine's dependencies:\n{tree}"
    );
    for forbidden in ["ndarray", "flow-stages"] {
        assert!(
            !tree.lines().any(|l| l.starts_with(forbidden)),
            "flow-engine depends on {forbidden}:\n{tree}"
        );
    }
}
