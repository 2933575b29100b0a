//! Resolution: defaults, then presets left to right, then `--set` overrides, checked against
//! the keys and types of `configs/defaults.toml` and deserialised into [`Config`].

use std::path::Path;

use toml::{Table, Value};

use crate::config::Config;
use crate::error::{origin_of_set, ConfigError};
use crate::presets::{preset_names, preset_text, DEFAULTS_TOML};
use crate::suggest::closest;

/// Resolves a configuration from preset names and `--set key.path=value` overrides.
///
/// Each entry of `presets` may itself hold several names separated by commas
/// (`"macrogrid,cpu"`); they are applied left to right on top of the defaults. A name is a
/// built-in preset, or a path to a TOML file when it ends in `.toml` or contains a `/`.
/// Overrides are applied after all presets, in order. Returns the typed configuration and the
/// same configuration as a TOML value (what a run directory's `config.toml` stores).
pub fn resolve(presets: &[&str], sets: &[String]) -> Result<(Config, Value), ConfigError> {
    resolve_from(defaults(), presets, sets)
}

/// Like [`resolve`], but on top of a stored configuration (`config.toml` text, e.g. the source
/// run's of a fine-tuning run) instead of the defaults alone.
pub fn resolve_over(
    base: &str,
    origin: &str,
    presets: &[&str],
    sets: &[String],
) -> Result<(Config, Value), ConfigError> {
    let schema = defaults();
    let mut merged = schema.clone();
    merge_checked(
        &mut merged,
        &schema,
        &schema,
        parse_table(base, origin)?,
        "",
        origin,
    )?;
    resolve_from(merged, presets, sets)
}

fn resolve_from(
    mut merged: Table,
    presets: &[&str],
    sets: &[String],
) -> Result<(Config, Value), ConfigError> {
    let schema = defaults();
    for name in presets
        .iter()
        .flat_map(|p| p.split(','))
        .map(str::trim)
        .filter(|n| !n.is_empty())
    {
        let (origin, text) = load_preset(name)?;
        let overlay = parse_table(&text, &origin)?;
        merge_checked(&mut merged, &schema, &schema, overlay, "", &origin)?;
    }
    for arg in sets {
        let (path, value) = parse_set(arg)?;
        let overlay = nest(&path, value);
        merge_checked(
            &mut merged,
            &schema,
            &schema,
            overlay,
            "",
            &origin_of_set(arg),
        )?;
    }
    finish(merged)
}

/// Reads a complete configuration back (a run directory's `config.toml`), with the same key
/// and type checks as [`resolve`]. Keys the text lacks take their default values, so a run
/// written before a key was added still loads.
pub fn parse_config_toml(text: &str, origin: &str) -> Result<(Config, Value), ConfigError> {
    let schema = defaults();
    let mut merged = schema.clone();
    let mut overlay = parse_table(text, origin)?;
    rename_old_keys(&mut overlay);
    merge_checked(&mut merged, &schema, &schema, overlay, "", origin)?;
    finish(merged)
}

/// Keys that were renamed, under their new names, so that older run directories still load:
/// `train.pretrain` became `train.prefill_updates` (not to be confused with `[pretrain]`).
fn rename_old_keys(config: &mut Table) {
    if let Some(Value::Table(train)) = config.get_mut("train") {
        if let Some(v) = train.remove("pretrain") {
            train.entry("prefill_updates").or_insert(v);
        }
    }
}

/// The configuration as TOML text, sections in the order of [`Config`]'s fields.
pub fn to_toml_string(config: &Config) -> String {
    toml::to_string(config).expect("every Config value is representable in TOML")
}

/// Splits `key.path=value` into the key's segments and its value.
///
/// The value is parsed as a TOML value (`10`, `1e-4`, `true`, `[4, 4]`, `"text"`); anything
/// that is not valid TOML is taken as a bare string, so `--set env.task=macrogrid` needs no
/// quotes.
pub fn parse_set(arg: &str) -> Result<(Vec<String>, Value), ConfigError> {
    let bad = |reason: &str| ConfigError::BadSet {
        arg: arg.to_string(),
        reason: reason.to_string(),
    };
    let (key, text) = arg.split_once('=').ok_or_else(|| bad("there is no `=`"))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(bad("the key is empty"));
    }
    let path: Vec<String> = key.split('.').map(|s| s.trim().to_string()).collect();
    if path.iter().any(|s| {
        s.is_empty()
            || !s
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    }) {
        return Err(bad(
            "a key is dot-separated names of letters, digits, `_` and `-`",
        ));
    }
    let text = text.trim();
    let value = match toml::from_str::<Table>(&format!("v = {text}")) {
        Ok(mut t) => t.remove("v").expect("the table has the key just parsed"),
        Err(e) => {
            if text.starts_with(['"', '\'', '[', '{']) {
                return Err(ConfigError::Parse {
                    origin: origin_of_set(arg),
                    message: first_line(&e.to_string()),
                });
            }
            Value::String(text.to_string())
        }
    };
    Ok((path, value))
}

