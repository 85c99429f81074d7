//! Scenario documents as JSON values ([`super::Scenario::from_document`]): a document
//! written over its base ([`merge`]), and the path of what a failed read is about
//! ([`culprit`]). serde's messages name a value's type or an unknown key, never where in
//! the document it is; a document is read whole, so the path is found by reading it
//! again with one part of it at a time.

use serde_json::Value;

/// At most this many leaves or keys are tried by [`culprit`], so a refusal costs a
/// bounded number of reads.
const MAX_TRIES: usize = 512;

/// Writes `over` onto `base`: objects key by key (recursively), anything else replaces. An
/// object whose `mode` or `kind` differs from the base's replaces it whole (another enum
/// variant; a reward of another kind takes that kind's defaults).
pub(crate) fn merge(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            // The tags of the scenario's variants: a contact's `mode`, a reward's `kind`.
            let retag = ["mode", "kind"]
                .iter()
                .any(|t| matches!((b.get(*t), o.get(*t)), (Some(x), Some(y)) if x != y));
            if retag {
                *b = o;
                return;
            }
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// A path as the messages write it: dotted keys, `[i]` for an array's element.
fn name(path: &[Value]) -> String {
    let mut s = String::new();
    for k in path {
        match k {
            Value::String(f) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(f);
            }
            i => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Every path in `v` (keys and array indices), depth first, parents before children;
/// `leaves_only` keeps the leaves (and empty objects and arrays) alone.
fn paths(v: &Value, path: &mut Vec<Value>, leaves_only: bool, out: &mut Vec<Vec<Value>>) {
    let inner = match v {
        Value::Object(m) if !m.is_empty() => {
            for (k, x) in m {
                path.push(Value::String(k.clone()));
                if !leaves_only {
                    out.push(path.clone());
                }
                paths(x, path, leaves_only, out);
                path.pop();
            }
            true
        }
        Value::Array(a) if !a.is_empty() => {
            for (i, x) in a.iter().enumerate() {
                path.push(Value::from(i));
                paths(x, path, leaves_only, out);
                path.pop();
            }
            true
        }
        _ => false,
    };
    if !inner && leaves_only {
        out.push(path.clone());
    }
}

/// The value at `path` in `v`.
fn at<'a>(v: &'a Value, path: &[Value]) -> Option<&'a Value> {
    path.iter().try_fold(v, |v, k| match k {
        Value::String(f) => v.get(f.as_str()),
        i => v.get(i.as_u64().unwrap_or(0) as usize),
    })
}

/// The value at `path` in `v`, mutably.
fn at_mut<'a>(v: &'a mut Value, path: &[Value]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, k| match k {
        Value::String(f) => v.get_mut(f.as_str()),
        i => v.get_mut(i.as_u64().unwrap_or(0) as usize),
    })
}

/// Removes the key at `path` (its last step a key) from `v`, where it is there.
fn remove(v: &mut Value, path: &[Value]) {
    if let Some((Value::String(k), parent)) = path.split_last() {
        if let Some(Value::Object(m)) = at_mut(v, parent) {
            m.remove(k);
        }
    }
}

/// The key serde's message says is unknown (`unknown field `k`, expected ...`).
fn unknown_key(message: &str) -> Option<&str> {
    let rest = message.split_once("unknown field `")?.1;
    Some(rest.split_once('`')?.0)
}

