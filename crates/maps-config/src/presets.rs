//! The configuration files compiled into the binary: the defaults and the built-in presets.

/// `configs/defaults.toml`: every key with its default value and a comment.
pub const DEFAULTS_TOML: &str = include_str!("../../../configs/defaults.toml");

/// Built-in presets, by name, in the order `maps config list` shows them.
const PRESETS: &[(&str, &str)] = &[
    (
        "microgrid",
        include_str!("../../../configs/presets/microgrid.toml"),
    ),
    (
        "microgrid-release",
        include_str!("../../../configs/presets/microgrid-release.toml"),
    ),
    (
        "microgrid-cpu",
        include_str!("../../../configs/presets/microgrid-cpu.toml"),
    ),
    (
        "macrogrid",
        include_str!("../../../configs/presets/macrogrid.toml"),
    ),
    (
        "macrogrid-cpu",
        include_str!("../../../configs/presets/macrogrid-cpu.toml"),
    ),
    ("atari", include_str!("../../../configs/presets/atari.toml")),
    ("cpu", include_str!("../../../configs/presets/cpu.toml")),
    ("tiny", include_str!("../../../configs/presets/tiny.toml")),
];

/// Names of the built-in presets.
pub fn preset_names() -> Vec<&'static str> {
    PRESETS.iter().map(|(name, _)| *name).collect()
}

/// The TOML text of a built-in preset.
pub fn preset_text(name: &str) -> Option<&'static str> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}
