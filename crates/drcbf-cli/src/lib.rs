//! The `drcbf` command-line tool: argument parsing, the commands, the batch
//! runner ([`runner`]) and reports ([`report`]). The binary is the facade package's
//! `src/main.rs`, which calls [`main`].

pub mod report;
pub mod runner;

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context, Result};
use clap::builder::TypedValueParser;
use clap::{Args, Parser, Subcommand, ValueEnum};

use drcbf_core::risk::{self, Measure};
use drcbf_core::scenario::MeasureName;

/// `println!` that returns an error instead of panicking when standard output is
/// closed (`| head -c1`) or full (`> /dev/full`).
macro_rules! outln {
    ($($t:tt)*) => {
        writeln!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| anyhow!("cannot write to standard output: {e}"))?
    };
}

/// `eprintln!` that ignores a closed standard error instead of panicking (notes
/// and warnings; the exit code still tells the outcome).
macro_rules! ewriteln {
    ($($t:tt)*) => {
        { let _ = writeln!(std::io::stderr(), $($t)*); }
    };
}

/// `print!` with the same error handling as [`outln!`].
macro_rules! out {
    ($($t:tt)*) => {
        write!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| anyhow!("cannot write to standard output: {e}"))?
    };
}

/// Distributionally robust safety filters (Wasserstein DR-CBF with CVaR), judged in MuJoCo.
#[derive(Parser, Debug)]
#[command(name = "drcbf", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Apply a risk estimator to your own samples.
    Risk(RiskArgs),
    /// Run a scenario in MuJoCo with one or more filters, optionally recording to Rerun.
    Run(RunArgs),
    /// Run (or resume) a Monte-Carlo batch, or merge shard outputs.
    Batch(BatchArgs),
    /// Write markdown/JSON tables and PNG/SVG plots of a results file.
    Report {
        /// Results file (episodes.jsonl) of a batch.
        results: PathBuf,
        /// Output folder (default: beside the results).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Choose ε from data: the (1 − β) quantile of W1(P, P̂_N) by simulation for a
    /// scenario's true noise, next to the DKW bound of its declared support.
    Calibrate(CalibrateArgs),
    /// List the built-in scenarios, or print one as TOML.
    Scenarios {
        /// Print this built-in's TOML.
        name: Option<String>,
    },
}

#[derive(Args, Debug)]
struct CalibrateArgs {
    /// Built-in scenario (dubins, quadcopter, quadcopter-path, diffdrive); omit with --config.
    scenario: Option<String>,
    /// Scenario TOML file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a scenario key (repeatable), e.g. --set 'filter.support=[-0.5, 0.5]'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Sample counts N, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "10,100,1000")]
    n: Vec<usize>,
    /// Confidence levels 1 − β, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.9,0.95,0.99")]
    confidence: Vec<f64>,
    /// Simulated sample sets per N.
    #[arg(long, default_value_t = 2000)]
    reps: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Table,
    Json,
}

