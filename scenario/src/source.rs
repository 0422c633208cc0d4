//! Where a field was written: the scenario's text(s) kept as spanned TOML trees, so that an
//! error found after deserialization (by a field path such as `agents[2].neighbours[0].weight`)
//! is reported at the line that holds the field, in the file that set it.
//!
//! An overlay (`base = "paper.toml"`) is merged into its base before it is read; each field is
//! then located in the most specific file that writes it.

use std::ops::Range;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// One segment of a field path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

/// `a.b[2].c` → `[Key(a), Key(b), Index(2), Key(c)]`.
fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = part.split_once('[').map_or((part, ""), |(k, r)| (k, r));
        if !key.is_empty() {
            out.push(Segment::Key(key));
        }
        while let Some((index, after)) = rest.split_once(']') {
            if let Ok(i) = index.parse() {
                out.push(Segment::Index(i));
            }
            rest = after.strip_prefix('[').unwrap_or("");
        }
    }
    out
}

/// The span of the deepest node of `path` that `root` holds, and how many segments it matched.
fn deepest(root: &Spanned<DeTable<'_>>, path: &[Segment<'_>]) -> (usize, Range<usize>) {
    let mut span = root.span();
    let mut node: Option<&DeValue<'_>> = None;
    let mut table = Some(root.get_ref());
    for (depth, seg) in path.iter().enumerate() {
        let next = match (seg, table, node) {
            (Segment::Key(k), Some(t), _) => t
                .iter()
                .find(|(key, _)| key.get_ref().as_ref() == *k)
                .map(|(_, v)| v),
            (Segment::Index(i), _, Some(DeValue::Array(a))) => a.get(*i),
            _ => None,
        };
        let Some(v) = next else {
            return (depth, span);
        };
        span = v.span();
        node = Some(v.get_ref());
        table = match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    (path.len(), span)
}

/// The field path of the smallest node whose span (key or value) contains `offset`. Every node
/// is visited: a `[table]`'s own span covers only its header, not the fields below it.
fn path_at(root: &DeTable<'_>, offset: usize) -> String {
    fn walk(v: &DeValue<'_>, offset: usize, path: &mut String, best: &mut Option<(usize, String)>) {
        let len = path.len();
        let visit = |key_span: Option<Range<usize>>,
                     span: Range<usize>,
                     child: &DeValue<'_>,
                     path: &mut String,
                     best: &mut Option<(usize, String)>| {
            let hit = span.contains(&offset) || key_span.is_some_and(|k| k.contains(&offset));
            if hit && best.as_ref().is_none_or(|(w, _)| span.len() <= *w) {
                *best = Some((span.len(), path.clone()));
            }
            walk(child, offset, path, best);
        };
        match v {
            DeValue::Table(t) => {
                for (k, child) in t.iter() {
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(k.get_ref());
                    visit(Some(k.span()), child.span(), child.get_ref(), path, best);
                    path.truncate(len);
                }
            }
            DeValue::Array(a) => {
                for (i, child) in a.iter().enumerate() {
                    path.push_str(&format!("[{i}]"));
                    visit(None, child.span(), child.get_ref(), path, best);
                    path.truncate(len);
                }
            }
            _ => {}
        }
    }
    let mut best = None;
    walk(
        &DeValue::Table(root.clone()),
        offset,
        &mut String::new(),
        &mut best,
    );
    best.map(|(_, p)| p).unwrap_or_default()
}

/// 1-based line of byte `offset` in `text`.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// The line where field `path` (`vary[2].field`) is written in TOML `text`, or, when the text
/// lacks it, where the longest part of the path is (the table a missing field belongs in);
/// `None` when nothing of it is there or the text is not TOML. For files with scenario-style
/// fields that are not scenarios (sweep files).
pub fn field_line(text: &str, path: &str) -> Option<usize> {
    let tree = DeTable::parse(text).ok()?;
    let (depth, span) = deepest(&tree, &segments(path));
    (depth > 0).then(|| line_of(text, span.start))
}

/// One scenario text. Its spanned tree is parsed again when a place is looked up: that happens
/// only on an error, and keeps the tree from borrowing the text.
#[derive(Debug)]
pub(crate) struct Source {
    /// The file's name as given (or `<built-in paper>`).
    pub file: String,
    text: String,
}

impl Source {
    /// Checks that `text` is TOML; the syntax error's line and message on failure.
    pub fn new(file: &str, text: String) -> Result<Self, (Option<usize>, String)> {
        if let Err(e) = DeTable::parse(&text) {
            let line = e.span().map(|s| line_of(&text, s.start));
            return Err((line, e.message().trim().to_string()));
        }
        Ok(Self {
            file: file.into(),
            text,
        })
    }

    /// The text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The line of byte `offset`.
    pub fn line(&self, offset: usize) -> usize {
        line_of(&self.text, offset)
    }

    fn tree(&self) -> Option<Spanned<DeTable<'_>>> {
        DeTable::parse(&self.text).ok()
    }
}

/// The files a scenario was read from, most specific first (an overlay, then its base).
#[derive(Debug)]
pub(crate) struct Sources(pub Vec<Source>);

/// A place in a scenario file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Place {
    pub file: String,
    pub line: Option<usize>,
}

impl Sources {
    /// Where field `path` is written: the first file that holds the whole path, else the one
    /// that holds the longest part of it (the table a missing field belongs in).
    pub fn locate(&self, path: &str) -> Place {
        Self::locate_in(&self.0, path)
    }

    /// [`Sources::locate`] over `sources`.
    pub fn locate_in(sources: &[Source], path: &str) -> Place {
        let segs = segments(path);
        let mut best: Option<(usize, &Source, Range<usize>)> = None;
        for s in sources {
            let Some(tree) = s.tree() else { continue };
            let (depth, span) = deepest(&tree, &segs);
            if depth == segs.len() {
                return Place {
                    file: s.file.clone(),
                    line: Some(s.line(span.start)),
                };
            }
            if best.as_ref().is_none_or(|(d, _, _)| depth > *d) {
                best = Some((depth, s, span));
            }
        }
        match best {
            Some((_, s, span)) => Place {
                file: s.file.clone(),
                line: Some(s.line(span.start)),
            },
            None => Place {
                file: String::new(),
                line: None,
            },
        }
    }

    /// The field path at byte `offset` of `merged`, the text that was deserialized.
    pub fn path_in(merged: &Source, offset: usize) -> String {
        merged
            .tree()
            .map(|t| path_at(t.get_ref(), offset))
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_paths_split_into_keys_and_indices() {
        assert_eq!(
            segments("agents[2].neighbours[0].weight"),
            vec![
                Segment::Key("agents"),
                Segment::Index(2),
                Segment::Key("neighbours"),
                Segment::Index(0),
                Segment::Key("weight"),
            ]
        );
        assert_eq!(
            segments("plant.m2"),
            vec![Segment::Key("plant"), Segment::Key("m2")]
        );
    }

    #[test]
    fn a_field_is_found_at_its_own_line_and_a_missing_one_at_its_table() {
        let text = "a = 1\n[t]\nx = 2\ny = [\n  { z = 3 },\n  { z = 4 },\n]\n";
        let s = Sources(vec![Source::new("f", text.into()).unwrap()]);
        assert_eq!(s.locate("t.x").line, Some(3));
        assert_eq!(s.locate("t.y[1].z").line, Some(6));
        assert_eq!(s.locate("t.w").line, Some(2), "missing: the table's header");
        let merged = Source::new("m", text.into()).unwrap();
        assert_eq!(
            Sources::path_in(&merged, text.find("4").unwrap()),
            "t.y[1].z"
        );
    }
}
