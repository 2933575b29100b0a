//! `each`: the runs of an entry per combination of values, before the entries are typed.

use std::collections::BTreeMap;

use toml::Value;

use super::schema::Word;
use super::{invalid, Invalid};

/// Expands every entry with an `each` table into one entry per combination of the values of
/// its variables, with `{variable}` replaced in every string value (nested ones included), in
/// file order. A `{word}` left in a string after that is an error: a misspelt variable.
pub(super) fn expand_each(
    entries: &[BTreeMap<String, Value>],
) -> Result<Vec<BTreeMap<String, Value>>, Invalid> {
    let mut out = Vec::new();
    for entry in entries {
        let mut entry = entry.clone();
        let name = entry
            .get("name")
            .and_then(Value::as_str)
            .map(str::to_string);
        let combos = match entry.remove("each") {
            Some(each) => combinations(each, name.as_deref().unwrap_or(""))?,
            None => vec![Vec::new()],
        };
        for combo in combos {
            let mut expanded = BTreeMap::new();
            for (key, value) in &entry {
                let value = substitute(value, &combo);
                if let Some(word) = placeholder_in(&value) {
                    return Err(invalid(
                        format!(
                            "run `{}` has `{{{word}}}` in `{key}` but no such `each` variable",
                            name.as_deref().unwrap_or("(unnamed)")
                        ),
                        "declare it: each = { word = [\"a\", \"b\"] }, or fix the spelling",
                    ));
                }
                expanded.insert(key.clone(), value);
            }
            out.push(expanded);
        }
    }
    Ok(out)
}

/// Every combination of the values of an `each` table's variables, as (variable, value)
/// pairs. The outermost loop is the variable that comes first in the entry's `name`, so that
/// runs come out in the order of their names.
fn combinations(each: Value, name: &str) -> Result<Vec<Vec<(String, String)>>, Invalid> {
    const EXAMPLE: &str = "each = { task = [\"hflip\", \"random-noop\"] }";
    let Value::Table(vars) = each else {
        return Err(invalid(format!("`each` is {each}, not a table"), EXAMPLE));
    };
    let mut vars: Vec<(String, Value)> = vars.into_iter().collect();
    vars.sort_by_key(|(var, _)| name.find(&format!("{{{var}}}")).unwrap_or(usize::MAX));
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (var, values) in vars {
        let values = match values.try_into::<Vec<Word>>() {
            Ok(values) if !values.is_empty() => values,
            _ => {
                return Err(invalid(
                    format!("`each.{var}` is not a list of strings"),
                    EXAMPLE,
                ))
            }
        };
        let mut next = Vec::new();
        for combo in &combos {
            for v in &values {
                let mut combo = combo.clone();
                combo.push((var.clone(), v.to_string()));
                next.push(combo);
            }
        }
        combos = next;
    }
    Ok(combos)
}

fn substitute(value: &Value, vars: &[(String, String)]) -> Value {
    match value {
        Value::String(s) => {
            let mut s = s.clone();
            for (var, v) in vars {
                s = s.replace(&format!("{{{var}}}"), v);
            }
            Value::String(s)
        }
        Value::Array(items) => Value::Array(items.iter().map(|v| substitute(v, vars)).collect()),
        Value::Table(t) => Value::Table(
            t.iter()
                .map(|(k, v)| (k.clone(), substitute(v, vars)))
                .collect(),
        ),
        other => other.clone(),
    }
}

/// The first `{word}` (letters, digits, `_`, `-`) in a string of `value`.
fn placeholder_in(value: &Value) -> Option<String> {
    match value {
        Value::String(s) => {
            let mut rest = s.as_str();
            while let Some(open) = rest.find('{') {
                let after = &rest[open + 1..];
                let close = after.find('}')?;
                let word = &after[..close];
                if !word.is_empty()
                    && word
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    return Some(word.to_string());
                }
                rest = after;
            }
            None
        }
        Value::Array(items) => items.iter().find_map(placeholder_in),
        Value::Table(t) => t.values().find_map(placeholder_in),
        _ => None,
    }
}
