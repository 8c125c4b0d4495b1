//! The `drcbf` command-line tool.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use drcbf::risk::{self, Measure};
use drcbf::scenario::MeasureName;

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
    #[cfg(feature = "mujoco")]
    Run(RunArgs),
    /// Run (or resume) a Monte-Carlo batch, or merge shard outputs.
    #[cfg(feature = "mujoco")]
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
    /// Built-in scenario (dubins, quadcopter); omit with --config.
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
enum PathArg {
    ClosedForm,
    Program,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum Format {
    Table,
    Json,
}

#[derive(Args, Debug)]
struct RiskArgs {
    /// mean | worst | cvar | paper-case2 | wasserstein-penalty | wasserstein-ball
    #[arg(long)]
    measure: String,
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
    #[arg(long, value_enum, default_value_t = PathArg::ClosedForm)]
    path: PathArg,
    /// table or json.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Noise samples w_m, one a line; `-` for standard input.
    #[arg(long)]
    samples: String,
}

#[cfg(feature = "mujoco")]
#[derive(Args, Debug)]
struct RunArgs {
    /// Built-in scenario (dubins, quadcopter); omit with --config.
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
    /// Override the seed.
    #[arg(long)]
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
#[cfg(feature = "mujoco")]
#[derive(Default)]
struct StepLog {
    lines: String,
}

#[cfg(feature = "mujoco")]
impl drcbf::episode::Observer for StepLog {
    fn on_step(&mut self, v: &drcbf::episode::StepView<'_>) {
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
#[cfg(feature = "mujoco")]
struct Tee<'a>(
    &'a mut dyn drcbf::episode::Observer,
    &'a mut dyn drcbf::episode::Observer,
);

#[cfg(feature = "mujoco")]
impl drcbf::episode::Observer for Tee<'_> {
    fn on_start(&mut self, c: &str, p: &drcbf::sim::Plant) {
        self.0.on_start(c, p);
        self.1.on_start(c, p);
    }
    fn on_step(&mut self, v: &drcbf::episode::StepView<'_>) {
        self.0.on_step(v);
        self.1.on_step(v);
    }
    fn on_end(&mut self, c: &str, s: &drcbf::episode::EpisodeSummary) {
        self.0.on_end(c, s);
        self.1.on_end(c, s);
    }
}

#[cfg(feature = "mujoco")]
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

#[cfg(feature = "mujoco")]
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

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // One line: clap's first line, without the usage block.
            let text = e.to_string();
            let first = text
                .lines()
                .next()
                .unwrap_or("bad arguments")
                .trim_start_matches("error: ");
            eprintln!("error: {first} (see drcbf --help)");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Risk(a) => cmd_risk(a),
        #[cfg(feature = "mujoco")]
        Command::Run(a) => cmd_run(a),
        #[cfg(feature = "mujoco")]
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
            eprintln!("error: {}", msg.replace('\n', " "));
            ExitCode::from(2)
        }
    }
}

fn cmd_calibrate(a: CalibrateArgs) -> Result<()> {
    use drcbf::scenario::Scenario;
    let scn = match (&a.scenario, &a.config) {
        (Some(_), Some(_)) => bail!("give a built-in scenario name or --config FILE, not both"),
        (Some(name), None) => Scenario::builtin(name, &a.set)?,
        (None, Some(path)) => Scenario::from_file(path, &a.set)?,
        (None, None) => bail!("name a scenario (dubins, quadcopter) or give --config FILE"),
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
            rows.push(drcbf::calibration::calibrate(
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
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "scenario": scn.name,
                "true_noise": scn.true_noise,
                "support": scn.filter.support,
                "rows": rows,
            }))?
        ),
        Format::Table => {
            println!(
                "scenario {} · true noise {:?} · support {:?} · {} sets per N · seed {}",
                scn.name, scn.true_noise, scn.filter.support, a.reps, a.seed
            );
            println!("| N | 1 − β | median W1(P, P̂_N) | measured ε (1−β quantile) | DKW ε |");
            println!("|---:|---:|---:|---:|---:|");
            for r in &rows {
                println!(
                    "| {} | {} | {:.4} | {:.4} | {:.4} |",
                    r.n, r.confidence, r.median, r.measured, r.dkw
                );
            }
        }
    }
    Ok(())
}

