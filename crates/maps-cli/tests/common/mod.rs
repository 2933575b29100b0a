//! What the tests that run Gymnasium environments share: whether Python has gymnasium and
//! ale-py, and a fresh temporary folder.

use std::path::PathBuf;
use std::process::Command;

/// True when Python with gymnasium and ale-py is there. Otherwise the calling test is skipped
/// with a printed reason, unless `MAPS_REQUIRE_ALE=1` (CI) makes it a failure.
pub fn ale_available() -> bool {
    let ok = Command::new(python())
        .args(["-c", "import gymnasium, ale_py"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok && std::env::var("MAPS_REQUIRE_ALE").as_deref() == Ok("1") {
        panic!(
            "MAPS_REQUIRE_ALE=1 but `{}` cannot import gymnasium and ale_py",
            python()
        );
    }
    if !ok {
        eprintln!("skipped: `{}` cannot import gymnasium and ale_py", python());
    }
    ok
}

/// The interpreter the bridge runs (`MAPS_PYTHON`, else `python3`).
pub fn python() -> String {
    std::env::var("MAPS_PYTHON")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "python3".into())
}

/// An empty folder `maps-<test>-<pid>-<name>` in the system's temporary folder.
pub fn temp_dir(test: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-{test}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