fn defaults() -> Table {
    parse_table(DEFAULTS_TOML, "configs/defaults.toml").expect("the built-in defaults parse")
}

fn load_preset(name: &str) -> Result<(String, String), ConfigError> {
    if let Some(text) = preset_text(name) {
        return Ok((format!("preset `{name}`"), text.to_string()));
    }
    if name.ends_with(".toml") || name.contains('/') || name.contains(std::path::MAIN_SEPARATOR) {
        let path = Path::new(name);
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::PresetFile {
            path: path.to_path_buf(),
            source,
        })?;
        return Ok((format!("preset file {}", path.display()), text));
    }
    let available = preset_names();
    Err(ConfigError::UnknownPreset {
        name: name.to_string(),
        suggestion: closest(name, available.iter().copied()).map(str::to_string),
        available: available.iter().map(|s| s.to_string()).collect(),
    })
}

fn parse_table(text: &str, origin: &str) -> Result<Table, ConfigError> {
    toml::from_str::<Table>(text).map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })
}

fn first_line(s: &str) -> String {
    s.lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or(s)
        .trim()
        .to_string()
}

/// `["a", "b"]` and `v` → `{ a = { b = v } }`.
fn nest(path: &[String], value: Value) -> Table {
    let mut value = value;
    for key in path[1..].iter().rev() {
        let mut t = Table::new();
        t.insert(key.clone(), value);
        value = Value::Table(t);
    }
    let mut t = Table::new();
    t.insert(path[0].clone(), value);
    t
}

/// Merges `overlay` into `target`, where `schema` is the defaults table at the same level
/// (`root` the whole defaults, for suggestions across sections). Tables merge key by key;
/// everything else (arrays included) replaces the old value.
fn merge_checked(
    target: &mut Table,
    schema: &Table,
    root: &Table,
    overlay: Table,
    prefix: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, value) in overlay {
        let full = format!("{prefix}{key}");
        let Some(expected) = schema.get(&key) else {
            return Err(ConfigError::UnknownKey {
                suggestion: suggest(&key, schema, root, prefix),
                key: full,
                section: section_name(prefix),
                origin: origin.to_string(),
            });
        };
        match (expected, value) {
            (Value::Table(sub_schema), Value::Table(sub)) => {
                let Some(Value::Table(sub_target)) = target.get_mut(&key) else {
                    unreachable!("the merged table has the defaults' sections")
                };
                merge_checked(
                    sub_target,
                    sub_schema,
                    root,
                    sub,
                    &format!("{full}."),
                    origin,
                )?;
            }
            (expected, value) => {
                let value = coerce(expected, value, &full, origin)?;
                target.insert(key, value);
            }
        }
    }
    Ok(())
}

fn section_name(prefix: &str) -> String {
    match prefix.strip_suffix('.') {
        Some(section) => format!("section [{section}]"),
        None => "the top level".to_string(),
    }
}

/// A suggestion for an unknown key: a near spelling in the same section, else the same name
/// (or a near one) in another section, given as a full path.
fn suggest(key: &str, schema: &Table, root: &Table, prefix: &str) -> Option<String> {
    if let Some(near) = closest(key, schema.keys().map(String::as_str)) {
        return Some(format!("{prefix}{near}"));
    }
    let mut paths = Vec::new();
    collect_paths(root, "", &mut paths);
    let leaf = |p: &String| p.rsplit('.').next().unwrap_or(p).to_string();
    if let Some(exact) = paths.iter().find(|p| leaf(p) == key) {
        return Some(exact.clone());
    }
    let leaves: Vec<String> = paths.iter().map(leaf).collect();
    let near = closest(key, leaves.iter().map(String::as_str))?;
    paths.into_iter().find(|p| leaf(p) == near)
}