fn cmd_scenarios(name: Option<String>) -> Result<()> {
    match name {
        None => {
            for (n, text) in drcbf::scenario::BUILTINS {
                let first = text
                    .lines()
                    .find(|l| l.starts_with('#'))
                    .unwrap_or("")
                    .trim_start_matches('#')
                    .trim();
                println!("{n:<12} {first}");
            }
            Ok(())
        }
        Some(n) => {
            let (_, text) = drcbf::scenario::BUILTINS
                .iter()
                .find(|(b, _)| *b == n)
                .ok_or_else(|| anyhow!("unknown scenario `{n}` (built-ins: dubins, quadcopter)"))?;
            print!("{text}");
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

fn read_samples(src: &str) -> Result<Vec<f64>> {
    let reader: Box<dyn BufRead> = if src == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let f =
            std::fs::File::open(src).with_context(|| format!("cannot read samples file {src}"))?;
        Box::new(std::io::BufReader::new(f))
    };
    let mut out = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.with_context(|| format!("reading {src}"))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let v: f64 = t
            .parse()
            .map_err(|_| anyhow!("{src}:{}: `{t}` is not a number", i + 1))?;
        out.push(v);
    }
    if out.is_empty() {
        bail!("{src}: no samples (N = 0)");
    }
    Ok(out)
}

fn cmd_risk(a: RiskArgs) -> Result<()> {
    let name = MeasureName::parse(&a.measure).ok_or_else(|| {
        anyhow!(
            "unknown measure `{}` (one of mean, worst, cvar, paper-case2, wasserstein-penalty, wasserstein-ball)",
            a.measure
        )
    })?;
    let support = a.support.as_deref().map(parse_support).transpose()?;
    let measure: Measure = name
        .build(a.alpha, a.lambda, a.epsilon, support)
        .map_err(|e| anyhow!("{e}"))?;
    let w = read_samples(&a.samples)?;
    if !a.h.is_finite() {
        bail!("--h = {} must be finite", a.h);
    }
    let c: Vec<f64> = w.iter().map(|wi| a.h + wi).collect();
    let path = match a.path {
        PathArg::ClosedForm => risk::Path::ClosedForm,
        PathArg::Program => risk::Path::Program,
    };
    let input = risk::RiskInput::new(&c).with_noise(&w);
    let est = risk::estimate(&measure, &input, path)?;
    let path_s = match est.path {
        risk::Path::ClosedForm => "closed-form",
        risk::Path::Program => "program",
    };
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

/// Creates the parent folder of an output and checks it can be written, before any work.
#[cfg(feature = "mujoco")]
fn prepare_output(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| {
            format!(
                "cannot create folder {} for {}",
                parent.display(),
                path.display()
            )
        })?;
    }
    if path.is_dir() {
        bail!("{} is a folder, not a file", path.display());
    }
    let probe = tmp_path(path);
    std::fs::File::create(&probe).with_context(|| format!("cannot write {}", path.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

#[cfg(feature = "mujoco")]
fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// Writes via a temporary file and a rename, so a half-written file never looks complete.
#[cfg(feature = "mujoco")]
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

#[cfg(feature = "mujoco")]
fn cmd_run(a: RunArgs) -> Result<()> {
    use drcbf::episode::{self, EpisodeSummary, NoObserver, Observer};
    use drcbf::filter::FilterKind;
    use drcbf::scenario::Scenario;

    let mut overrides = a.set.clone();
    if let Some(seed) = a.seed {
        overrides.push(format!("seed={seed}"));
    }
    let scn = match (&a.scenario, &a.config) {
        (Some(_), Some(_)) => bail!("give a built-in scenario name or --config FILE, not both"),
        (Some(name), None) => Scenario::builtin(name, &overrides)?,
        (None, Some(path)) => Scenario::from_file(path, &overrides)?,
        (None, None) => bail!("name a scenario (dubins, quadcopter) or give --config FILE"),
    };
    let kinds: Vec<(FilterKind, String)> = if a.compare.is_empty() {
        let k = FilterKind::parse(&scn.filter.kind).ok_or_else(|| {
            anyhow!(
                "unknown filter `{}` (one of {})",
                scn.filter.kind,
                FilterKind::NAMES
            )
        })?;
        vec![(k, scn.filter.kind.clone())]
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
    if let Some(p) = &a.summary {
        prepare_output(p)?;
    }
    if let Some(p) = &a.save {
        prepare_output(p)?;
    }
    let recording = a.save.is_some() || a.connect.is_some() || a.spawn;
    if a.blueprint.is_some() && !recording {
        bail!("--blueprint lays out a recording: add --save FILE.rrd, --connect or --spawn");
    }
    // Read before the episodes, so a bad file fails at the door.
    #[cfg(feature = "rerun")]
    let user_blueprint = a
        .blueprint
        .as_deref()
        .map(drcbf::record::read_blueprint_file)
        .transpose()?;
    let shared = episode::load_model(&scn)?;

    #[cfg(feature = "rerun")]
    let mut recorder = drcbf::episode::recording::open(
        &scn,
        &shared,
        a.save.as_deref(),
        a.connect.as_deref(),
        a.spawn,
    )?;
    #[cfg(feature = "rerun")]
    if let Some(r) = recorder.as_mut() {
        let labels: Vec<String> = kinds.iter().map(|(_, l)| l.clone()).collect();
        r.start(&labels, user_blueprint)?;
    }
    #[cfg(not(feature = "rerun"))]
    if recording {
        bail!("this build has no Rerun support (feature `rerun`)");
    }

    // Every finished episode is reported even when a later one, or the recording,
    // fails: the table and the summary file come before the recording is closed.
    let mut summaries: Vec<EpisodeSummary> = Vec::new();
    let mut failure = None;
    let mut step_log = StepLog::default();
    for (kind, label) in &kinds {
        #[cfg(feature = "rerun")]
        let obs: &mut dyn Observer = match recorder.as_mut() {
            Some(r) => r,
            None => &mut NoObserver,
        };
        #[cfg(not(feature = "rerun"))]
        let obs: &mut dyn Observer = &mut NoObserver;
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
    if !summaries.is_empty() {
        print_summary(&scn, &summaries);
    }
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
    #[cfg(feature = "rerun")]
    if let Some(r) = recorder {
        if failure.is_some() {
            // The recording stays at its .partial path: it is not complete.
            r.abandon();
        } else {
            r.finish()?;
        }
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(feature = "mujoco")]
fn print_summary(scn: &drcbf::scenario::Scenario, s: &[drcbf::episode::EpisodeSummary]) {
    println!(
        "scenario {} · seed {} · true-noise shift W1 = {:.4} · α = {}",
        scn.name,
        scn.seed,
        scn.shift_w1(),
        scn.filter.alpha
    );
    println!(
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
        println!(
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
        println!(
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
            eprintln!(
                "THEOREM CHECK FAILED for {}: {} violations, first at {first}",
                e.controller, e.theorem_violations
            );
        }
    }
}

fn cmd_report(results: &Path, out: Option<&Path>) -> Result<()> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => results
            .parent()
            .map(|p| p.join("report"))
            .unwrap_or_else(|| PathBuf::from("report")),
    };
    let files = drcbf::batch::report::write_report(results, &dir)?;
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

#[cfg(feature = "mujoco")]
fn cmd_batch(a: BatchArgs) -> Result<()> {
    use drcbf::batch::{self, BatchSpec, RunOptions};
    if let Some(BatchSub::Merge { out, inputs }) = a.merge {
        if inputs.is_empty() {
            bail!("batch merge: give the shard results files to merge");
        }
        let n = batch::merge(&inputs, &out)?;
        println!("merged {n} episodes into {}", out.display());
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
    let (ran, skipped) = batch::run_batch(&spec, &opts)?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "batch {}: ran {ran} episodes, skipped {skipped} already done, in {secs:.1} s with {jobs} jobs ({:.1} episodes/s) -> {}",
        spec.name,
        if secs > 0.0 { ran as f64 / secs } else { 0.0 },
        out.display()
    );
    if !a.no_report && shard.is_none() {
        cmd_report(&out, None)?;
    }
    Ok(())
}
