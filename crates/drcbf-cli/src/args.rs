//! The command line's clap structs: the subcommands, their arguments and the
//! parser of the core's named choices.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Parser, Subcommand, ValueEnum};

use drcbf_core::risk;
use drcbf_core::scenario::MeasureName;

/// Distributionally robust safety filters (Wasserstein DR-CBF with CVaR), judged in MuJoCo.
#[derive(Parser, Debug)]
#[command(name = "drcbf", version, about, long_about = None)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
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
        /// Count the records of every batch definition in the file, not only the
        /// newest run's (an edit of `set` or `base_seed` starts a new definition).
        #[arg(long)]
        all_definitions: bool,
    },
    /// Choose ε: from your own noise samples (--samples: the DKW bound of the
    /// support and a bootstrap estimate), or for a scenario's true noise (the
    /// simulated (1 − β) quantile of W1(P, P̂_N) next to the DKW bound).
    Calibrate(CalibrateArgs),
    /// Search for the worst episode of one filter (start, shift within a W1
    /// radius, seed) and print the `drcbf run` command that reproduces it.
    Falsify(FalsifyArgs),
    /// List the built-in scenarios, or print one as TOML.
    Scenarios {
        /// Print this built-in's TOML.
        name: Option<String>,
        /// List every key of a scenario file: type, unit, range, default, meaning
        /// (markdown; docs/scenario-keys.md is this output).
        #[arg(long, conflicts_with = "name")]
        schema: bool,
    },
}

/// What `drcbf falsify` maximises.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum FalsifyObjective {
    /// The largest true violation probability over the episode.
    MaxP,
    /// The smallest clearance (searched as its negative).
    MinClearance,
    /// The largest CVaR_world − R on a step with the premise held.
    CvarGap,
    /// Theorem, CVaR-check, support-bound and baseline defects (then max P_true).
    Violations,
    /// The largest P_true on a step with the premise held: how close the world
    /// comes to the promise 1 − α from inside it (with `world.adversary`, the
    /// chance-worst law in the ball around each step's samples).
    MaxPHeld,
}

#[derive(Args, Debug)]
pub(crate) struct FalsifyArgs {
    /// Built-in scenario (dubins, quadcopter, quadcopter-path, diffdrive); omit with --config.
    pub(crate) scenario: Option<String>,
    /// Scenario TOML file.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Override a scenario key (repeatable), as for drcbf run.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// The filter to falsify (cbf, dr-cbf, ho-dr-cbf, …).
    #[arg(long)]
    pub(crate) filter: String,
    /// What to maximise.
    #[arg(long, value_enum, default_value_t = FalsifyObjective::MaxP)]
    pub(crate) objective: FalsifyObjective,
    /// W1 radius of the searched shifts of the world's law (translation, then the
    /// CVaR-worst push-forward; 0: the scenario's law).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) radius: f64,
    /// Half-width of the box around the start position searched [m].
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    pub(crate) start_box: f64,
    /// Episodes in all.
    #[arg(long, default_value_t = 64)]
    pub(crate) budget: usize,
    /// Cross-entropy rounds (the budget is split evenly).
    #[arg(long, default_value_t = 4)]
    pub(crate) rounds: usize,
    /// Seed of the search (candidates and their episode seeds).
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Episodes run at once.
    #[arg(long, default_value_t = 2)]
    pub(crate) jobs: usize,
}

#[derive(Args, Debug)]
pub(crate) struct CalibrateArgs {
    /// Built-in scenario (dubins, quadcopter, quadcopter-path, diffdrive); omit with --config.
    pub(crate) scenario: Option<String>,
    /// Scenario TOML file.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Override a scenario key (repeatable), e.g. --set 'filter.support=[-0.5, 0.5]'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Your noise samples, one a line (`-`: standard input): ε from the data, no
    /// scenario needed.
    #[arg(long, conflicts_with_all = ["scenario", "config", "set"])]
    pub(crate) samples: Option<String>,
    /// The noise support LO,HI for the DKW bound: of the data with --samples (default:
    /// the data's range, said so), or the scenario's filter.support.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) support: Option<String>,
    /// Sample counts N, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "10,100,1000",
        allow_hyphen_values = true
    )]
    pub(crate) n: Vec<usize>,
    /// Confidence levels 1 − β, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.9,0.95,0.99",
        allow_hyphen_values = true
    )]
    pub(crate) confidence: Vec<f64>,
    /// Simulated sample sets per N.
    #[arg(long, default_value_t = 2000, allow_hyphen_values = true)]
    pub(crate) reps: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    pub(crate) seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub(crate) format: Format,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum Format {
    Table,
    Json,
}

