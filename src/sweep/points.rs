//! Points of a sweep and their numbering.
//!
//! Tables of the sweep file are flattened to dotted scene keys, so `"stimulus.amplitude_mv" =
//! [...]` and a nested `[grid.stimulus] amplitude_mv = [...]` are the same key. **Numbering**
//! (stable; part of the file format): a `[grid]` is the Cartesian product of its lists in the
//! order the keys are written in the file, the *last* key varying fastest (as nested loops
//! written top to bottom), each list in its written order; `[[points]]` are numbered in the
//! order they are written. The swept keys are the grid's keys, or the union of the points'
//! keys in order of first appearance (a point that does not give a key keeps the scene's
//! value; its cell in the table is empty).

use std::collections::HashMap;

/// Most points one sweep may have (a typo such as a 10⁶-entry list is caught here).
pub const MAX_POINTS: usize = 1_000_000;

/// One point: the value of each swept key (by position in [`super::Sweep::keys`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub index: usize,
    pub values: Vec<Option<toml::Value>>,
}

impl Point {
    /// `KEY=VALUE` overrides for the keys this point gives.
    pub fn sets(&self, keys: &[String]) -> Vec<String> {
        keys.iter()
            .zip(&self.values)
            .filter_map(|(k, v)| v.as_ref().map(|v| set_arg(k, v)))
            .collect()
    }
}

/// `KEY=VALUE` with the value written as TOML (what `--set` reads back).
pub fn set_arg(key: &str, value: &toml::Value) -> String {
    format!("{key}={value}")
}

/// Where keys are written in the sweep file (for errors naming the line).
pub struct Spans<'a> {
    pub text: &'a str,
    pub doc: &'a toml_edit::Document<&'a str>,
}

impl Spans<'_> {
    /// 1-based line of a dotted key of the sweep file (`grid.run.seed`, `points.2.run.seed`,
    /// `columns.1`); a key that is a quoted dotted name (`"run.seed"`) is found as well.
    pub fn line(&self, key: &str) -> Option<usize> {
        let segs: Vec<&str> = key.split('.').collect();
        self.line_of(find(self.doc.as_item(), &segs)?)
    }

    /// 1-based line where `item` starts.
    fn line_of(&self, item: &toml_edit::Item) -> Option<usize> {
        let span = item
            .span()
            .or_else(|| item.as_table().and_then(|t| t.span()))?;
        Some(
            self.text[..span.start.min(self.text.len())]
                .matches('\n')
                .count()
                + 1,
        )
    }

    /// Every line the dotted `key` is written on, however its segments are quoted together.
    pub fn lines(&self, key: &str) -> Vec<usize> {
        let segs: Vec<&str> = key.split('.').collect();
        let mut found = Vec::new();
        find_all(self.doc.as_item(), &segs, &mut found);
        let mut lines: Vec<usize> = found.into_iter().filter_map(|i| self.line_of(i)).collect();
        lines.sort_unstable();
        lines.dedup();
        lines
    }

    /// Dotted keys under the table at `prefix`, in the order written.
    fn order(&self, prefix: &[&str]) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(item) = find(self.doc.as_item(), prefix) {
            walk(item, "", &mut out);
        }
        out
    }
}

/// The item at `segs`, trying every split of the segments into (possibly quoted dotted) keys.
fn find<'i>(item: &'i toml_edit::Item, segs: &[&str]) -> Option<&'i toml_edit::Item> {
    if segs.is_empty() {
        return Some(item);
    }
    for n in (1..=segs.len()).rev() {
        let name = segs[..n].join(".");
        let next = match name.parse::<usize>() {
            Ok(i) if n == 1 && (item.is_array() || item.is_array_of_tables()) => item.get(i),
            _ => item.as_table_like().and_then(|t| t.get(&name)),
        };
        if let Some(found) = next.and_then(|next| find(next, &segs[n..])) {
            return Some(found);
        }
    }
    None
}

/// Every item at `segs`, over all splits of the segments into (possibly quoted dotted) keys.
fn find_all<'i>(item: &'i toml_edit::Item, segs: &[&str], out: &mut Vec<&'i toml_edit::Item>) {
    if segs.is_empty() {
        out.push(item);
        return;
    }
    for n in 1..=segs.len() {
        let name = segs[..n].join(".");
        if let Some(next) = item.as_table_like().and_then(|t| t.get(&name)) {
            find_all(next, &segs[n..], out);
        }
    }
}