fn collect_paths(table: &Table, prefix: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let full = format!("{prefix}{key}");
        out.push(full.clone());
        if let Value::Table(sub) = value {
            collect_paths(sub, &format!("{full}."), out);
        }
    }
}

/// Checks `value` against the type of the default `expected`, converting where the meaning is
/// unambiguous: an integer where a float is expected, and an integral float (`1e6`) where an
/// integer is expected.
fn coerce(expected: &Value, value: Value, key: &str, origin: &str) -> Result<Value, ConfigError> {
    let mismatch = |what: &str, value: &Value| ConfigError::TypeMismatch {
        key: key.to_string(),
        expected: what.to_string(),
        found: describe(value),
        origin: origin.to_string(),
        example: expected.to_string(),
    };
    Ok(match (expected, value) {
        (Value::Integer(_), v @ Value::Integer(_)) => v,
        (Value::Integer(_), Value::Float(f))
            if f.is_finite() && f.fract() == 0.0 && f.abs() < 9.0e15 =>
        {
            Value::Integer(f as i64)
        }
        (Value::Integer(_), v) => return Err(mismatch("an integer", &v)),
        (Value::Float(_), v @ Value::Float(_)) => v,
        (Value::Float(_), Value::Integer(i)) => Value::Float(i as f64),
        (Value::Float(_), v) => return Err(mismatch("a number", &v)),
        (Value::String(_), v @ Value::String(_)) => v,
        (Value::String(_), v) => return Err(mismatch("a string", &v)),
        (Value::Boolean(_), v @ Value::Boolean(_)) => v,
        (Value::Boolean(_), v) => return Err(mismatch("true or false", &v)),
        (Value::Array(items), Value::Array(values)) => match items.first() {
            Some(first) => Value::Array(
                values
                    .into_iter()
                    .enumerate()
                    .map(|(i, v)| coerce(first, v, &format!("{key}[{i}]"), origin))
                    .collect::<Result<_, _>>()?,
            ),
            None => Value::Array(values),
        },
        (Value::Array(_), v) => return Err(mismatch("an array", &v)),
        (Value::Table(_), v) => return Err(mismatch("a section (a table of keys)", &v)),
        (Value::Datetime(_), v @ Value::Datetime(_)) => v,
        (Value::Datetime(_), v) => return Err(mismatch("a date", &v)),
    })
}

fn describe(value: &Value) -> String {
    match value {
        Value::String(s) => format!("the string {s:?}"),
        Value::Integer(i) => format!("the integer {i}"),
        Value::Float(f) => format!("the number {f}"),
        Value::Boolean(b) => format!("the boolean {b}"),
        Value::Array(_) => format!("the array {value}"),
        Value::Table(_) => "a table".to_string(),
        Value::Datetime(d) => format!("the date {d}"),
    }
}

fn finish(merged: Table) -> Result<(Config, Value), ConfigError> {
    let config: Config = serde_path_to_error::deserialize(Value::Table(merged)).map_err(|e| {
        ConfigError::InvalidValue {
            key: e.path().to_string(),
            message: explain(&e.inner().to_string()),
        }
    })?;
    config.validate()?;
    let value = Value::try_from(&config).expect("every Config value is representable in TOML");
    Ok((config, value))
}