#[derive(Args, Debug)]
struct RiskArgs {
    /// mean | worst | cvar | paper-case2 | wasserstein-penalty | wasserstein-ball
    #[arg(long, value_parser = choice::<MeasureName, 6>(MeasureName::ALL.map(|m| m.as_str())))]
    measure: MeasureName,
    /// CVaR level α ∈ (0, 1).
    #[arg(long, default_value_t = 0.95, allow_hyphen_values = true)]
    alpha: f64,
    /// Penalty λ ≥ 0 of the penalised Wasserstein form.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    lambda: f64,
    /// Wasserstein radius ε ≥ 0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    epsilon: f64,
    /// Noise support LO,HI.
    #[arg(long, allow_hyphen_values = true)]
    support: Option<String>,
    /// Nominal constraint value H: the measure is of c_m = H + w_m.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    h: f64,
    /// closed-form (default) or program (Clarabel).
    #[arg(long, default_value = "closed-form", value_parser = choice::<risk::EvalPath, 2>(risk::EvalPath::ALL.map(|p| p.as_str())))]
    path: risk::EvalPath,
    /// table or json.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Noise samples w_m, one a line; `-` for standard input.
    #[arg(long)]
    samples: String,
}
#[derive(Args, Debug)]
struct RunArgs {
    /// Built-in scenario (dubins, quadcopter, quadcopter-path, diffdrive); omit with --config.
    scenario: Option<String>,
    /// Scenario TOML file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a scenario key, e.g. --set filter.alpha=0.9 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Run these filters side by side on identical noise, e.g. cbf,dr-cbf.
    #[arg(long, value_delimiter = ',')]
    compare: Vec<String>,
    /// Override the seed (0 ..= 2⁶³ − 1: the largest integer TOML can hold, so the
    /// scenario with its seed can be written back as TOML).
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    seed: Option<u64>,
    /// Write a Rerun recording to this .rrd file.
    #[arg(long)]
    save: Option<PathBuf>,
    /// Stream to a Rerun viewer (default url when no value).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    connect: Option<String>,
    /// Spawn a Rerun viewer (needs `rerun` on PATH: pip install rerun-sdk==0.36.3).
    #[arg(long)]
    spawn: bool,
    /// Lay the recording out with this blueprint (.rbl, e.g. saved from the
    /// viewer) instead of the default one.
    #[arg(long, value_name = "FILE.rbl")]
    blueprint: Option<PathBuf>,
    /// Write the summary table as JSON.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Write one JSON line per controller and step: state, per-obstacle h, R,
    /// P_true, clearance and the premise of the guarantee (W1 to the samples, mass
    /// outside the support, whether it held, theorem violation).
    #[arg(long)]
    steps: Option<PathBuf>,
}

/// Collects `--steps` lines; written once, atomically, after the episodes.
#[derive(Default)]
struct StepLog {
    lines: String,
}
impl drcbf_sim::episode::Observer for StepLog {
    fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
        let obstacles: Vec<serde_json::Value> = v
            .diag
            .obstacles
            .iter()
            .enumerate()
            .map(|(j, o)| {
                let p = v.premise.get(j).copied().unwrap_or_default();
                serde_json::json!({
                    "name": o.name,
                    "h": o.h,
                    "risk": o.risk,
                    "row_value": o.row_value,
                    "p_true": v.p_true.get(j),
                    "clearance_m": v.clearance.get(j),
                    "premise": p,
                })
            })
            .collect();
        let line = serde_json::json!({
            "controller": v.controller,
            "step": v.step,
            "time_secs": v.time_secs,
            "state": v.state,
            "u": v.diag.u,
            "obstacles": obstacles,
        });
        self.lines.push_str(&line.to_string());
        self.lines.push('\n');
    }
}

/// Two observers in turn.
struct Tee<'a>(
    &'a mut dyn drcbf_sim::episode::Observer,
    &'a mut dyn drcbf_sim::episode::Observer,
);
impl drcbf_sim::episode::Observer for Tee<'_> {
    fn on_start(&mut self, c: &str, p: &drcbf_sim::Plant) {
        self.0.on_start(c, p);
        self.1.on_start(c, p);
    }
    fn on_step(&mut self, v: &drcbf_sim::episode::StepView<'_>) {
        self.0.on_step(v);
        self.1.on_step(v);
    }
    fn on_end(&mut self, c: &str, s: &drcbf_sim::episode::EpisodeSummary) {
        self.0.on_end(c, s);
        self.1.on_end(c, s);
    }
}
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
struct BatchArgs {
    #[command(subcommand)]
    merge: Option<BatchSub>,
    /// Batch file (TOML).
    batch: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard k of n (`k/n`), e.g. from a Slurm job array.
    #[arg(long)]
    shard: Option<String>,
    /// Results file (default: results/<name>/episodes.jsonl, or episodes.k-of-n.jsonl for a shard).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the report at the end.
    #[arg(long)]
    no_report: bool,
}
#[derive(Subcommand, Debug)]
enum BatchSub {
    /// Combine shard outputs into one results file (deduplicated, sorted by key).
    Merge {
        /// Output results file.
        #[arg(long)]
        out: PathBuf,
        /// Shard results files.
        inputs: Vec<PathBuf>,
    },
}

