//! What a record was computed from, as hashes, and the helpers that name a job.

use super::*;

/// What a record was computed from, as hashes (64-bit FNV-1a, hex): records of
/// one batch definition share `batch_name` and `batch`; a resume reuses a record
/// only when its `job` hash equals the planned job's.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    /// Record format ([`RECORD_FORMAT`]); 0 for records written before identities.
    pub format: u32,
    /// The batch's `name`.
    pub batch_name: String,
    /// Hash of the batch definition all its jobs share: `name`, `set`,
    /// `base_seed` and the record format (the grid lists are not in it, so a
    /// grown grid keeps it).
    pub batch: String,
    /// Hash of the scenario's full content as resolved with `set` (not its
    /// name), and of its MJCF file when it names one.
    pub scenario: String,
    /// Hash of the full resolved job: `batch`, the cell, the seed and the
    /// scenario exactly as the episode runs it (after every override and shift).
    pub job: String,
}

/// A job of the plan.
#[derive(Debug, Clone)]
pub struct PlannedJob {
    /// The job.
    pub job: Job,
    /// Its [`Identity::job`] hash (kept as a number: a plan may hold 10⁶ jobs).
    pub job_hash: u64,
}

/// The planned jobs of a batch, with what their identities share.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The jobs, in grid order.
    pub jobs: Vec<PlannedJob>,
    /// Cells left out, with why: an order-statistic measure (`conformal`,
    /// `sample-var`) at an N below the least one its promise needs.
    pub skipped: Vec<String>,
    pub(super) batch_name: String,
    pub(super) batch: String,
    pub(super) scenarios: BTreeMap<String, String>,
}

impl Plan {
    /// The identity a record of `j` carries.
    pub fn identity(&self, j: &PlannedJob) -> Identity {
        Identity {
            format: RECORD_FORMAT,
            batch_name: self.batch_name.clone(),
            batch: self.batch.clone(),
            scenario: self
                .scenarios
                .get(&j.job.scenario)
                .cloned()
                .unwrap_or_default(),
            job: format!("{:016x}", j.job_hash),
        }
    }
}

/// An [`Identity::job`] hash as written, or `None` (older records have none).
pub fn parse_job_hash(s: &str) -> Option<u64> {
    (s.len() == 16)
        .then(|| u64::from_str_radix(s, 16).ok())
        .flatten()
}

/// 64-bit FNV-1a over parts, each followed by a separator byte.
#[derive(Clone, Copy)]
pub(super) struct Fnv(pub(super) u64);

