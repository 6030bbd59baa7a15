//! The settings a study spec can name: the `qipp run` flags that describe a mission,
//! read from `RunArgs`' own clap definition (name, help, default, values). A spec's
//! settings become a mission by parsing them as `qipp run` flags, so the spec, the docs
//! table (`qipp study --list-settings`) and `qipp run --help` cannot drift apart, and a
//! value means in a spec exactly what it means on the command line.

use super::run::RunArgs;
use super::{one_line, PlannerArgs};
use crate::mission::MissionSetup;
use crate::spec::Catalog;
use clap::{ArgAction, Args, FromArgMatches};

/// `qipp run` flags a spec cannot name, and what sets them instead.
const NOT_IN_A_SPEC: &[(&str, &str)] = &[
    ("dataset", "set by the study's `datasets` list"),
    ("quantiles", "set by the study's `quantiles` list"),
    ("seed", "set by the study's `seeds` count (seeds 0 to K-1)"),
    ("out", "not a mission setting"),
    (
        "band",
        "how datasets load: a flag of `qipp study` for every dataset",
    ),
    (
        "channel",
        "how datasets load: a flag of `qipp study` for every dataset",
    ),
    (
        "nodata",
        "how datasets load: a flag of `qipp study` for every dataset",
    ),
    (
        "fit",
        "how datasets load: a flag of `qipp study` for every dataset",
    ),
    (
        "normalise",
        "how datasets load: a flag of `qipp study` for every dataset",
    ),
];

/// How a flag takes its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `--flag VALUE`.
    Value,
    /// `--flag` alone: `true` or `false` in a spec.
    Switch,
    /// Repeatable `--flag VALUE`: a comma-separated list in a spec.
    Repeated,
}

/// A setting a spec can name.
#[derive(Debug, Clone)]
pub struct Setting {
    /// Its name in a spec and runs.csv: the flag's long name with `_` for `-`.
    pub name: String,
    /// The `qipp run` flag.
    pub flag: String,
    /// How it takes a value.
    pub kind: Kind,
    /// `qipp run`'s default, as text (empty: none).
    pub default: String,
    /// The values it takes, when a fixed list.
    pub values: Vec<String>,
    /// `qipp run --help`'s text for it.
    pub help: String,
}

impl Setting {
    /// The flags that give this setting `value`.
    fn argv(&self, value: &str) -> Result<Vec<String>, String> {
        let flag = &self.flag;
        Ok(match self.kind {
            Kind::Switch => match value {
                "true" => vec![flag.clone()],
                "false" => vec![],
                other => return Err(format!("{flag} '{other}': want true or false")),
            },
            Kind::Repeated => value
                .split(',')
                .map(str::trim)
                .filter(|v| !v.is_empty())
                .map(|v| format!("{flag}={v}"))
                .collect(),
            Kind::Value if value.is_empty() && self.default.is_empty() => vec![],
            Kind::Value => vec![format!("{flag}={value}")],
        })
    }
}

/// `qipp run`'s flags as clap defines them.
fn run_command() -> clap::Command {
    RunArgs::augment_args(clap::Command::new("qipp run")).no_binary_name(true)
}

/// Every setting a spec can name, in `qipp run --help`'s order.
pub fn settings() -> Vec<Setting> {
    run_command()
        .get_arguments()
        .filter_map(|a| {
            let long = a.get_long()?;
            let name = long.replace('-', "_");
            if NOT_IN_A_SPEC.iter().any(|(n, _)| *n == name) {
                return None;
            }
            let kind = match a.get_action() {
                ArgAction::SetTrue => Kind::Switch,
                ArgAction::Append => Kind::Repeated,
                _ => Kind::Value,
            };
            let default = match kind {
                Kind::Switch => "false".to_string(),
                _ => a
                    .get_default_values()
                    .iter()
                    .map(|v| v.to_string_lossy().into_owned())
                    .collect::<Vec<_>>()
                    .join(","),
            };
            Some(Setting {
                name,
                flag: format!("--{long}"),
                kind,
                default,
                values: a
                    .get_possible_values()
                    .iter()
                    .filter(|_| kind == Kind::Value)
                    .map(|v| v.get_name().to_string())
                    .collect(),
                help: a
                    .get_help()
                    .map(|h| h.to_string())
                    .unwrap_or_default()
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" "),
            })
        })
        .collect()
}