fn walk(item: &toml_edit::Item, prefix: &str, out: &mut Vec<String>) {
    match item.as_table_like() {
        Some(t) => {
            for (k, v) in t.iter() {
                let key = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(v, &key, out);
            }
        }
        None => out.push(prefix.to_string()),
    }
}

/// Dotted key → value of a table, tables flattened.
fn flatten(table: &toml::Table, prefix: &str, out: &mut HashMap<String, toml::Value>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(t, &key, out),
            v => {
                out.insert(key, v.clone());
            }
        }
    }
}

/// A table's dotted keys with their values, in the order written in the file at `at`.
fn ordered(
    table: &toml::Table,
    spans: &Spans,
    at: &[&str],
) -> Result<Vec<(String, toml::Value)>, (String, String)> {
    let mut values = HashMap::new();
    flatten(table, "", &mut values);
    let mut out: Vec<(String, toml::Value)> = Vec::new();
    for key in spans.order(at) {
        if out.iter().any(|(k, _)| *k == key) {
            let at_key = format!("{}.{key}", at.join("."));
            let lines: Vec<String> = spans.lines(&at_key).iter().map(usize::to_string).collect();
            return Err((
                at_key,
                format!(
                    "`{key}` is given twice, on lines {} (a quoted dotted name and a nested \
                     table are one key): give it once",
                    lines.join(" and ")
                ),
            ));
        }
        let value = values.remove(&key).ok_or_else(|| {
            (
                format!("{}.{key}", at.join(".")),
                "could not be read back from the file".to_string(),
            )
        })?;
        out.push((key, value));
    }
    Ok(out)
}

/// The `[set]` table as ordered `(key, value)` pairs.
pub fn flatten_sets(
    set: &toml::Table,
    spans: &Spans,
) -> Result<Vec<(String, toml::Value)>, (String, String)> {
    ordered(set, spans, &["set"])
}

/// The swept keys and every point, numbered (module doc). Errors are `(sweep-file key,
/// message)`.
pub fn expand(
    grid: Option<&toml::Table>,
    points: Option<&[toml::Table]>,
    spans: &Spans,
) -> Result<(Vec<String>, Vec<Point>), (String, String)> {
    match (grid, points) {
        (Some(_), Some(_)) => Err((
            "points".into(),
            "give either [grid] or [[points]], not both".into(),
        )),
        (None, None) => Err((
            "grid".into(),
            "the sweep has no points: give a [grid] of lists or [[points]] tables".into(),
        )),
        (Some(grid), None) => expand_grid(grid, spans),
        (None, Some(points)) => expand_points(points, spans),
    }
}

fn expand_grid(
    grid: &toml::Table,
    spans: &Spans,
) -> Result<(Vec<String>, Vec<Point>), (String, String)> {
    let entries = ordered(grid, spans, &["grid"])?;
    if entries.is_empty() {
        return Err((
            "grid".into(),
            "empty: give at least one key and its list".into(),
        ));
    }
    let mut keys = Vec::new();
    let mut lists = Vec::new();
    let mut total = 1usize;
    for (key, value) in entries {
        let at = format!("grid.{key}");
        let toml::Value::Array(list) = value else {
            return Err((at, "must be a list of values, e.g. [1, 2, 3]".into()));
        };
        if list.is_empty() {
            return Err((at, "empty list: the grid would have no points".into()));
        }
        total = total
            .checked_mul(list.len())
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| {
                (
                    at.clone(),
                    format!("the grid has more than {MAX_POINTS} points"),
                )
            })?;
        keys.push(key);
        lists.push(list);
    }
    let points = (0..total)
        .map(|index| {
            // Mixed radix, last key fastest.
            let mut rest = index;
            let mut values = vec![None; lists.len()];
            for (slot, list) in values.iter_mut().zip(&lists).rev() {
                *slot = Some(list[rest % list.len()].clone());
                rest /= list.len();
            }
            Point { index, values }
        })
        .collect();
    Ok((keys, points))
}