/// A parser of one of `names` into the core's type: the core has no clap, so its
/// choices parse through `FromStr`; clap lists the names in help and errors.
fn choice<T, const N: usize>(names: [&'static str; N]) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: std::str::FromStr<Err = String> + Clone + Send + Sync + 'static,
{
    clap::builder::PossibleValuesParser::new(names).try_map(|s| s.parse::<T>())
}

/// Runs the `drcbf` command line on the process arguments; the exit code is 0 on
/// success and 2 on any error (one line on stderr).
pub fn main() -> ExitCode {
    drcbf_sim::keep_mujoco_log_off_disk();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                return match e.print() {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(_) => ExitCode::from(2),
                };
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                // `drcbf` alone: the help, on stderr, and a usage error.
                let _ = writeln!(std::io::stderr(), "{}", e.render());
                return ExitCode::from(2);
            }
            let _ = writeln!(
                std::io::stderr(),
                "error: {} (see drcbf --help)",
                clap_one_line(&e)
            );
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Risk(a) => cmd_risk(a),
        Command::Run(a) => cmd_run(a),
        Command::Batch(a) => cmd_batch(a),
        Command::Report { results, out } => cmd_report(&results, out.as_deref()),
        Command::Calibrate(a) => cmd_calibrate(a),
        Command::Scenarios { name } => cmd_scenarios(name),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the chain of causes joined, skipping a cause that its
            // parent's message already quotes.
            let mut msg = String::new();
            for cause in e.chain() {
                let c = cause.to_string();
                if msg.contains(&c) {
                    continue;
                }
                if !msg.is_empty() {
                    msg.push_str(": ");
                }
                msg.push_str(&c);
            }
            // stderr may be closed too: nothing left to report to, the code says it.
            let _ = writeln!(std::io::stderr(), "error: {}", msg.replace('\n', " "));
            ExitCode::from(2)
        }
    }
}

/// clap's message on one line: its text up to the usage block, the lines joined
/// (a missing argument's name is on the line after "were not provided:").
fn clap_one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty())
        .collect();
    let joined = parts.join(" ");
    let joined = joined.trim_start_matches("error: ");
    if joined.is_empty() {
        "bad arguments".to_owned()
    } else {
        joined.to_owned()
    }
}

fn cmd_calibrate(a: CalibrateArgs) -> Result<()> {
    use drcbf_core::scenario::Scenario;
    let scn = match (&a.scenario, &a.config) {
        (Some(_), Some(_)) => bail!("give a built-in scenario name or --config FILE, not both"),
        (Some(name), None) => Scenario::builtin(name, &a.set)?,
        (None, Some(path)) => Scenario::from_file(path, &a.set)?,
        (None, None) => {
            bail!("name a scenario (dubins, quadcopter, quadcopter-path, diffdrive) or give --config FILE")
        }
    };
    if a.reps == 0 || a.reps > 1_000_000 {
        bail!("--reps {} must be in 1..=1000000", a.reps);
    }
    if let Some(n) = a.n.iter().find(|n| **n == 0 || **n > 100_000) {
        bail!("--n {n} must be in 1..=100000");
    }
    if let Some(c) = a.confidence.iter().find(|c| !(**c > 0.0 && **c < 1.0)) {
        bail!("--confidence {c} must be in (0, 1)");
    }
    let support = scn.filter.support.map(|[lo, hi]| (lo, hi));
    let mut rows = vec![];
    for &n in &a.n {
        for &c in &a.confidence {
            rows.push(drcbf_core::calibration::calibrate(
                &scn.true_noise,
                n,
                c,
                support,
                a.reps,
                a.seed,
            ));
        }
    }
    match a.format {
        Format::Json => outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "scenario": scn.name,
                "true_noise": scn.true_noise,
                "support": scn.filter.support,
                "rows": rows,
            }))?
        ),
        Format::Table => {
            outln!(
                "scenario {} · true noise {:?} · support {:?} · {} sets per N · seed {}",
                scn.name,
                scn.true_noise,
                scn.filter.support,
                a.reps,
                a.seed
            );
            outln!("| N | 1 − β | median W1(P, P̂_N) | measured ε (1−β quantile) | DKW ε |");
            outln!("|---:|---:|---:|---:|---:|");
            for r in &rows {
                outln!(
                    "| {} | {} | {:.4} | {:.4} | {:.4} |",
                    r.n,
                    r.confidence,
                    r.median,
                    r.measured,
                    r.dkw
                );
            }
        }
    }
    Ok(())
}

