//! Field paths into a scenario's TOML table: `gains.k3`, `delays.*.amplitude`,
//! `agents.*.theta_k0`, `agents.2.neighbours.1.weight`. Segments are keys; `*` is every key of a
//! table or every element of an array; a number is an array element, counted from 1 (agent 1 is
//! `agents.1`). A path that ends on an array of numbers names each of its numbers
//! (`agents.1.theta_k0.1`, `agents.1.theta_k0.2`).

/// Every value `path` matches in `table`, in document order, with its concrete path.
pub fn matches<'a>(table: &'a mut toml::Table, path: &str) -> Vec<(String, &'a mut toml::Value)> {
    let segs: Vec<&str> = path.split('.').collect();
    let mut out = Vec::new();
    for (key, v) in table.iter_mut() {
        if segs[0] == "*" || segs[0] == key {
            walk(v, &segs[1..], key.clone(), &mut out);
        }
    }
    out
}

fn walk<'a>(
    v: &'a mut toml::Value,
    segs: &[&str],
    at: String,
    out: &mut Vec<(String, &'a mut toml::Value)>,
) {
    let Some((seg, rest)) = segs.split_first() else {
        out.push((at, v));
        return;
    };
    match v {
        toml::Value::Table(t) => {
            for (key, v) in t.iter_mut() {
                if *seg == "*" || seg == key {
                    walk(v, rest, format!("{at}.{key}"), out);
                }
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter_mut().enumerate() {
                if *seg == "*" || seg.parse::<usize>() == Ok(i + 1) {
                    walk(v, rest, format!("{at}.{}", i + 1), out);
                }
            }
        }
        _ => {}
    }
}

/// A value a path matched that is not a number: its concrete path.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NotNumber {
    /// An element of a matched array.
    #[error("{0} is not a number")]
    Element(String),
    /// A matched value, neither a number nor an array.
    #[error("{0} is not a number or an array of numbers")]
    Value(String),
}

/// The numbers of the values `path` matches, each with its concrete path (an array of numbers
/// gives one entry per element); `Err` names a matched value that is not a number.
pub fn numbers<'a>(
    table: &'a mut toml::Table,
    path: &str,
) -> Result<Vec<(String, &'a mut toml::Value)>, NotNumber> {
    let mut out = Vec::new();
    for (at, v) in matches(table, path) {
        match v {
            toml::Value::Array(a) => {
                for (i, e) in a.iter_mut().enumerate() {
                    if number(e).is_none() {
                        return Err(NotNumber::Element(format!("{at}.{}", i + 1)));
                    }
                    out.push((format!("{at}.{}", i + 1), e));
                }
            }
            v if number(v).is_some() => out.push((at, v)),
            _ => return Err(NotNumber::Value(at)),
        }
    }
    Ok(out)
}

/// The number `v` holds, if any.
pub fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Sets the number `v` holds to `x`, keeping an integer an integer (rounded).
pub fn set_number(v: &mut toml::Value, x: f64) {
    *v = match v {
        toml::Value::Integer(_) => toml::Value::Integer(x.round() as i64),
        _ => toml::Value::Float(x),
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> toml::Table {
        toml::from_str(
            "a = 1.0\n[d]\nx = { amp = 0.5 }\ny = { amp = 0.6 }\n[[agents]]\nq = [1.0, 2.0]\n[[agents]]\nq = [3.0, 4.0]\n",
        )
        .unwrap()
    }

    #[test]
    fn wildcards_keys_and_indices_from_one() {
        let mut t = table();
        let names = |t: &mut toml::Table, p: &str| -> Vec<String> {
            numbers(t, p).unwrap().into_iter().map(|(n, _)| n).collect()
        };
        assert_eq!(names(&mut t, "a"), ["a"]);
        assert_eq!(names(&mut t, "d.*.amp"), ["d.x.amp", "d.y.amp"]);
        assert_eq!(
            names(&mut t, "agents.*.q"),
            [
                "agents.1.q.1",
                "agents.1.q.2",
                "agents.2.q.1",
                "agents.2.q.2"
            ]
        );
        assert_eq!(names(&mut t, "agents.2.q.1"), ["agents.2.q.1"]);
        assert!(names(&mut t, "agents.3.q").is_empty());
        assert!(numbers(&mut t, "d").is_err(), "a table is not a number");
    }

    #[test]
    fn setting_keeps_integers_integers() {
        let mut v = toml::Value::Integer(4);
        set_number(&mut v, 5.6);
        assert_eq!(v, toml::Value::Integer(6));
        let mut f = toml::Value::Float(1.0);
        set_number(&mut f, 0.25);
        assert_eq!(f, toml::Value::Float(0.25));
    }
}