/// The path of what makes the document `over`, written onto `base` (a document that
/// reads), fail to read with `message` (`fails` reads a merged document: its error's
/// message, `None` where it reads):
/// - an unknown key (`unknown field `k``): the first key `k` of `over` (parents before
///   children) that, with every other key `k` taken out of it (but those it lies in),
///   still makes the read fail so, named with the key (`plant.mechanics.base.zz`);
/// - else the first leaf of `over` that, written alone onto `base`, makes it fail (a
///   value of the wrong type), named as a dotted path with `[i]` for array elements; a
///   leaf inside a value of another shape than the base's (an array for an object) is
///   tried as that value;
/// - else the deepest key of `over` whose value, written alone onto `base`, makes it
///   fail (a list of the wrong length).
///
/// At most [`MAX_TRIES`] keys or leaves are tried in each step; `None` where none is
/// found.
pub(crate) fn culprit(
    base: &Value,
    over: &Value,
    message: &str,
    fails: impl Fn(&Value) -> Option<String>,
) -> Option<String> {
    if let Some(key) = unknown_key(message) {
        let mut all = Vec::new();
        paths(over, &mut Vec::new(), false, &mut all);
        let named: Vec<&Vec<Value>> = all
            .iter()
            .filter(|p| matches!(p.last(), Some(Value::String(k)) if k == key))
            .collect();
        let want = format!("unknown field `{key}`");
        for p in named.iter().take(MAX_TRIES) {
            let mut only = over.clone();
            // Every other key `k` out, but those on the way to this one.
            for q in named.iter().filter(|q| !p.starts_with(q)) {
                remove(&mut only, q);
            }
            let mut doc = base.clone();
            merge(&mut doc, only);
            if fails(&doc).is_some_and(|m| m.contains(&want)) {
                return Some(name(p));
            }
        }
    }
    let mut leaves = Vec::new();
    paths(over, &mut Vec::new(), true, &mut leaves);
    let mut tried: Option<&[Value]> = None;
    for leaf_path in leaves.iter().take(MAX_TRIES) {
        // A leaf that is not a field of the base (another contact mode, an optional
        // field the base leaves out) is named by the parser's own message; but one
        // inside a value of another shape than the base's (an array where the base has
        // an object: the valves' old form) is named by that value's path.
        let path = match at(base, leaf_path) {
            Some(_) => leaf_path.as_slice(),
            None => match reshaped(base, over, leaf_path) {
                Some(p) if tried != Some(p) => p,
                _ => continue,
            },
        };
        tried = Some(path);
        let mut doc = base.clone();
        let (Some(slot), Some(leaf)) = (at_mut(&mut doc, path), at(over, path)) else {
            continue;
        };
        *slot = leaf.clone();
        if fails(&doc).is_some() {
            return Some(name(path));
        }
    }
    // Else the deepest key of `over` whose value, written alone onto `base`, makes it
    // fail: a list of the wrong length (`plant.hydraulics.lines.head_area_m2: [1e-4]`).
    let mut keys = Vec::new();
    paths(over, &mut Vec::new(), false, &mut keys);
    keys.sort_by_key(|p| std::cmp::Reverse(p.len()));
    for path in keys.iter().take(MAX_TRIES) {
        let mut doc = base.clone();
        let (Some(slot), Some(value)) = (at_mut(&mut doc, path), at(over, path)) else {
            continue;
        };
        *slot = value.clone();
        if fails(&doc).is_some() {
            return Some(name(path));
        }
    }
    None
}

/// The deepest part of `path` that the base has, where `over` gives it another shape
/// (an array for an object, or the other way round); `None` where the shapes agree.
fn reshaped<'p>(base: &Value, over: &Value, path: &'p [Value]) -> Option<&'p [Value]> {
    let shape = |v: &Value| match v {
        Value::Object(_) => 1,
        Value::Array(_) => 2,
        _ => 0,
    };
    let deepest = (0..path.len())
        .rev()
        .map(|n| &path[..n])
        .find(|p| at(base, p).is_some())?;
    (!deepest.is_empty() && shape(at(base, deepest)?) != shape(at(over, deepest)?))
        .then_some(deepest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn an_unknown_key_is_found_where_it_is_unknown_not_where_the_name_is_known() {
        // `b` is a field inside `x` and unknown at the root: a reader that knows `x.b`.
        let base = json!({"x": {"b": 1}, "y": 2});
        let fails = |d: &Value| {
            let extra = d
                .as_object()
                .unwrap()
                .keys()
                .find(|k| !["x", "y"].contains(&k.as_str()));
            extra.map(|k| format!("unknown field `{k}`, expected `x` or `y`"))
        };
        let over = json!({"x": {"b": 3}, "b": 4});
        let m = fails(&{
            let mut d = base.clone();
            merge(&mut d, over.clone());
            d
        })
        .unwrap();
        assert_eq!(culprit(&base, &over, &m, fails).as_deref(), Some("b"));
    }

    #[test]
    fn an_array_where_the_base_has_an_object_is_named_by_its_path() {
        let base = json!({"a": {"v": {"x": 1, "y": 2}}});
        let fails = |d: &Value| (!d["a"]["v"].is_object()).then(|| "not keyed".to_string());
        let over = json!({"a": {"v": [{"x": 1}, {"x": 2}]}});
        assert_eq!(
            culprit(&base, &over, "not keyed", fails).as_deref(),
            Some("a.v")
        );
    }

    #[test]
    fn a_leaf_of_the_wrong_type_is_named_with_its_indices() {
        let base = json!({"a": {"v": [1, 2]}});
        let fails = |d: &Value| (!d["a"]["v"][1].is_number()).then(|| "invalid type".to_string());
        let over = json!({"a": {"v": [1, "x"]}});
        assert_eq!(
            culprit(&base, &over, "invalid type", fails).as_deref(),
            Some("a.v[1]")
        );
    }
}