/// Rewords serde's messages for a person editing a config file.
fn explain(message: &str) -> String {
    let message = first_line(message);
    if let Some(rest) = message.strip_prefix("unknown variant ") {
        return format!("has the unknown value {rest}");
    }
    if let Some(rest) = message.strip_prefix("invalid value: integer `") {
        let value = rest.split('`').next().unwrap_or(rest);
        return format!("must be a non-negative integer, got {value}");
    }
    format!("is not valid: {message}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sets(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn defaults_alone_resolve() {
        let (c, _) = resolve(&[], &[]).unwrap();
        assert_eq!(c.seed, 0);
        assert_eq!(c.train.train_every, 10);
        assert_eq!(c.agent.rssm.deter, 600);
    }

    #[test]
    fn the_actor_entropy_schedule_is_linear_then_constant() {
        let (c, _) = resolve(
            &[],
            &sets(&[
                "agent.behavior.actor_entropy=3e-3",
                "agent.behavior.actor_entropy_end=1e-3",
                "agent.behavior.actor_entropy_updates=100",
            ]),
        )
        .unwrap();
        let b = &c.agent.behavior;
        assert_eq!(b.actor_entropy_at(0), 3e-3);
        assert!((b.actor_entropy_at(50) - 2e-3).abs() < 1e-15);
        assert_eq!(b.actor_entropy_at(100), 1e-3);
        assert_eq!(b.actor_entropy_at(10_000), 1e-3);
        // The default is the thesis' constant weight.
        let (d, _) = resolve(&[], &[]).unwrap();
        assert_eq!(d.agent.behavior.actor_entropy_at(10_000), 3e-3);
        let bad = resolve(&[], &sets(&["agent.behavior.actor_entropy_end=-1"]));
        assert!(bad.unwrap_err().to_string().contains("actor_entropy_end"));
    }

    #[test]
    fn every_preset_resolves_alone_and_stacked_with_the_overlays() {
        for name in preset_names() {
            resolve(&[name], &[]).unwrap_or_else(|e| panic!("preset {name}: {e}"));
            resolve(&[name, "cpu"], &[]).unwrap_or_else(|e| panic!("{name},cpu: {e}"));
            resolve(&[&format!("{name},tiny")], &[]).unwrap_or_else(|e| panic!("{name},tiny: {e}"));
        }
    }

    #[test]
    fn presets_hold_the_spec_values() {
        let (a, _) = resolve(&["atari"], &[]).unwrap();
        assert_eq!(
            (
                a.train.train_every,
                a.train.prefill,
                a.train.batch,
                a.train.length
            ),
            (16, 50_000, 50, 50)
        );
        assert_eq!(
            (
                a.agent.loss.kl_scale,
                a.agent.behavior.discount,
                a.agent.behavior.actor_entropy
            ),
            (0.1, 0.999, 1e-3)
        );
        assert_eq!((a.agent.heads.layers, a.agent.heads.units), (4, 400));
        assert_eq!(a.agent.encoder.kind, crate::EncoderKind::Conv);
        assert_eq!(a.train.envs, 4);

        let (m, _) = resolve(&["microgrid"], &[]).unwrap();
        assert_eq!(
            (m.train.train_every, m.train.prefill, m.train.batch),
            (10, 5_000, 50)
        );
        assert_eq!(
            (
                m.agent.loss.kl_scale,
                m.agent.behavior.discount,
                m.agent.behavior.actor_entropy
            ),
            (1.0, 0.99, 3e-3)
        );
        assert_eq!(
            (
                m.agent.encoder.mlp_layers,
                m.agent.encoder.mlp_units,
                m.agent.decoder.mlp_units
            ),
            (1, 50, 100)
        );

        let (r, _) = resolve(&["microgrid-release"], &[]).unwrap();
        assert_eq!((r.train.batch, r.train.prefill), (25, 50_000));
        assert_eq!(
            (
                r.agent.rssm.hidden,
                r.agent.rssm.stoch,
                r.agent.rssm.classes
            ),
            (200, 8, 8)
        );
        assert_eq!(
            (
                r.agent.optim.actor_clip,
                r.agent.optim.critic_clip,
                r.agent.decoder.mlp_layers
            ),
            (10.0, 10.0, 0)
        );

        let (g, _) = resolve(&["macrogrid"], &[]).unwrap();
        assert_eq!(
            (
                g.agent.encoder.kind,
                g.agent.heads.units,
                g.agent.rssm.deter
            ),
            (crate::EncoderKind::Conv, 400, 600)
        );
        assert_eq!(
            (
                g.train.train_every,
                g.agent.loss.kl_scale,
                g.agent.behavior.discount
            ),
            (10, 1.0, 0.99)
        );

        // MacroGrid on one CPU core: tile layers (kernel = stride = 8) and microgrid-cpu's
        // small RSSM and heads.
        let (mc, _) = resolve(&["macrogrid-cpu"], &[]).unwrap();
        assert_eq!(mc.env.task, "macrogrid-5x5");
        assert_eq!((mc.agent.device, mc.agent.threads), (crate::Device::Cpu, 1));
        assert_eq!(
            (
                mc.train.steps,
                mc.train.prefill,
                mc.train.train_every,
                mc.train.batch,
                mc.train.length
            ),
            (80_000, 5_000, 5, 16, 50)
        );
        let (enc, dec) = (&mc.agent.encoder, &mc.agent.decoder);
        assert_eq!(enc.kind, crate::EncoderKind::Conv);
        assert_eq!(
            (enc.conv_depth, &enc.conv_kernels[..], &enc.conv_strides[..]),
            (16, &[8][..], &[8][..])
        );
        assert_eq!(
            (dec.conv_depth, &dec.conv_kernels[..], &dec.conv_strides[..]),
            (16, &[1, 8][..], &[1, 8][..])
        );
        assert_eq!((dec.conv_start_size, dec.conv_start_channels), (0, 16));
        assert_eq!(
            (
                mc.agent.rssm.hidden,
                mc.agent.rssm.deter,
                mc.agent.rssm.stoch,
                mc.agent.rssm.classes
            ),
            (64, 64, 8, 8)
        );
        assert_eq!((mc.agent.heads.layers, mc.agent.heads.units), (1, 100));
        assert_eq!(
            (
                mc.agent.loss.kl_scale,
                mc.agent.behavior.horizon,
                mc.agent.behavior.starts,
                mc.agent.behavior.discount
            ),
            (0.1, 15, 400, 0.95)
        );
    }

    #[test]
    fn preset_step_counts_are_multiples_of_the_environments() {
        // A round of the loop is `envs` agent steps; counts that are multiples of it make the
        // clocks fire at the same steps as with one environment.
        for name in preset_names() {
            let (c, _) = resolve(&[name], &[]).unwrap();
            let t = &c.train;
            let n = t.envs as u64;
            for (key, value) in [
                ("steps", t.steps),
                ("prefill", t.prefill),
                ("train_every", t.train_every),
                ("eval_every", t.eval_every),
                ("log_every", t.log_every),
                ("save_every", t.save_every),
            ] {
                assert_eq!(
                    value % n,
                    0,
                    "preset {name}: train.{key} = {value}, envs = {n}"
                );
            }
        }
    }

    #[test]
    fn presets_stack_left_to_right_and_sets_come_last() {
        let (c, _) = resolve(&["atari,microgrid"], &[]).unwrap();
        assert_eq!(c.train.train_every, 10);
        let (c, _) = resolve(&["microgrid", "atari"], &[]).unwrap();
        assert_eq!(c.train.train_every, 16);
        // A key only the first preset sets survives the second.
        let (c, _) = resolve(&["atari", "cpu"], &[]).unwrap();
        assert_eq!(
            (c.train.train_every, c.agent.device),
            (16, crate::Device::Cpu)
        );
        let (c, _) = resolve(
            &["atari"],
            &sets(&["train.train_every=3", "train.train_every=4"]),
        )
        .unwrap();
        assert_eq!(c.train.train_every, 4);
    }

    #[test]
    fn set_parses_toml_values_and_bare_strings() {
        let (c, v) = resolve(
            &[],
            &sets(&[
                "env.task=gym:ALE/Pong-v5",
                "agent.device=cuda",
                "train.steps=1e6",
                "agent.optim.model_lr=3e-4",
                "agent.loss.kl_scale=2",
                "agent.encoder.conv_kernels=[3, 3, 3]",
                "agent.encoder.conv_strides=[2, 2, 1]",
                "train.prioritize_ends=true",
                "seed=7",
            ]),
        )
        .unwrap();
        assert_eq!(c.env.task, "gym:ALE/Pong-v5");
        assert_eq!(c.agent.device, crate::Device::Cuda);
        assert_eq!(c.train.steps, 1_000_000);
        assert_eq!(c.agent.optim.model_lr, 3e-4);
        assert_eq!(c.agent.loss.kl_scale, 2.0);
        assert_eq!(c.agent.encoder.conv_kernels, vec![3, 3, 3]);
        assert_eq!(c.agent.encoder.conv_strides, vec![2, 2, 1]);
        assert!(c.train.prioritize_ends);
        assert_eq!(c.seed, 7);
        assert_eq!(v["train"]["steps"].as_integer(), Some(1_000_000));
    }

    #[test]
    fn unknown_keys_name_the_section_and_a_suggestion() {
        let e = resolve(&[], &sets(&["train.stpes=5"])).unwrap_err();
        match &e {
            ConfigError::UnknownKey {
                key,
                section,
                suggestion,
                origin,
            } => {
                assert_eq!(key, "train.stpes");
                assert_eq!(section, "section [train]");
                assert_eq!(suggestion.as_deref(), Some("train.steps"));
                assert_eq!(origin, "--set train.stpes=5");
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("did you mean `train.steps`?"), "{e}");

        // The right name in the wrong section points at the right section.
        let e = resolve(&[], &sets(&["train.kl_scale=1"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: Some(s), .. } if s == "agent.loss.kl_scale"),
            "{e}"
        );

        let e = resolve(&[], &sets(&["agent.rsm.deter=5"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: Some(s), section, .. }
            if s == "agent.rssm" && section == "section [agent]"),
            "{e}"
        );

        let e = resolve(&[], &sets(&["completely_wrong=1"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: None, section, .. } if section == "the top level"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_in_files_are_errors_too() {
        let dir = std::env::temp_dir().join(format!("maps-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mine.toml");
        std::fs::write(&path, "[train]\nbatchsize = 3\n").unwrap();
        let e = resolve(&[path.to_str().unwrap()], &[]).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { key, suggestion: Some(s), .. } if key == "train.batchsize" && s == "train.batch"),
            "{e}"
        );
        assert!(e.to_string().contains("mine.toml"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unknown_presets_suggest_a_name() {
        let e = resolve(&["microgird"], &[]).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownPreset { suggestion: Some(s), .. } if s == "microgrid"),
            "{e}"
        );
        assert!(
            maps_error::Diagnostic::hint(&e).is_some_and(|h| h.contains("microgrid-release")),
            "{e}"
        );
    }

    #[test]
    fn type_errors_name_the_key_and_the_expected_type() {
        let e = resolve(&[], &sets(&["train.batch=abc"])).unwrap_err();
        match &e {
            ConfigError::TypeMismatch {
                key,
                expected,
                found,
                ..
            } => {
                assert_eq!(key, "train.batch");
                assert_eq!(expected, "an integer");
                assert_eq!(found, "the string \"abc\"");
            }
            other => panic!("{other:?}"),
        }
        let e = resolve(&[], &sets(&["train.batch=2.5"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::TypeMismatch { found, .. } if found == "the number 2.5"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["agent.rssm=3"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::TypeMismatch { key, .. } if key == "agent.rssm"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["agent.encoder.conv_kernels=[4, \"x\"]"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::TypeMismatch { key, .. } if key == "agent.encoder.conv_kernels[1]"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["train.steps.x=3"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::TypeMismatch { key, .. } if key == "train.steps"),
            "{e}"
        );
    }

    #[test]
    fn bad_enum_values_and_ranges_name_the_key() {
        let e = resolve(&[], &sets(&["agent.device=gpu"])).unwrap_err();
        match &e {
            ConfigError::InvalidValue { key, message } => {
                assert_eq!(key, "agent.device");
                assert!(
                    message.contains("`gpu`") && message.contains("`cuda`"),
                    "{message}"
                );
            }
            other => panic!("{other:?}"),
        }
        let e = resolve(&[], &sets(&["train.batch=-1"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::InvalidValue { key, .. } if key == "train.batch"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["agent.loss.kl_balance=1.5"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::InvalidValue { key, .. } if key == "agent.loss.kl_balance"),
            "{e}"
        );
    }

    #[test]
    fn conv_layers_need_one_stride_per_kernel() {
        let e = resolve(&["macrogrid"], &sets(&["agent.encoder.conv_kernels=[8]"])).unwrap_err();
        match &e {
            ConfigError::InvalidValue { key, message } => {
                assert_eq!(key, "agent.encoder.conv_strides");
                assert_eq!(message, "needs one stride per kernel: 1 kernels, 4 strides");
            }
            other => panic!("{other:?}"),
        }
        let e = resolve(
            &["macrogrid"],
            &sets(&["agent.decoder.conv_strides=[2, 2, 0, 2]"]),
        )
        .unwrap_err();
        assert!(
            matches!(&e, ConfigError::InvalidValue { key, message }
                if key == "agent.decoder.conv_strides" && message.contains("at least 1")),
            "{e}"
        );
        let (c, _) = resolve(&["macrogrid-cpu"], &[]).unwrap();
        assert_eq!(c.agent.encoder.conv_strides, [8]);
    }

    #[test]
    fn malformed_sets_are_explained() {
        assert!(matches!(
            resolve(&[], &sets(&["train.steps"])),
            Err(ConfigError::BadSet { .. })
        ));
        assert!(matches!(
            resolve(&[], &sets(&["=3"])),
            Err(ConfigError::BadSet { .. })
        ));
        assert!(matches!(
            resolve(&[], &sets(&["env.task=\"open"])),
            Err(ConfigError::Parse { .. })
        ));
    }

    #[test]
    fn the_printed_config_reads_back_to_the_same_config() {
        for name in preset_names() {
            let (c, v) = resolve(&[name], &[]).unwrap();
            let text = to_toml_string(&c);
            let (c2, v2) = parse_config_toml(&text, "config.toml").unwrap();
            assert_eq!(c, c2, "{name}");
            assert_eq!(v, v2, "{name}");
        }
    }

    #[test]
    fn the_atari_section_defaults_to_the_thesis_settings_and_takes_sets() {
        let (c, _) = resolve(&[], &[]).unwrap();
        assert_eq!(c.env.atari, crate::AtariConfig::default());
        let a = &c.env.atari;
        assert_eq!(
            (a.frameskip, a.sticky, a.noops, a.size),
            (4, 0.25, 30, [64, 64])
        );
        assert!(!a.grayscale && a.full_action_space && !a.life_loss_terminal);
        assert_eq!(a.max_frames, 108_000);
        let (atari, _) = resolve(&["atari"], &[]).unwrap();
        assert_eq!(atari.env.atari, crate::AtariConfig::default());

        let (c, _) = resolve(
            &["atari"],
            &sets(&["env.atari.grayscale=true", "env.atari.size=[84, 84]"]),
        )
        .unwrap();
        assert!(c.env.atari.grayscale);
        assert_eq!(c.env.atari.size, [84, 84]);
        assert_eq!(c.env.atari.noops, 30);
        let text = to_toml_string(&c);
        assert!(
            text.contains("[env.atari]") && text.contains("grayscale = true"),
            "{text}"
        );

        let e = resolve(&[], &sets(&["env.atari.frame_skip=2"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: Some(s), section, .. }
            if s == "env.atari.frameskip" && section == "section [env.atari]"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["env.atari.sticky=1.5"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::InvalidValue { key, .. } if key == "env.atari.sticky"),
            "{e}"
        );
        let e = resolve(&[], &sets(&["env.atari.frameskip=0"])).unwrap_err();
        assert!(
            matches!(&e, ConfigError::InvalidValue { key, .. } if key == "env.atari.frameskip"),
            "{e}"
        );
    }

    #[test]
    fn a_stored_config_without_the_atari_section_still_loads() {
        // Runs written before `[env.atari]` existed resume with its defaults.
        let (c, _) = resolve(&["microgrid"], &[]).unwrap();
        let text = to_toml_string(&c);
        let start = text.find("[env.atari]").unwrap();
        let end = start + text[start..].find("\n\n").unwrap();
        let old = format!("{}{}", &text[..start], &text[end..]);
        assert!(!old.contains("frameskip"), "{old}");
        let (back, _) = parse_config_toml(&old, "config.toml").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn a_stored_config_with_the_old_prefill_updates_name_still_loads() {
        let (c, _) = resolve(&["microgrid-cpu"], &[]).unwrap();
        let old = to_toml_string(&c).replace("prefill_updates =", "pretrain =");
        let (back, _) = parse_config_toml(&old, "config.toml").unwrap();
        assert_eq!(back.train.prefill_updates, 100);
        assert_eq!(back, c);
    }

    #[test]
    fn presets_and_sets_resolve_over_a_stored_config() {
        // A fine-tuning run starts from its source run's configuration.
        let (source, _) = resolve(&["microgrid-cpu"], &["seed=4".into()]).unwrap();
        let text = to_toml_string(&source);
        let (c, _) =
            resolve_over(&text, "source", &["tiny"], &["env.task=macrogrid".into()]).unwrap();
        assert_eq!(c.seed, 4, "kept from the source");
        assert_eq!(c.agent.optim.model_lr, 1e-3, "kept from the source");
        assert_eq!(c.train.batch, 4, "the preset applies on top");
        assert_eq!(c.env.task, "macrogrid", "and the set last");
        let e = resolve_over("train.nope = 1", "source", &[], &[]).unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
    }
    #[test]
    fn defaults_file_comments_every_key() {
        // Every key line of defaults.toml is preceded by a comment line (or by another key
        // that shares the comment above it, as in a group of related keys).
        let mut commented = false;
        for line in DEFAULTS_TOML.lines().map(str::trim) {
            if line.starts_with('#') {
                commented = true;
            } else if line.starts_with('[') || line.is_empty() {
                if line.is_empty() {
                    commented = false;
                }
            } else {
                assert!(commented, "key without a comment in defaults.toml: {line}");
            }
        }
    }
}