fn cmd_scenarios(name: Option<String>) -> Result<()> {
    match name {
        None => {
            for (n, text) in drcbf_core::scenario::BUILTINS {
                let first = text
                    .lines()
                    .find(|l| l.starts_with('#'))
                    .unwrap_or("")
                    .trim_start_matches('#')
                    .trim();
                outln!("{n:<12} {first}");
            }
            Ok(())
        }
        Some(n) => {
            let (_, text) = drcbf_core::scenario::BUILTINS
                .iter()
                .find(|(b, _)| *b == n)
                .ok_or_else(|| {
                    anyhow!("unknown scenario `{n}` (built-ins: dubins, quadcopter, quadcopter-path, diffdrive)")
                })?;
            out!("{text}");
            Ok(())
        }
    }
}

fn parse_support(s: &str) -> Result<[f64; 2]> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| anyhow!("--support `{s}`: expected LO,HI"))?;
    let lo: f64 = a
        .trim()
        .parse()
        .map_err(|_| anyhow!("--support: LO `{a}` is not a number"))?;
    let hi: f64 = b
        .trim()
        .parse()
        .map_err(|_| anyhow!("--support: HI `{b}` is not a number"))?;
    Ok([lo, hi])
}

/// The longest line a samples file may have: a number needs a few dozen bytes.
const MAX_SAMPLE_LINE_BYTES: u64 = 4096;

/// At most `max` characters of `s`, with an ellipsis when cut (error messages
/// quote user input; a 2 GB token must not be echoed).
fn clip(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_owned(),
    }
}

fn read_samples(src: &str) -> Result<Vec<f64>> {
    use std::io::Read;
    let mut reader: Box<dyn BufRead> = if src == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let f =
            std::fs::File::open(src).with_context(|| format!("cannot read samples file {src}"))?;
        Box::new(std::io::BufReader::new(f))
    };
    let mut out = Vec::new();
    let mut buf = Vec::new();
    for i in 1.. {
        buf.clear();
        // Bounded: a line longer than any number is an error, not an allocation.
        let n = (&mut reader)
            .take(MAX_SAMPLE_LINE_BYTES + 1)
            .read_until(b'\n', &mut buf)
            .with_context(|| format!("reading {src}"))?;
        if n == 0 {
            break;
        }
        if buf.len() as u64 > MAX_SAMPLE_LINE_BYTES && buf.last() != Some(&b'\n') {
            bail!("{src}:{i}: line longer than {MAX_SAMPLE_LINE_BYTES} bytes, not a number");
        }
        let line = String::from_utf8_lossy(&buf);
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let v: f64 = t
            .parse()
            .map_err(|_| anyhow!("{src}:{i}: `{}` is not a number", clip(t, 40)))?;
        out.push(v);
    }
    if out.is_empty() {
        bail!("{src}: no samples (N = 0)");
    }
    Ok(out)
}

