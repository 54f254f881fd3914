//! Field paths as keys: a scenario key written as errors name fields
//! (`density.components[0].sigma`, `vehicles.positions[2][1]`), read into [`Step`]s by
//! [`steps`] and set in a scenario's TOML table by [`set`]. Sweep axes
//! (`sweep::plan`) and the Python binding's `Scenario.replace` set values through these.

/// One step of a key: a table's key or an array's index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Step {
    Key(String),
    Index(usize),
}

/// The steps of `key`: names separated by dots, each followed by any number of `[index]`
/// (`density.components[0].sigma`, `vehicles.positions[2][0]`), the form in which errors
/// name fields; `None` when `key` is not of that form. An index too large for `usize` is
/// kept as `usize::MAX` (out of range of every array).
pub fn steps(key: &str) -> Option<Vec<Step>> {
    let mut steps = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() || name.contains(']') {
            return None;
        }
        steps.push(Step::Key(name.to_string()));
        while !rest.is_empty() {
            let (digits, after) = rest.strip_prefix('[')?.split_once(']')?;
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            steps.push(Step::Index(digits.parse().unwrap_or(usize::MAX)));
            rest = after;
        }
    }
    Some(steps)
}

/// A TOML type with its article: "an integer", "a table".
fn a_type(v: &toml::Value) -> String {
    let t = v.type_str();
    let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {t}")
}

/// Sets the value at `steps` in `table`, making the tables on the way that are missing
/// (not arrays: an index needs the table's array, and it must hold that element); an error
/// naming the path so far when a step does not fit the table. `whose` names the table in
/// the error ("the base scenario": `vehicles is an integer in the base scenario, not a
/// table`).
pub fn set(
    table: &mut toml::Table,
    steps: &[Step],
    value: toml::Value,
    whose: &str,
) -> Result<(), String> {
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_in(&mut root, steps, value, whose);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

fn set_in(
    root: &mut toml::Value,
    steps: &[Step],
    value: toml::Value,
    whose: &str,
) -> Result<(), String> {
    let mut node = root;
    let mut walked = String::new();
    for (k, step) in steps.iter().enumerate() {
        let last = k + 1 == steps.len();
        node = match (step, node) {
            (Step::Key(name), toml::Value::Table(t)) => {
                if last {
                    t.insert(name.clone(), value);
                    return Ok(());
                }
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(name);
                if !t.contains_key(name) && matches!(steps[k + 1], Step::Index(_)) {
                    return Err(format!(
                        "{walked} is not in {whose}: an index needs its array there"
                    ));
                }
                t.entry(name.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            (Step::Key(name), toml::Value::Array(_))
                if name.bytes().all(|b| b.is_ascii_digit()) =>
            {
                return Err(format!(
                    "{walked} is an array in {whose}, not a table: its element is {walked}[{name}]"
                ))
            }
            (Step::Key(_), other) => {
                return Err(format!(
                    "{walked} is {} in {whose}, not a table",
                    a_type(other)
                ))
            }
            (Step::Index(i), toml::Value::Array(items)) => {
                let len = items.len();
                let Some(item) = items.get_mut(*i) else {
                    let plural = if len == 1 { "" } else { "s" };
                    return Err(format!(
                        "{walked}[{i}]: index {i} is out of range: {walked} has {len} element{plural} in {whose}"
                    ));
                };
                if last {
                    *item = value;
                    return Ok(());
                }
                walked.push_str(&format!("[{i}]"));
                item
            }
            (Step::Index(_), other) => {
                return Err(format!(
                    "{walked} is {} in {whose}, not an array",
                    a_type(other)
                ))
            }
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_read_as_names_and_indices() {
        let key = |s: &str| Step::Key(s.into());
        assert_eq!(
            steps("density.components[0].sigma"),
            Some(vec![
                key("density"),
                key("components"),
                Step::Index(0),
                key("sigma")
            ])
        );
        assert_eq!(
            steps("vehicles.positions[12][1]"),
            Some(vec![
                key("vehicles"),
                key("positions"),
                Step::Index(12),
                Step::Index(1)
            ])
        );
        assert_eq!(
            steps("a[99999999999999999999999]"),
            Some(vec![key("a"), Step::Index(usize::MAX)])
        );
        for bad in [
            "", "a..b", ".a", "a.", "a[", "a[]", "a[-1]", "a[1x]", "a]b", "[0]", "a[0]b", "a.[0]",
        ] {
            assert_eq!(steps(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn set_replaces_elements_and_names_the_step_that_does_not_fit() {
        let mut table: toml::Table =
            toml::from_str("a = [[1, 2], [3, 4]]\nb = 5\n[c]\nd = [{ e = 1 }]\n").unwrap();
        let put = |t: &mut toml::Table, key: &str, v: i64| {
            set(
                t,
                &steps(key).unwrap(),
                toml::Value::Integer(v),
                "the table",
            )
        };
        put(&mut table, "a[1][0]", 7).unwrap();
        put(&mut table, "c.d[0].e", 8).unwrap();
        put(&mut table, "f.g", 9).unwrap();
        assert_eq!(
            table,
            toml::from_str::<toml::Table>(
                "a = [[1, 2], [7, 4]]\nb = 5\n[c]\nd = [{ e = 8 }]\n[f]\ng = 9\n"
            )
            .unwrap()
        );
        let before = table.clone();
        for (key, message) in [
            (
                "a[2]",
                "a[2]: index 2 is out of range: a has 2 elements in the table",
            ),
            ("b.x", "b is an integer in the table, not a table"),
            ("b[0]", "b is an integer in the table, not an array"),
            (
                "a.0",
                "a is an array in the table, not a table: its element is a[0]",
            ),
            // A name that is not a number gets no `[index]` hint.
            ("a.x", "a is an array in the table, not a table"),
            (
                "h[0]",
                "h is not in the table: an index needs its array there",
            ),
        ] {
            assert_eq!(put(&mut table, key, 0), Err(message.to_string()), "{key}");
        }
        assert_eq!(table, before, "none of these sets changed the table");
    }
}