/// The table of every setting a spec can name (README and `--list-settings`).
pub fn settings_table() -> String {
    let cell = |s: &str| s.replace('|', "\\|");
    let mut s = String::from(
        "| setting | `qipp run` flag | default | values | what it is |\n| --- | --- | --- | --- | --- |\n",
    );
    for x in settings() {
        let values = match (x.kind, x.values.is_empty()) {
            (Kind::Switch, _) => "true, false".to_string(),
            (Kind::Repeated, _) => "comma-separated list".to_string(),
            (Kind::Value, false) => x.values.join(", "),
            (Kind::Value, true) => String::new(),
        };
        s.push_str(&format!(
            "| `{}` | `{}` | {} | {} | {} |\n",
            x.name,
            x.flag,
            if x.default.is_empty() {
                "-".to_string()
            } else {
                format!("`{}`", x.default)
            },
            cell(&values),
            cell(&x.help)
        ));
    }
    s.push_str("\nSet by the study instead: ");
    let others: Vec<String> = NOT_IN_A_SPEC
        .iter()
        .map(|(n, why)| format!("`{n}` ({why})"))
        .collect();
    s.push_str(&others.join(", "));
    s.push_str(".\n");
    s
}

impl PlannerArgs {
    /// These flags as settings (name, value), every one of them: a study's base, which
    /// study.json records and a merge reads back.
    pub fn to_settings(&self) -> Vec<(String, String)> {
        let g = &self.gp;
        [
            ("queries", self.queries.to_string()),
            ("depth", self.depth.to_string()),
            ("discount", self.discount.to_string()),
            ("variance_weight", self.variance_weight.to_string()),
            ("stride", self.stride.to_string()),
            ("imagine", self.imagine.name().to_string()),
            ("objective", self.objective.name().to_string()),
            ("ucb_c", self.ucb_c.to_string()),
            ("k_action", self.k_action.to_string()),
            ("alpha_action", self.alpha_action.to_string()),
            ("k_observation", self.k_observation.to_string()),
            ("alpha_observation", self.alpha_observation.to_string()),
            ("sensor_noise", self.sensor_noise.to_string()),
            ("eager_rewards", self.eager_rewards.to_string()),
            ("lengthscale", g.lengthscale.to_string()),
            ("signal_var", g.signal_var.to_string()),
            ("noise", g.noise.to_string()),
            ("prior_mean", g.prior_mean.to_string()),
        ]
        .into_iter()
        .map(|(n, v)| (n.to_string(), v))
        .collect()
    }
}

/// The catalog of `qipp run`'s settings over a base (a study's planner flags).
pub struct RunCatalog {
    settings: Vec<Setting>,
    base: Vec<(String, String)>,
}

impl RunCatalog {
    /// A catalog whose missions start from `base` (name, value) settings.
    pub fn new(base: Vec<(String, String)>) -> Self {
        Self {
            settings: settings(),
            base,
        }
    }

    fn find(&self, name: &str) -> Option<&Setting> {
        self.settings.iter().find(|s| s.name == name)
    }
}

impl Catalog for RunCatalog {
    fn setting(&self, key: &str) -> Result<String, String> {
        let name = key.replace('-', "_");
        if let Some((_, why)) = NOT_IN_A_SPEC.iter().find(|(n, _)| *n == name) {
            return Err(format!("not a setting a spec can name: {why}"));
        }
        self.find(&name).map(|s| s.name.clone()).ok_or_else(|| {
            "unknown setting (not a `qipp run` flag; `qipp study --list-settings` lists them)"
                .to_string()
        })
    }

    fn position(&self, name: &str) -> usize {
        self.settings
            .iter()
            .position(|s| s.name == name)
            .unwrap_or(usize::MAX)
    }