fn cmd_risk(a: RiskArgs) -> Result<()> {
    let name = a.measure;
    let support = a.support.as_deref().map(parse_support).transpose()?;
    let measure: Measure = name
        .build(a.alpha, a.lambda, a.epsilon, support)
        .map_err(|e| anyhow!("{e}"))?;
    let w = read_samples(&a.samples)?;
    if !a.h.is_finite() {
        bail!("--h = {} must be finite", a.h);
    }
    let c: Vec<f64> = w.iter().map(|wi| a.h + wi).collect();
    let path = a.path;
    let input = risk::RiskInput::new(&c).with_noise(&w);
    let est = risk::estimate(&measure, &input, path)?;
    let path_s = est.path.as_str();
    let status = match &est.status {
        risk::SolveStatus::ClosedForm => "closed-form".to_owned(),
        risk::SolveStatus::Clarabel { status, iterations } => {
            format!("{status} ({iterations} iterations)")
        }
    };
    let us = est.solve_time.as_secs_f64() * 1e6;
    let mut out = std::io::stdout().lock();
    match a.format {
        Format::Json => {
            let j = serde_json::json!({
                "measure": name.as_str(),
                "value": est.value,
                "var": est.var,
                "weights": est.pi,
                "path": path_s,
                "status": status,
                "solve_time_us": us,
                "n": c.len(),
                "nonunique": est.nonunique,
            });
            writeln!(out, "{j}")?;
        }
        Format::Table => {
            writeln!(out, "measure        {}", name.as_str())?;
            writeln!(out, "N              {}", c.len())?;
            writeln!(out, "value          {:.10}", est.value)?;
            match est.var {
                Some(v) => writeln!(out, "VaR (eta)      {v:.10}")?,
                None => writeln!(out, "VaR (eta)      -")?,
            }
            writeln!(out, "path           {path_s}")?;
            writeln!(out, "status         {status}")?;
            writeln!(out, "solve time     {us:.2} us")?;
            writeln!(out, "non-unique     {}", est.nonunique)?;
            let nz = est.pi.iter().filter(|p| **p > 1e-9).count();
            writeln!(out, "weights > 0    {nz} of {}", est.pi.len())?;
        }
    }
    Ok(())
}

