//! Reading a scenario: built-in or file, TOML parsing, `--set key=value`
//! overrides, then validation.

use super::{Scenario, ScenarioError, BUILTINS};

/// Sets `key` (dotted, e.g. `filter.alpha`) in a TOML table to `value`, parsed as a
/// TOML value when it parses (numbers, booleans, arrays), else as a string.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let bad = |why: &str| ScenarioError::Override(assignment.to_owned(), why.to_owned());
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| bad("expected key=value"))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value =
        match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
            // A value that parses as more than one assignment (a line break before a
            // second `key = value`) would drop the rest silently: one key per override.
            Ok(t) if t.len() > 1 => return Err(bad(
                "one key=value per override: the value holds a line break and another assignment",
            )),
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
            Err(_) => toml::Value::String(raw.to_owned()),
        };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key"));
    }
    let mut cur = table;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            if *p == "kind" {
                drop_fields_of_another_law(cur, &value);
            }
            cur.insert((*p).to_owned(), value);
            return Ok(());
        }
        let entry = cur
            .entry((*p).to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(bad(&format!("`{p}` is not a table"))),
        };
    }
    Err(bad("empty key"))
}

/// The fields of each noise law kind (the `kind` tag aside), as the scenario files,
/// batch shifts and the Python package spell them.
pub const NOISE_FIELDS: &[(&str, &[&str])] = &[
    ("gaussian", &["mean", "std"]),
    ("laplace", &["mean", "scale"]),
    ("student-t", &["mean", "scale", "dof"]),
    ("uniform", &["lo", "hi"]),
    ("mixture", &["mean1", "std1", "mean2", "std2", "weight"]),
    ("cvar-worst", &["base", "alpha", "radius", "hi"]),
    ("chance-worst", &["base", "threshold", "radius"]),
];

/// `--set true_noise.kind=student-t` on a Gaussian table: the Gaussian's `std` would
/// be an unknown field of the new law. A change of a noise law's kind drops the
/// fields the new kind does not have (`mean` stays); the ones it needs and lacks
/// are then named by the error of [`law_hint`].
fn drop_fields_of_another_law(table: &mut toml::Table, kind: &toml::Value) {
    let fields = |k: &str| NOISE_FIELDS.iter().find(|(n, _)| *n == k).map(|(_, f)| *f);
    let (Some(new), Some(old)) = (
        kind.as_str().and_then(fields),
        table.get("kind").and_then(|k| k.as_str()).and_then(fields),
    ) else {
        return;
    };
    if old == new {
        return;
    }
    table.retain(|k, _| {
        let key: &str = k;
        key == "kind" || new.contains(&key)
    });
}

/// A hint for a law table's error: the fields of every kind and how to write a
/// whole law on the command line.
fn law_hint(message: &str) -> String {
    let laws = ["true_noise", "controller_noise"];
    if !laws.iter().any(|l| message.contains(&format!("`{l}`"))) {
        return String::new();
    }
    let kinds: Vec<String> = NOISE_FIELDS
        .iter()
        .take(5)
        .map(|(k, f)| format!("{k}: {}", f.join(", ")))
        .collect();
    format!(
        " (noise laws: {}; change a kind with its fields, e.g. --set true_noise.kind=student-t --set true_noise.scale=0.08 --set true_noise.dof=3, or whole: --set 'true_noise={{kind=\"student-t\", mean=0.0, scale=0.08, dof=3.0}}'; `drcbf scenarios --schema` lists every key)",
        kinds.join("; ")
    )
}

impl Scenario {
    /// A built-in by name.
    pub fn builtin(name: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        let text = BUILTINS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| ScenarioError::Unknown(name.to_owned()))?;
        Self::from_toml_str(text, name, overrides)
    }

    /// Reads a scenario file. A relative MJCF path (`model`,
    /// `mjcf.controller_model`) is read from the working folder when it is there,
    /// else from the scenario file's folder (so a file and its models can move
    /// together).
    pub fn from_file(path: &std::path::Path, overrides: &[String]) -> Result<Self, ScenarioError> {
        let text = crate::inputs::read_capped_text(path, crate::inputs::MAX_TEXT_INPUT_BYTES)
            .map_err(|source| ScenarioError::Io {
                path: path.display().to_string(),
                source,
            })?;
        let mut s = Self::from_toml_str(&text, &path.display().to_string(), overrides)?;
        let dir = path.parent().unwrap_or(std::path::Path::new(""));
        s.model = beside(dir, &s.model);
        if let Some(m) = s.mjcf.as_mut() {
            m.controller_model = m.controller_model.as_deref().map(|c| beside(dir, c));
        }
        Ok(s)
    }

    /// Parses TOML text, applies overrides, validates.
    pub fn from_toml_str(
        text: &str,
        source_name: &str,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        let toml_err = |e: toml::de::Error| ScenarioError::Toml {
            source_name: source_name.to_owned(),
            message: e.to_string().trim().replace('\n', " "),
        };
        let mut table: toml::Table = toml::from_str(text).map_err(toml_err)?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let s: Scenario = toml::Value::Table(table).try_into().map_err(|e| {
            let message = e.to_string().trim().replace('\n', " ");
            let hint = law_hint(&message);
            ScenarioError::Toml {
                source_name: source_name.to_owned(),
                message: format!("{message}{hint}"),
            }
        })?;
        s.validate()?;
        Ok(s)
    }
}

/// `model` as given, unless it is a relative path missing from the working folder
/// but present in `dir` (the scenario file's folder): then that one.
fn beside(dir: &std::path::Path, model: &str) -> String {
    let p = std::path::Path::new(model);
    if model.starts_with("builtin:") || p.is_absolute() || p.exists() {
        return model.to_owned();
    }
    let q = dir.join(p);
    if q.exists() {
        q.display().to_string()
    } else {
        model.to_owned()
    }
}