fn expand_points(
    tables: &[toml::Table],
    spans: &Spans,
) -> Result<(Vec<String>, Vec<Point>), (String, String)> {
    if tables.is_empty() {
        return Err((
            "points".into(),
            "empty: give at least one [[points]] table".into(),
        ));
    }
    if tables.len() > MAX_POINTS {
        return Err(("points".into(), format!("more than {MAX_POINTS} points")));
    }
    let mut keys: Vec<String> = Vec::new();
    let mut each = Vec::new();
    for (i, t) in tables.iter().enumerate() {
        let entries = ordered(t, spans, &["points", &i.to_string()])?;
        if entries.is_empty() {
            return Err((format!("points.{i}"), "empty point: give a key".into()));
        }
        for (k, _) in &entries {
            if !keys.contains(k) {
                keys.push(k.clone());
            }
        }
        each.push(entries);
    }
    let points = each
        .into_iter()
        .enumerate()
        .map(|(index, entries)| {
            let mut values = vec![None; keys.len()];
            for (k, v) in entries {
                if let Some(slot) = keys.iter().position(|x| *x == k) {
                    values[slot] = Some(v);
                }
            }
            Point { index, values }
        })
        .collect();
    Ok((keys, points))
}

/// Every swept key must be a key of the scene: each is applied once, with the first value any
/// point gives it, over the sweep's `[set]`. A key the scene does not have (or that runs into a
/// value or past a list) is the sweep file's error; a bad *value* is left to the point.
pub fn check_keys(
    keys: &[String],
    points: &[Point],
    scene_text: &str,
    scene_location: &str,
    sets: &[String],
    from_grid: bool,
) -> Result<(), (String, String)> {
    for (slot, key) in keys.iter().enumerate() {
        let Some((index, value)) = points
            .iter()
            .find_map(|p| p.values[slot].as_ref().map(|v| (p.index, v)))
        else {
            continue;
        };
        let mut probe = sets.to_vec();
        probe.push(set_arg(key, value));
        if let Err(crate::scene::SceneError::BadSet { message, .. }) =
            crate::scene::parse_scene_text(scene_text, scene_location, &probe, None)
            && is_structural(&message)
        {
            let at = if from_grid {
                format!("grid.{key}")
            } else {
                format!("points.{index}.{key}")
            };
            return Err((at, format!("not a scene key: {message}")));
        }
    }
    Ok(())
}

/// A `--set` failure that no value could mend: the key itself is wrong.
fn is_structural(message: &str) -> bool {
    [
        "unknown field",
        "is a value, not a table",
        "is a list: index",
        "entries, no index",
    ]
    .iter()
    .any(|m| message.contains(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spans_of(text: &str) -> (toml::Table, toml_edit::Document<&str>) {
        (
            toml::from_str(text).unwrap(),
            toml_edit::Document::parse(text).unwrap(),
        )
    }

    #[test]
    fn grid_numbers_last_key_fastest_in_file_order() {
        let text = "[grid]\n\"z.b\" = [1, 2]\n\"a.c\" = [\"x\", \"y\", \"w\"]\n";
        let (t, doc) = spans_of(text);
        let spans = Spans { text, doc: &doc };
        let grid = t["grid"].as_table().unwrap();
        let (keys, points) = expand(Some(grid), None, &spans).unwrap();
        assert_eq!(keys, ["z.b", "a.c"]);
        assert_eq!(points.len(), 6);
        assert_eq!(points[1].sets(&keys), ["z.b=1", "a.c=\"y\""]);
        assert_eq!(points[3].sets(&keys), ["z.b=2", "a.c=\"x\""]);
        assert_eq!(spans.line("grid.a.c"), Some(3));
    }

    #[test]
    fn nested_tables_are_dotted_keys_and_empty_lists_are_refused() {
        let text = "[grid.run]\nseed = [1]\n[grid.stimulus]\namplitude_mv = []\n";
        let (t, doc) = spans_of(text);
        let spans = Spans { text, doc: &doc };
        let err = expand(t["grid"].as_table(), None, &spans).unwrap_err();
        assert_eq!(err.0, "grid.stimulus.amplitude_mv");
        assert_eq!(spans.line(&err.0), Some(4));
    }

    #[test]
    fn points_take_the_union_of_keys() {
        let text = "[[points]]\n\"run.seed\" = 1\n[[points]]\n\"x.y\" = 2\n\"run.seed\" = 3\n";
        let (t, doc) = spans_of(text);
        let spans = Spans { text, doc: &doc };
        let tables: Vec<toml::Table> = t["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_table().unwrap().clone())
            .collect();
        let (keys, points) = expand(None, Some(&tables), &spans).unwrap();
        assert_eq!(keys, ["run.seed", "x.y"]);
        assert_eq!(points[0].values[1], None);
        assert_eq!(points[1].sets(&keys), ["run.seed=3", "x.y=2"]);
        assert_eq!(spans.line("points.1.x.y"), Some(4));
    }
}