/// Checks before any work that an output can be written (see [`drcbf_core::fsio`]).
fn prepare_output(path: &Path) -> Result<()> {
    Ok(drcbf_core::fsio::probe_output(path)?)
}
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    drcbf_core::fsio::write_atomic(path, bytes)?;
    Ok(())
}
fn cmd_run(a: RunArgs) -> Result<()> {
    use drcbf_sim::episode::{self, EpisodeSummary, NoObserver, Observer};
    use drcbf_core::filter::FilterKind;
    use drcbf_core::scenario::Scenario;

    let mut overrides = a.set.clone();
    if let Some(seed) = a.seed {
        overrides.push(format!("seed={seed}"));
    }
    let scn = match (&a.scenario, &a.config) {
        (Some(_), Some(_)) => bail!("give a built-in scenario name or --config FILE, not both"),
        (Some(name), None) => Scenario::builtin(name, &overrides)?,
        (None, Some(path)) => Scenario::from_file(path, &overrides)?,
        (None, None) => {
            bail!("name a scenario (dubins, quadcopter, quadcopter-path, diffdrive) or give --config FILE")
        }
    };
    let kinds: Vec<(FilterKind, String)> = if a.compare.is_empty() {
        vec![(scn.filter.kind, scn.filter.kind.as_str().to_owned())]
    } else {
        a.compare
            .iter()
            .map(|s| {
                let s = s.trim();
                FilterKind::parse(s)
                    .map(|k| (k, s.to_owned()))
                    .ok_or_else(|| {
                        anyhow!(
                            "unknown controller `{s}` in --compare (one of {})",
                            FilterKind::NAMES
                        )
                    })
            })
            .collect::<Result<_>>()?
    };
    let sinks = [a.save.is_some(), a.connect.is_some(), a.spawn];
    if sinks.iter().filter(|s| **s).count() > 1 {
        bail!("give one of --save, --connect, --spawn: a recording goes to one sink");
    }
    let outputs: Vec<(&str, &Path)> = [
        ("--summary", a.summary.as_deref()),
        ("--save", a.save.as_deref()),
        ("--steps", a.steps.as_deref()),
    ]
    .into_iter()
    .filter_map(|(n, p)| p.map(|p| (n, p)))
    .collect();
    drcbf_core::fsio::check_distinct(&outputs)?;
    for (_, p) in &outputs {
        prepare_output(p)?;
    }
    let recording = a.save.is_some() || a.connect.is_some() || a.spawn;
    if a.blueprint.is_some() && !recording {
        bail!("--blueprint lays out a recording: add --save FILE.rrd, --connect or --spawn");
    }
    // Read before the episodes, so a bad file fails at the door.
    let user_blueprint = a
        .blueprint
        .as_deref()
        .map(drcbf_record::read_blueprint_file)
        .transpose()?;
    let shared = episode::load_model(&scn)?;
    let mut recorder = drcbf_record::episode::open(
        &scn,
        &shared,
        a.save.as_deref(),
        a.connect.as_deref(),
        a.spawn,
    )?;
    if let Some(r) = recorder.as_mut() {
        let labels: Vec<String> = kinds.iter().map(|(_, l)| l.clone()).collect();
        r.start(&labels, user_blueprint)?;
    }

    // Every finished episode is reported even when a later one, or the recording,
    // fails: the table and the summary file come before the recording is closed.
    let mut summaries: Vec<EpisodeSummary> = Vec::new();
    let mut failure = None;
    let mut step_log = StepLog::default();
    for (kind, label) in &kinds {
        let obs: &mut dyn Observer = match recorder.as_mut() {
            Some(r) => r,
            None => &mut NoObserver,
        };
        let mut tee = Tee(obs, &mut step_log);
        let obs: &mut dyn Observer = if a.steps.is_some() { &mut tee } else { tee.0 };
        match episode::run_episode(&scn, *kind, label, &shared, obs) {
            Ok(s) => summaries.push(s),
            Err(e) => {
                failure = Some(anyhow::Error::new(e).context(format!("controller {label}")));
                break;
            }
        }
    }
    // An episode that ended in the outcome `failed` (its filter or plant gave up)
    // is a result, kept in the table and the summary, but the run is not complete.
    if failure.is_none() {
        if let Some(f) = summaries
            .iter()
            .find(|s| s.outcome == drcbf_sim::episode::Outcome::Failed)
        {
            failure = Some(anyhow!(
                "controller {}: the episode failed at step {}: {}",
                f.controller,
                f.steps,
                f.reason
            ));
        }
    }
    // Files first, then the terminal: a closed standard output must not lose them.
    if let Some(p) = &a.steps {
        write_atomic(p, step_log.lines.as_bytes())?;
    }
    if let Some(p) = &a.summary {
        let mut j = serde_json::json!({
            "scenario": scn.name,
            "seed": scn.seed,
            "shift_w1": scn.shift_w1(),
            "complete": failure.is_none(),
            "controllers": summaries,
        });
        if let Some(e) = &failure {
            j["error"] = serde_json::Value::String(format!("{e:#}"));
        }
        write_atomic(
            p,
            format!("{}\n", serde_json::to_string_pretty(&j)?).as_bytes(),
        )?;
    }
    if !summaries.is_empty() {
        print_summary(&scn, &summaries)?;
    }
    if let Some(r) = recorder {
        if failure.is_some() {
            // Not complete: kept under a name that says so, never at --save.
            if let Some(kept) = r.abandon() {
                ewriteln!(
                    "note: the recording of the incomplete run is kept as {}",
                    kept.display()
                );
            }
        } else {
            r.finish()?;
        }
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
fn print_summary(
    scn: &drcbf_core::scenario::Scenario,
    s: &[drcbf_sim::episode::EpisodeSummary],
) -> Result<()> {
    outln!(
        "scenario {} · seed {} · true-noise shift W1 = {:.4} · α = {}",
        scn.name,
        scn.seed,
        scn.shift_w1(),
        scn.filter.alpha
    );
    outln!(
        "{:<18} {:<10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>9} {:>8} {:>9} {:>9}",
        "controller",
        "outcome",
        "min clr m",
        "viol stp",
        "R>0 stp",
        "max P",
        "collis",
        "goal s/rmse",
        "effort",
        "relaxed",
        "p50 us",
        "p99 us"
    );
    for e in s {
        let perf = match (e.time_to_goal_secs, e.tracking_rmse_m) {
            (Some(t), _) => format!("{t:.2} s"),
            (None, Some(r)) => format!("{r:.3} m"),
            _ => "-".to_owned(),
        };
        outln!(
            "{:<18} {:<10} {:>9.4} {:>9} {:>9} {:>9.4} {:>9} {:>10} {:>9.3} {:>8} {:>9.1} {:>9.1}",
            e.controller,
            e.outcome.as_str(),
            e.min_clearance_m,
            e.steps_violating,
            e.risk_positive_steps,
            e.max_p_violation,
            e.collision_steps,
            perf,
            e.control_effort,
            e.relaxed_steps,
            e.latency_p50_us,
            e.latency_p99_us
        );
    }
    // The theorem check: among obstacle-steps where the guarantee's premise held
    // (W1 to the samples ≤ ε, no mass outside the support, R ≤ 0), none may have
    // P_true > 1 − α.
    for e in s {
        outln!(
            "{:<18} premise held on {} of {} obstacle-steps · theorem violations {} · P_true > 1 − α outside the premise {} · W1 to samples mean {:.4} max {:.4}",
            e.controller,
            e.premise_held,
            e.premise_held + e.premise_failed,
            e.theorem_violations,
            e.violations_outside_premise,
            e.mean_w1_to_samples,
            e.max_w1_to_samples
        );
        if let Some(first) = &e.first_theorem_violation {
            let _ = writeln!(
                std::io::stderr(),
                "THEOREM CHECK FAILED for {}: {} violations, first at {first}",
                e.controller,
                e.theorem_violations
            );
        }
    }
    // Path following against the reference circle (tracking scenarios).
    for e in s {
        if let Some(p) = &e.path {
            let dev: Vec<String> = p
                .obstacle_deviation_m
                .iter()
                .map(|d| format!("{d:.3}"))
                .collect();
            outln!(
                "{:<18} path: cross-track RMSE {:.4} m (away from obstacles {:.4} m) · the path just clearing each barrier: {:.4} m per lap, {:.4} m with this filter's margin (radii {}) · laps {:.2} · deviation at obstacles [{}] m · stuck {} time(s), {:.2} s",
                e.controller,
                p.cross_track_rmse_m,
                p.cross_track_rmse_away_m,
                p.clearing_path_rmse_m,
                p.clearing_path_dr_rmse_m,
                p.effective_radius_m
                    .iter()
                    .map(|r| format!("{r:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                p.laps,
                dev.join(", "),
                p.stuck_events.len(),
                p.stuck_secs
            );
        }
    }
    Ok(())
}

fn cmd_report(results: &Path, out: Option<&Path>) -> Result<()> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => results
            .parent()
            .map(|p| p.join("report"))
            .unwrap_or_else(|| PathBuf::from("report")),
    };
    let rep = crate::report::write_report(results, &dir)?;
    for n in &rep.notes {
        ewriteln!("note: {n}");
    }
    for f in rep.files {
        outln!("wrote {}", f.display());
    }
    Ok(())
}
fn cmd_batch(a: BatchArgs) -> Result<()> {
    use crate::runner::{self, RunOptions};
    use drcbf_core::batch::{self, BatchSpec};
    if let Some(BatchSub::Merge { out, inputs }) = a.merge {
        let m = batch::merge(&inputs, &out)?;
        for p in &m.torn {
            ewriteln!(
                "note: {}: ignored a torn last line of an interrupted run",
                p.display()
            );
        }
        let mut dropped = Vec::new();
        if m.duplicates > 0 {
            dropped.push(format!(
                "{} duplicate record{} (same job in several inputs)",
                m.duplicates,
                if m.duplicates == 1 { "" } else { "s" }
            ));
        }
        if m.superseded > 0 {
            dropped.push(format!(
                "{} superseded by a later record of the same episode",
                m.superseded
            ));
        }
        let dropped = if dropped.is_empty() {
            String::new()
        } else {
            format!("; dropped {}", dropped.join(", "))
        };
        outln!(
            "merged {} episodes into {}{dropped}",
            m.episodes,
            out.display()
        );
        return Ok(());
    }
    let path = a
        .batch
        .ok_or_else(|| anyhow!("give a batch file: drcbf batch <batch.toml>"))?;
    let spec = BatchSpec::from_file(&path)?;
    let shard = a.shard.as_deref().map(batch::parse_shard).transpose()?;
    let out = match (a.out, shard) {
        (Some(o), _) => o,
        (None, Some((k, n))) => {
            PathBuf::from(format!("results/{}/episodes.{k}-of-{n}.jsonl", spec.name))
        }
        (None, None) => PathBuf::from(format!("results/{}/episodes.jsonl", spec.name)),
    };
    // Appending the results to the batch file itself would corrupt it; a device
    // or folder is refused here, before planning.
    drcbf_core::fsio::check_distinct(&[("the batch file", &path), ("--out", &out)])?;
    let report_dir = out
        .parent()
        .map(|p| p.join("report"))
        .unwrap_or_else(|| PathBuf::from("report"));
    if !a.no_report && shard.is_none() && report_dir.exists() {
        // A report that cannot be written is found now, not after the last episode.
        drcbf_core::fsio::probe_output(&report_dir.join("report.md"))?;
    }
    let jobs = match a.jobs {
        Some(0) => bail!("--jobs must be ≥ 1"),
        Some(j) => j,
        None => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    };
    let opts = RunOptions {
        jobs,
        shard,
        out: out.clone(),
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let t0 = std::time::Instant::now();
    let o = runner::run_batch(&spec, &opts)?;
    let secs = t0.elapsed().as_secs_f64();
    if o.torn_tail > 0 {
        ewriteln!(
            "note: {}: cut off a torn last line ({} bytes) of an interrupted run; its episode ran again",
            out.display(),
            o.torn_tail
        );
    }
    if !o.unreadable.is_empty() {
        ewriteln!(
            "WARNING: {}: {} unreadable line{} ({}) left in place and ignored (an episode they held is run again); `report` and `merge` refuse the file until the lines are removed",
            out.display(),
            o.unreadable.len(),
            if o.unreadable.len() == 1 { "" } else { "s" },
            o.unreadable
                .iter()
                .take(10)
                .map(|l| format!("line {l}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let failed = if o.failed > 0 {
        format!(" ({} failed)", o.failed)
    } else {
        String::new()
    };
    let mut ignored = String::new();
    if o.stale > 0 {
        ignored.push_str(&format!(
            ", ignored {} from a different job definition or an older record format (re-run)",
            o.stale
        ));
    }
    if o.foreign > 0 {
        ignored.push_str(&format!(
            ", {} records not in this grid left alone",
            o.foreign
        ));
    }
    outln!(
        "batch {}: ran {} episodes{failed}, skipped {} already done{ignored}, in {secs:.1} s with {jobs} jobs ({:.1} episodes/s) -> {}",
        spec.name,
        o.ran,
        o.skipped,
        if secs > 0.0 { o.ran as f64 / secs } else { 0.0 },
        out.display()
    );
    if !a.no_report && shard.is_none() {
        cmd_report(&out, None)?;
    }
    Ok(())
}