impl Fnv {
    pub(super) fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    pub(super) fn part(mut self, bytes: &[u8]) -> Self {
        for &b in bytes.iter().chain(std::iter::once(&0xff)) {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        self
    }
    pub(super) fn hex(self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The scenario as its hashes read it: its JSON in the spellings that records of
/// format 2 were hashed with (`"realize"`, `"samples":"true"`), so the identities of
/// results written before `world.realise` and the sample source `world` got their
/// names stay the same; otherwise every resume would re-run them. Both patterns can
/// only be keys (a quote inside a JSON string is escaped).
pub(super) fn scenario_bytes(s: &Scenario) -> Result<Vec<u8>, String> {
    let json =
        serde_json::to_string(s).map_err(|e| format!("cannot serialise the scenario: {e}"))?;
    Ok(json
        .replace("\"realise\":", "\"realize\":")
        .replace("\"samples\":\"world\"", "\"samples\":\"true\"")
        .into_bytes())
}

/// The scenario's content and, for MJCF files (not `builtin:`: `model` and
/// `mjcf.controller_model`), the bytes of each and of every file it `<include>`s:
/// an edited model, or an edited file it includes, is a different scenario (a
/// resume kept stale records after an included file changed).
pub(super) fn scenario_hash(s: &Scenario) -> Result<String, String> {
    let mut h = Fnv::new().part(&scenario_bytes(s)?);
    let controller = s.mjcf.as_ref().and_then(|m| m.controller_model.as_deref());
    for model in std::iter::once(s.model.as_str()).chain(controller) {
        if model.starts_with("builtin:") {
            continue;
        }
        for bytes in model_files(Path::new(model))? {
            h = h.part(&bytes);
        }
    }
    Ok(h.hex())
}

/// The most files one MJCF may pull in through `<include>` (a loop of includes is
/// cut by the visited set; this bounds a fan-out).
const MAX_INCLUDED_FILES: usize = 256;

/// The bytes of the MJCF at `main` and of the files it includes, transitively, in
/// the order met. An include is looked up beside the main file (MuJoCo's rule), else
/// beside the including file; one found in neither place is left to MuJoCo, which
/// refuses the model when it loads it.
fn model_files(main: &Path) -> Result<Vec<Vec<u8>>, String> {
    let read = |p: &Path| {
        crate::inputs::read_capped(p, crate::inputs::MAX_MODEL_BYTES)
            .map_err(|e| format!("model `{}`: {e}", p.display()))
    };
    let root = main.parent().unwrap_or(Path::new(""));
    let mut out = vec![read(main)?];
    let mut seen = vec![crate::fsio::canonical_or_self(main)];
    let mut queue = vec![(main.to_path_buf(), 0)];
    while let Some((file, k)) = queue.pop() {
        let text = String::from_utf8_lossy(&out[k]).into_owned();
        for name in included_files(&text) {
            let beside = file.parent().unwrap_or(Path::new("")).join(&name);
            let path = [root.join(&name), beside].into_iter().find(|p| p.is_file());
            let Some(path) = path else { continue };
            let canonical = crate::fsio::canonical_or_self(&path);
            if seen.contains(&canonical) {
                continue;
            }
            if out.len() >= MAX_INCLUDED_FILES {
                return Err(format!(
                    "model `{}` includes more than {MAX_INCLUDED_FILES} files",
                    main.display()
                ));
            }
            seen.push(canonical);
            out.push(read(&path)?);
            queue.push((path, out.len() - 1));
        }
    }
    Ok(out)
}

/// The `file` attributes of the `<include>` elements of an MJCF text.
fn included_files(text: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("<include") {
        rest = &rest[i + "<include".len()..];
        let tag = &rest[..rest.find('>').unwrap_or(rest.len())];
        if let Some(j) = tag.find("file") {
            let after = tag[j + 4..].trim_start();
            if let Some(v) = after.strip_prefix('=').map(str::trim_start) {
                let mut chars = v.chars();
                if let Some(q @ ('"' | '\'')) = chars.next() {
                    if let Some(end) = v[1..].find(q) {
                        names.push(v[1..1 + end].to_owned());
                    }
                }
            }
        }
    }
    names
}

/// A built-in name or a file.
pub fn load_scenario(name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    if crate::scenario::BUILTINS.iter().any(|(n, _)| *n == name) {
        Scenario::builtin(name, overrides)
    } else {
        Scenario::from_file(Path::new(name), overrides)
    }
}

/// Whether the filter has a risk layer (reads the measure, ε and N).
pub fn uses_risk(filter: FilterKind) -> bool {
    !matches!(filter, FilterKind::Cbf | FilterKind::None)
}

/// Whether the measure reads ε (the Wasserstein ball only).
pub fn uses_epsilon(measure: MeasureName) -> bool {
    measure == MeasureName::WassersteinBall
}

/// One normal path component: not empty, no separator, not `.` or `..`.
pub(super) fn is_plain_name(name: &str) -> bool {
    let mut c = Path::new(name).components();
    matches!(
        (c.next(), c.next()),
        (Some(std::path::Component::Normal(n)), None) if n == std::ffi::OsStr::new(name)
    ) && !name.contains(['/', '\\', '\0'])
}

/// A `[mismatch]` level as its non-default knobs, `key=value` joined by `,` in key
/// order (`none` when there are none): the batch's cell label of that level.
pub fn mismatch_label(m: &Mismatch) -> String {
    let (Ok(serde_json::Value::Object(set)), Ok(serde_json::Value::Object(base))) = (
        serde_json::to_value(m),
        serde_json::to_value(Mismatch::default()),
    ) else {
        return format!("{m:?}");
    };
    let parts: Vec<String> = set
        .iter()
        .filter(|(k, v)| base.get(*k) != Some(*v))
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if parts.is_empty() {
        "none".to_owned()
    } else {
        parts.join(",")
    }
}

/// The key of a job's MuJoCo model in the runner: its scenario and mismatch level.
pub fn model_key(job: &Job) -> String {
    format!("{}|{}", job.scenario, mismatch_label(&job.mismatch))
}

/// Refuses a list with a repeated entry, naming it.
pub(super) fn check_unique(key: &str, items: impl Iterator<Item = String>) -> Result<(), String> {
    let mut seen = HashSet::new();
    for it in items {
        if !seen.insert(it.clone()) {
            return Err(format!(
                "`{key}` lists `{it}` twice: a repeated entry would run the same episodes twice"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod include_tests {
    use super::*;

    #[test]
    fn an_edited_included_file_changes_the_scenario_hash_and_loops_end() {
        let dir = std::env::temp_dir().join(format!("drcbf-include-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("common")).unwrap();
        let main = dir.join("robot.xml");
        std::fs::write(
            &main,
            r#"<mujoco><include file="common/materials.xml"/><worldbody/></mujoco>"#,
        )
        .unwrap();
        // The included file includes the main one back: the walk must end.
        std::fs::write(
            dir.join("common/materials.xml"),
            "<mujoco><include file='robot.xml' /></mujoco>",
        )
        .unwrap();
        std::fs::write(dir.join("unrelated.xml"), "<mujoco/>").unwrap();
        let mut s = Scenario::builtin("dubins", &[]).unwrap();
        s.model = main.display().to_string();
        let before = scenario_hash(&s).unwrap();
        std::fs::write(
            dir.join("unrelated.xml"),
            "<mujoco><!-- edited --></mujoco>",
        )
        .unwrap();
        assert_eq!(
            scenario_hash(&s).unwrap(),
            before,
            "a file the model does not include"
        );
        std::fs::write(
            dir.join("common/materials.xml"),
            "<mujoco><include file='robot.xml' /><!-- edited --></mujoco>",
        )
        .unwrap();
        assert_ne!(
            scenario_hash(&s).unwrap(),
            before,
            "an edited included file"
        );
        assert_eq!(
            included_files(r#"<include file="a.xml"/> <include  file = 'b c.xml' > <includex/>"#),
            ["a.xml", "b c.xml"]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
