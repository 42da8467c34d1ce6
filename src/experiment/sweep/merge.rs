//! YAML merge keys in sweep files: `<<: *anchor` (or `<<: [*a, *b]`) copies an anchored
//! mapping's keys into the mapping that holds it; keys written beside the `<<` win, wherever
//! they stand. serde_yaml reads `<<` as an ordinary key, so the merges are applied
//! ([`serde_yaml::Value::apply_merge`]) to the parsed document before the typed spec is read
//! from it. Explicit keys keep their order and merged keys follow them.
//!
//! A file without merge keys is read exactly as before, with serde_yaml's own errors. With
//! them, the typed spec is read from the merged document, which has no positions: an error
//! names the key path (serde_path_to_error) and the line is found in the file's text by
//! following that path (through merges to the anchored block a key came from).

use anyhow::{anyhow, Result};
use serde::de::DeserializeOwned;
use serde_path_to_error::Segment;
use serde_yaml::Value;

const MERGE: &str = "<<";

/// The typed spec read from `text`, merge keys applied; `shown` names the file in errors.
pub(super) fn read<T: DeserializeOwned>(text: &str, shown: &str) -> Result<T> {
    let direct = || serde_yaml::from_str(text).map_err(|e| anyhow!("{shown}: {e}"));
    let Ok(mut doc) = serde_yaml::from_str::<Value>(text) else {
        return direct();
    };
    if !has_merge(&doc) {
        return direct();
    }
    check_merges(&doc, &mut Vec::new(), text, shown)?;
    put_merges_last(&mut doc);
    doc.apply_merge()
        .map_err(|e| anyhow!("{shown}: merge keys: {e}"))?;
    serde_path_to_error::deserialize(doc).map_err(|e| typed_error(e, text, shown))
}

fn has_merge(v: &Value) -> bool {
    match v {
        Value::Mapping(m) => m
            .iter()
            .any(|(k, v)| k.as_str() == Some(MERGE) || has_merge(v)),
        Value::Sequence(s) => s.iter().any(has_merge),
        Value::Tagged(t) => has_merge(&t.value),
        _ => false,
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "nothing",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Sequence(_) => "a list holding something other than mappings",
        Value::Mapping(_) => "a mapping",
        Value::Tagged(_) => "a tagged value",
    }
}

/// Refuses a merge whose value is not a mapping or a list of mappings, naming where it is.
fn check_merges(v: &Value, path: &mut Vec<String>, text: &str, shown: &str) -> Result<()> {
    match v {
        Value::Mapping(m) => {
            if let Some(merged) = m.get(MERGE) {
                let fine = match merged {
                    Value::Mapping(_) => true,
                    Value::Sequence(s) => s.iter().all(Value::is_mapping),
                    _ => false,
                };
                if !fine {
                    path.push(MERGE.into());
                    let at = position(text, path).map_or_else(String::new, |p| format!(" {p}"));
                    return Err(anyhow!(
                        "{shown}: {}: a merge key takes an anchored mapping or a list of them \
                         (`<<: *defaults`, `<<: [*a, *b]`), not {}{at}",
                        path.join("."),
                        kind(merged)
                    ));
                }
            }
            for (k, v) in m {
                path.push(k.as_str().map_or_else(|| "?".into(), str::to_string));
                check_merges(v, path, text, shown)?;
                path.pop();
            }
        }
        Value::Sequence(s) => {
            for (i, v) in s.iter().enumerate() {
                // A list item is named by its parent key, as serde_yaml's paths do.
                let last = path.pop().unwrap_or_default();
                path.push(format!("{last}[{i}]"));
                check_merges(v, path, text, shown)?;
                path.pop();
                path.push(last);
            }
        }
        Value::Tagged(t) => check_merges(&t.value, path, text, shown)?,
        _ => {}
    }
    Ok(())
}

/// Moves each `<<` to the end of its mapping, so that `apply_merge` (which swaps the last key
/// into the removed `<<`'s place) leaves the explicit keys in their written order.
fn put_merges_last(v: &mut Value) {
    match v {
        Value::Mapping(m) => {
            if let Some(merged) = m.shift_remove(MERGE) {
                m.insert(MERGE.into(), merged);
            }
            m.values_mut().for_each(put_merges_last);
        }
        Value::Sequence(s) => s.iter_mut().for_each(put_merges_last),
        Value::Tagged(t) => put_merges_last(&mut t.value),
        _ => {}
    }
}

