//! Every key of a scenario file as `drcbf scenarios --schema` lists it and
//! docs/scenario-keys.md shows it, generated from the declarations in `keys.rs`:
//! the range from each key's [`Rule`](crate::error::Rule), the default from what
//! serde fills in. Keys of a tagged table carry the kind they belong to
//! (`true_noise.dof` of `student-t`); `[]` marks an array of tables
//! (`obstacles[].centre`). The tests hold the declarations to the serde structs, the
//! rules to what validation refuses, and the docs page to this output.

use super::keys::{self, Key, KeyDefault};
use super::{Scenario, ScenarioError};

/// The heading of `drcbf scenarios --schema` (and of docs/scenario-keys.md).
pub const SCHEMA_HEAD: &str = "# Scenario keys\n\nEvery key of a scenario file, as `drcbf scenarios --schema` prints it (this page is\nthat output, generated from the key declarations of the core; a test fails when it\ndrifts, and `DRCBF_UPDATE_DOCS=1 cargo test -p drcbf-core schema` rewrites it). A key\nof a tagged table names the kinds it belongs to; `[]` marks an array of tables.\n`--set KEY=VALUE` takes any of them (`--set 'filter.epsilon={confidence=0.95}'`,\n`--set true_noise.kind=laplace --set true_noise.scale=0.07`). \"as h\" is the unit of\nthe safety constraint's value.\n\n";

/// A scenario of only the keys without a default, outside the optional tables: its
/// serialisation shows every top-level default serde fills in.
const MINIMAL: &str = r#"
name = "minimal"
robot = "unicycle"
model = "builtin:unicycle"
initial_state = [0.0, 0.0, 0.0]
duration_secs = 1.0
control_dt_secs = 0.1
obstacles = []
controller_noise = { kind = "gaussian", mean = 0.0, std = 0.1 }
true_noise = { kind = "gaussian", mean = 0.0, std = 0.1 }

[filter]
kind = "cbf"
measure = "mean"
n_samples = 1
gains = [[1.0, 1.0]]
"#;

/// The optional tables, each with only its keys without a default (added to
/// [`MINIMAL`]): their serialisation shows the defaults inside them.
const OPTIONAL_TABLES: &str = r#"
gusts = [{ start_secs = 0.0, duration_secs = 1.0, force = [0.0, 0.0] }]

[goal]
state = [0.0, 0.0, 0.0]
tolerance_m = 0.1

[reference]
centre = [0.0, 0.0]
radius = 1.0
omega = 1.0
phase = 0.0

[tracker]
kp = 1.0
kd = 1.0
k_theta = 1.0
k_omega = 1.0

[path_following]

[world.adversary]
kind = "sample-worst"
radius = 0.1

[mjcf]
site = "s"
"#;

/// One row of the key table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SchemaKey {
    /// Dotted key (`filter.alpha`, `obstacles[].radius`).
    pub key: String,
    /// TOML type and the values it takes (`float`, `"a" | "b"`, `[float, float]`).
    pub ty: &'static str,
    /// Unit (`-` for none).
    pub unit: &'static str,
    /// Range or condition.
    pub range: String,
    /// Default (`required` when it has none).
    pub default: String,
    /// What it means.
    pub doc: &'static str,
}

fn table_error(message: String) -> ScenarioError {
    ScenarioError::Toml {
        source_name: "the key table".to_owned(),
        message,
    }
}

/// The TOML tables of [`MINIMAL`] and of it with [`OPTIONAL_TABLES`], as written.
fn inputs() -> Result<[toml::Table; 2], ScenarioError> {
    let parse = |t: &str| toml::from_str::<toml::Table>(t).map_err(|e| table_error(e.to_string()));
    let minimal = parse(MINIMAL)?;
    let mut full = minimal.clone();
    full.extend(parse(OPTIONAL_TABLES)?);
    Ok([minimal, full])
}

/// A table deserialised as a scenario and serialised back, flattened to
/// `(dotted key, value)`: what serde fills in for each key the table omits.
fn round_trip(t: &toml::Table) -> Result<Vec<(String, toml::Value)>, ScenarioError> {
    let s: Scenario = toml::Value::Table(t.clone())
        .try_into()
        .map_err(|e: toml::de::Error| table_error(e.to_string()))?;
    let v = toml::Value::try_from(&s).map_err(|e| table_error(e.to_string()))?;
    let mut out = Vec::new();
    flatten_values("", &v, &mut out);
    Ok(out)
}

fn row(
    key: &Key,
    name: String,
    serialised: &[Vec<(String, toml::Value)>],
) -> Result<SchemaKey, ScenarioError> {
    let default = match key.default {
        KeyDefault::Required => "required".to_owned(),
        KeyDefault::Absent(text) => text.to_owned(),
        KeyDefault::Applied(value) => value(),
        KeyDefault::Serde => serialised
            .iter()
            .flatten()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.to_string())
            .ok_or_else(|| {
                table_error(format!("`{name}` is declared with a serde default, but a scenario without it does not serialise it"))
            })?,
    };
    Ok(SchemaKey {
        key: name,
        ty: key.ty,
        unit: key.unit,
        range: key.range(),
        default,
        doc: key.doc,
    })
}

/// Every key, in file order; the noise-law keys once per noise table.
pub fn schema() -> Result<Vec<SchemaKey>, ScenarioError> {
    let serialised = inputs()?
        .iter()
        .map(round_trip)
        .collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    for key in keys::EPISODE.iter().chain(keys::GOAL_AND_PATH) {
        rows.push(row(key, key.key.to_owned(), &serialised)?);
    }
    for table in keys::LAW_TABLES {
        for key in keys::LAW {
            rows.push(row(key, format!("{table}.{}", key.key), &serialised)?);
        }
    }
    for key in keys::OBSTACLES_AND_GUSTS
        .iter()
        .chain(keys::FILTER_AND_QP)
        .chain(keys::MISMATCH_AND_MJCF)
    {
        rows.push(row(key, key.key.to_owned(), &serialised)?);
    }
    Ok(rows)
}

/// The schema as a markdown table.
pub fn schema_markdown() -> Result<String, ScenarioError> {
    let mut s = String::from(
        "| key | type | unit | range | default | meaning |\n|---|---|---|---|---|---|\n",
    );
    for e in schema()? {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            e.key,
            e.ty.replace('|', "\\|"),
            e.unit,
            e.range,
            e.default,
            e.doc
        ));
    }
    Ok(s)
}

/// The whole page `drcbf scenarios --schema` prints and docs/scenario-keys.md holds.
pub fn schema_page() -> Result<String, ScenarioError> {
    Ok(format!("{SCHEMA_HEAD}{}", schema_markdown()?))
}

/// Dotted keys of a TOML value with their values: tables recurse, arrays of tables
/// add `[]`, a law nested in a law (`base`) is one key.
fn flatten_values(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                if k == "base" {
                    out.push((key, x.clone()));
                    continue;
                }
                flatten_values(&key, x, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for x in a {
                flatten_values(&format!("{prefix}[]"), x, out);
            }
        }
        _ => out.push((prefix.to_owned(), v.clone())),
    }
}

/// Dotted keys of a TOML value: tables recurse, arrays of tables add `[]`.
pub fn flatten_keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    let mut with_values = Vec::new();
    flatten_values(prefix, v, &mut with_values);
    out.extend(with_values.into_iter().map(|(k, _)| k));
}

#[cfg(test)]
#[path = "schema_tests.rs"]
mod tests;
