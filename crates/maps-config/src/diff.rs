//! Key-by-key differences between two configurations (why a resumed run is refused).

use std::collections::BTreeMap;
use std::fmt;

use toml::Value;

/// One key whose value differs; `None` where a side lacks the key.
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    /// Full dotted path of the key.
    pub key: String,
    pub old: Option<String>,
    pub new: Option<String>,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let show = |v: &Option<String>| v.clone().unwrap_or_else(|| "(absent)".to_string());
        write!(
            f,
            "{}: {} -> {}",
            self.key,
            show(&self.old),
            show(&self.new)
        )
    }
}

/// Every key whose value differs between `old` and `new`, sorted by key. Tables are compared
/// key by key; any other value (arrays included) as a whole.
pub fn diff(old: &Value, new: &Value) -> Vec<Difference> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten(old, "", &mut a);
    flatten(new, "", &mut b);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| Difference {
            key: k.clone(),
            old: a.get(k).cloned(),
            new: b.get(k).cloned(),
        })
        .collect()
}

fn flatten(value: &Value, prefix: &str, out: &mut BTreeMap<String, String>) {
    match value {
        Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(v, &key, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::resolve;

    #[test]
    fn lists_changed_keys_only() {
        let (_, a) = resolve(&["microgrid"], &[]).unwrap();
        let (_, b) = resolve(
            &["microgrid"],
            &["train.batch=16".into(), "agent.device=cpu".into()],
        )
        .unwrap();
        let d = diff(&a, &b);
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].to_string(), "agent.device: \"auto\" -> \"cpu\"");
        assert_eq!(d[1].to_string(), "train.batch: 50 -> 16");
        assert!(diff(&a, &a).is_empty());
    }
}