    fn base_value(&self, name: &str) -> String {
        self.base
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.clone())
            .or_else(|| self.find(name).map(|s| s.default.clone()))
            .unwrap_or_default()
    }

    fn resolve(&self, settings: &[(String, String)]) -> Result<MissionSetup, String> {
        let mut merged: Vec<(String, String)> = self.base.clone();
        for (n, v) in settings {
            merged.retain(|(m, _)| m != n);
            merged.push((n.clone(), v.clone()));
        }
        let mut argv = Vec::new();
        for (n, v) in &merged {
            let s = self.find(n).ok_or_else(|| format!("unknown setting {n}"))?;
            argv.extend(s.argv(v)?);
        }
        let m = run_command()
            .try_get_matches_from(&argv)
            .map_err(|e| one_line(&e))?;
        let args = RunArgs::from_arg_matches(&m).map_err(|e| one_line(&e))?;
        args.setup().map_err(|e| e.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planner_command() -> clap::Command {
        PlannerArgs::augment_args(clap::Command::new("planner")).no_binary_name(true)
    }

    /// `to_settings` names every planner flag, and its values, given back as flags,
    /// read back to the same settings: study.json's base cannot lose or bend a flag.
    #[test]
    fn planner_settings_cover_every_flag_and_read_back() {
        let argv = [
            "--queries=7",
            "--depth=3",
            "--discount=0.7",
            "--variance-weight=0.02",
            "--stride=4",
            "--imagine=mean",
            "--objective=measured",
            "--ucb-c=0.5",
            "--k-action=4",
            "--alpha-action=0.3",
            "--k-observation=2",
            "--alpha-observation=0.25",
            "--sensor-noise=0.01",
            "--eager-rewards",
            "--lengthscale=9.5",
            "--signal-var=2",
            "--noise=0.1",
            "--prior-mean=-0.5",
        ];
        let parse = |argv: &[String]| {
            let m = planner_command().try_get_matches_from(argv).unwrap();
            PlannerArgs::from_arg_matches(&m).unwrap()
        };
        let given: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        let a = parse(&given);
        let s = a.to_settings();
        let cmd = planner_command();
        assert_eq!(s.len(), cmd.get_arguments().count());
        for arg in cmd.get_arguments() {
            let name = arg.get_long().unwrap().replace('-', "_");
            assert!(
                s.iter().any(|(n, _)| *n == name),
                "{name} not in to_settings"
            );
        }
        let all = settings();
        let back: Vec<String> = s
            .iter()
            .flat_map(|(n, v)| all.iter().find(|x| x.name == *n).unwrap().argv(v).unwrap())
            .collect();
        assert_eq!(format!("{:?}", parse(&back)), format!("{a:?}"));
    }

    /// A mission file's `[planner]` defaults are `qipp run`'s (docs/mission-example.toml
    /// says "same names and defaults"): every setting, by value.
    #[test]
    fn mission_file_planner_defaults_are_the_run_defaults() {
        let m = planner_command()
            .try_get_matches_from(Vec::<String>::new())
            .unwrap();
        let run = PlannerArgs::from_arg_matches(&m).unwrap();
        let p = crate::fly::mission_file::PlannerSection::default();
        let file = crate::cli::fly::planner_args(&p, run.sensor_noise);
        assert_eq!(file.to_settings(), run.to_settings());
    }

    /// Every setting's own default makes a mission, and it is the one with no setting.
    #[test]
    fn every_default_is_a_mission() {
        let c = RunCatalog::new(vec![]);
        let plain = format!("{:?}", c.resolve(&[]).unwrap().config);
        for s in settings() {
            let one = c
                .resolve(&[(s.name.clone(), s.default.clone())])
                .unwrap_or_else(|e| panic!("{}: {e}", s.name));
            assert_eq!(format!("{:?}", one.config), plain, "{}", s.name);
        }
    }

    /// `--estimator`'s default is the one the report calls the default.
    #[test]
    fn estimator_default_is_the_reports() {
        let e = settings()
            .into_iter()
            .find(|s| s.name == "estimator")
            .unwrap();
        assert_eq!(e.default, crate::estimates::DEFAULT_ESTIMATOR.name());
        assert_eq!(e.values, ["pooled", "declustered", "posterior"]);
    }

    /// Names with - or _ are the same setting; study-level and unknown names are not.
    #[test]
    fn names_are_run_flags() {
        let c = RunCatalog::new(vec![]);
        assert_eq!(c.setting("variance-weight").unwrap(), "variance_weight");
        assert_eq!(c.setting("budget_type").unwrap(), "budget_type");
        assert!(c.setting("seed").unwrap_err().contains("seeds"));
        assert!(c.setting("colour").unwrap_err().contains("unknown setting"));
        let e = c.resolve(&[("robots".into(), "0".into())]).unwrap_err();
        assert!(e.contains("--robots 0"), "{e}");
    }
}