/// `<file>: <path>: <message> at line L column C`, as serde_yaml words its own errors.
fn typed_error(
    e: serde_path_to_error::Error<serde_yaml::Error>,
    text: &str,
    shown: &str,
) -> anyhow::Error {
    let mut keys: Vec<String> = Vec::new();
    for segment in e.path().iter() {
        match segment {
            Segment::Map { key } => keys.push(key.clone()),
            Segment::Seq { index } => {
                let last = keys.pop().unwrap_or_default();
                keys.push(format!("{last}[{index}]"));
            }
            Segment::Enum { .. } | Segment::Unknown => {}
        }
    }
    let message = e.inner().to_string();
    // serde_yaml names an unknown field's mapping, not the field: so does this.
    let mut located = keys.clone();
    if let Some(field) = unknown_field(&message) {
        if keys.last().map(String::as_str) == Some(field) {
            keys.pop();
        } else {
            located.push(field.to_string());
        }
    }
    let at = position(text, &located).map_or_else(String::new, |p| format!(" {p}"));
    if keys.is_empty() {
        anyhow!("{shown}: {message}{at}")
    } else {
        anyhow!("{shown}: {}: {message}{at}", keys.join("."))
    }
}

fn unknown_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("unknown field `")?;
    rest.split('`').next()
}

/// One line of the file that holds YAML: its number (from 1), indentation and text.
#[derive(Clone, Copy)]
struct Line<'a> {
    number: usize,
    indent: usize,
    text: &'a str,
}

fn lines(text: &str) -> Vec<Line<'_>> {
    text.lines()
        .enumerate()
        .filter_map(|(i, raw)| {
            let text = raw.trim_start();
            let indent = raw.len() - text.len();
            (!text.is_empty() && !text.starts_with('#')).then_some(Line {
                number: i + 1,
                indent,
                text,
            })
        })
        .collect()
}

/// `at line L column C` of the deepest key of `path` (dotted keys, `key[i]` list items) found
/// in `text`: the key itself, or the merge (`<<`) of the mapping it came through.
fn position(text: &str, path: &[String]) -> Option<String> {
    let all = lines(text);
    let mut block: &[Line] = &all;
    let mut found: Option<(usize, usize)> = None;
    for key in path {
        let (name, in_list) = key
            .split_once('[')
            .map_or((key.as_str(), false), |(n, _)| (n, true));
        let Some((at, rest)) = find_key(&all, block, name, 0) else {
            break;
        };
        found = Some((all[at].number, all[at].indent + 1));
        block = rest;
        if in_list {
            break;
        }
    }
    found.map(|(line, column)| format!("at line {line} column {column}"))
}

/// The index (in `all`) of the line that sets `key` as a direct child of `block`, and the
/// block under it. A key missing there is looked for in the blocks its merges name; failing
/// that, the merge's own line stands for it.
fn find_key<'a>(
    all: &'a [Line<'a>],
    block: &'a [Line<'a>],
    key: &str,
    depth: usize,
) -> Option<(usize, &'a [Line<'a>])> {
    let first = block.first()?;
    let start = first.number;
    let offset = all.iter().position(|l| l.number == start)?;
    let indent = first.indent;
    let mut merge_at = None;
    for (i, line) in block.iter().enumerate() {
        if line.indent < indent {
            break;
        }
        if line.indent != indent {
            continue;
        }
        let content = line.text.strip_prefix("- ").unwrap_or(line.text);
        let under = || {
            let rest = &block[i + 1..];
            let end = rest
                .iter()
                .position(|l| l.indent <= indent)
                .unwrap_or(rest.len());
            &rest[..end]
        };
        if names_key(content, key) {
            return Some((offset + i, under()));
        }
        if names_key(content, MERGE) {
            merge_at = Some((offset + i, under(), content));
        }
    }
    let (at, rest, content) = merge_at?;
    if depth < 8 {
        if let Some(found) = find_key(all, rest, key, depth + 1) {
            return Some(found);
        }
        for anchor in content.split('*').skip(1) {
            let name: String = anchor
                .chars()
                .take_while(|c| !matches!(c, ',' | ']' | ' ' | '}'))
                .collect();
            if let Some(found) =
                anchored_block(all, &name).and_then(|block| find_key(all, block, key, depth + 1))
            {
                return Some(found);
            }
        }
    }
    Some((at, &[]))
}

fn names_key(content: &str, key: &str) -> bool {
    [key.to_string(), format!("\"{key}\""), format!("'{key}'")]
        .iter()
        .any(|k| {
            content
                .strip_prefix(k.as_str())
                .is_some_and(|rest| rest == ":" || rest.starts_with(": "))
        })
}

/// The block under the line that defines `&name`.
fn anchored_block<'a>(all: &'a [Line<'a>], name: &str) -> Option<&'a [Line<'a>]> {
    let anchor = format!("&{name}");
    let at = all.iter().position(|l| {
        l.text
            .split_whitespace()
            .any(|word| word == anchor || word.strip_suffix(',') == Some(&anchor))
    })?;
    let indent = all[at].indent;
    let rest = &all[at + 1..];
    let end = rest
        .iter()
        .position(|l| l.indent <= indent)
        .unwrap_or(rest.len());
    Some(&rest[..end])
}