#[derive(Args, Debug)]
pub(crate) struct RiskArgs {
    /// mean | worst | cvar | paper-case2 | wasserstein-penalty | wasserstein-ball |
    /// gaussian | moment | conformal | sample-var
    #[arg(long, value_parser = choice::<MeasureName, 10>(MeasureName::ALL.map(|m| m.as_str())))]
    pub(crate) measure: MeasureName,
    /// CVaR level α ∈ (0, 1).
    #[arg(long, default_value_t = 0.95, allow_hyphen_values = true)]
    pub(crate) alpha: f64,
    /// Penalty λ ≥ 0 of the penalised Wasserstein form.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub(crate) lambda: f64,
    /// Wasserstein radius ε ≥ 0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) epsilon: f64,
    /// δ ∈ (0, 1) of sample-var: its order statistic bounds the VaR with
    /// probability ≥ 1 − δ over the draw of the samples.
    #[arg(long, default_value_t = drcbf_core::scenario::DEFAULT_DELTA, allow_hyphen_values = true)]
    pub(crate) delta: f64,
    /// Noise support LO,HI.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) support: Option<String>,
    /// Nominal constraint value H: the measure is of c_m = H + w_m.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) h: f64,
    /// closed-form (default) or program (Clarabel).
    #[arg(long, default_value = "closed-form", value_parser = choice::<risk::EvalPath, 2>(risk::EvalPath::ALL.map(|p| p.as_str())))]
    pub(crate) path: risk::EvalPath,
    /// table or json.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub(crate) format: Format,
    /// Noise samples w_m, one a line; `-` for standard input.
    #[arg(long)]
    pub(crate) samples: String,
}
#[derive(Args, Debug)]
pub(crate) struct RunArgs {
    /// Built-in scenario (dubins, quadcopter, quadcopter-path, diffdrive); omit with --config.
    pub(crate) scenario: Option<String>,
    /// Scenario TOML file.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Override a scenario key, e.g. --set filter.alpha=0.9 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Run these filters side by side on identical noise, e.g. cbf,dr-cbf.
    #[arg(long, value_delimiter = ',')]
    pub(crate) compare: Vec<String>,
    /// Override the seed (0 ..= 2⁶³ − 1: the largest integer TOML can hold, so the
    /// scenario with its seed can be written back as TOML).
    #[arg(long, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64), allow_hyphen_values = true)]
    pub(crate) seed: Option<u64>,
    /// Write a Rerun recording to this .rrd file.
    #[arg(long)]
    pub(crate) save: Option<PathBuf>,
    /// Stream to a Rerun viewer (default url when no value).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub(crate) connect: Option<String>,
    /// Spawn a Rerun viewer (needs `rerun` on PATH: pip install rerun-sdk==0.36.3).
    #[arg(long)]
    pub(crate) spawn: bool,
    /// Lay the recording out with this blueprint (.rbl, e.g. saved from the
    /// viewer) instead of the default one.
    #[arg(long, value_name = "FILE.rbl")]
    pub(crate) blueprint: Option<PathBuf>,
    /// Write the summary table as JSON.
    #[arg(long)]
    pub(crate) summary: Option<PathBuf>,
    /// Write one JSON line per controller and step: state, per-obstacle h, R,
    /// P_true, clearance and the premise of the guarantee (W1 to the samples, mass
    /// outside the support, whether it held, theorem violation).
    #[arg(long)]
    pub(crate) steps: Option<PathBuf>,
}

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub(crate) struct BatchArgs {
    #[command(subcommand)]
    pub(crate) merge: Option<BatchSub>,
    /// Batch file (TOML).
    pub(crate) batch: Option<PathBuf>,
    /// Worker threads, 1 ..= 1024 (default: all cores). Results do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=MAX_JOBS as u64), allow_hyphen_values = true)]
    pub(crate) jobs: Option<u64>,
    /// Run only shard k of n (`k/n`), e.g. from a Slurm job array.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) shard: Option<String>,
    /// Results file (default: results/<name>/episodes.jsonl, or episodes.k-of-n.jsonl for a shard).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Skip the report at the end.
    #[arg(long)]
    pub(crate) no_report: bool,
}
/// The most worker threads `--jobs` takes: far above any core count this tool
/// runs on, far below what spawning would exhaust (`--jobs 1000000000` spent 25 s
/// spawning threads before the system refused).
pub(crate) const MAX_JOBS: usize = 1024;

#[derive(Subcommand, Debug)]
pub(crate) enum BatchSub {
    /// Combine shard outputs into one results file (deduplicated, sorted by key).
    Merge {
        /// Output results file.
        #[arg(long)]
        out: PathBuf,
        /// Shard results files.
        inputs: Vec<PathBuf>,
        /// Merge although shards of the split are missing (they are named).
        #[arg(long)]
        allow_missing: bool,
    },
}

/// A parser of one of `names` into the core's type: the core has no clap, so its
/// choices parse through `FromStr`; clap lists the names in help and errors.
fn choice<T, const N: usize>(
    names: [&'static str; N],
) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: std::str::FromStr<Err = String> + Clone + Send + Sync + 'static,
{
    clap::builder::PossibleValuesParser::new(names).try_map(|s| s.parse::<T>())
}
