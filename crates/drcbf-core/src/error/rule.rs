//! [`Rule`]: the range a numeric setting must lie in. Its `Display` is the range as
//! the key table prints it, and [`Rule::check`] refuses a value with the one message
//! that range has, so a table and its checks cannot say different things.

use std::fmt;

/// The range of a numeric setting. Every bounded rule refuses NaN and ±∞.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// No numeric range (strings, kinds, tables): prints `-`, accepts everything.
    Any,
    /// Finite.
    Finite,
    /// Finite and `> 0`.
    Positive,
    /// Finite and `≥ 0`.
    NonNegative,
    /// `≥ a` (counts: integers are finite).
    AtLeast(f64),
    /// In the open interval `(0, 1)`.
    OpenUnit,
    /// In the closed interval `[a, b]`.
    InRange(f64, f64),
    /// In the half-open interval `(a, b]`.
    AboveUpTo(f64, f64),
}

/// A bound as the table prints it: powers of ten from 10⁴ on as `1e4`.
fn bound(x: f64) -> String {
    if x.abs() >= 1e4 && x.abs().log10().fract() == 0.0 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Rule::Any => f.write_str("-"),
            Rule::Finite => f.write_str("finite"),
            Rule::Positive => f.write_str("> 0"),
            Rule::NonNegative => f.write_str("≥ 0"),
            Rule::AtLeast(a) => write!(f, "≥ {}", bound(a)),
            Rule::OpenUnit => f.write_str("(0, 1)"),
            Rule::InRange(a, b) => write!(f, "[{}, {}]", bound(a), bound(b)),
            Rule::AboveUpTo(a, b) => write!(f, "({}, {}]", bound(a), bound(b)),
        }
    }
}

impl Rule {
    /// Whether `v` lies in the range.
    pub fn holds(&self, v: f64) -> bool {
        match *self {
            Rule::Any => true,
            Rule::Finite => v.is_finite(),
            Rule::Positive => v.is_finite() && v > 0.0,
            Rule::NonNegative => v.is_finite() && v >= 0.0,
            Rule::AtLeast(a) => v >= a,
            Rule::OpenUnit => v > 0.0 && v < 1.0,
            Rule::InRange(a, b) => v.is_finite() && (a..=b).contains(&v),
            Rule::AboveUpTo(a, b) => v.is_finite() && v > a && v <= b,
        }
    }

    /// The message of a value outside the range (`must be finite and > 0`).
    pub fn reason(&self) -> String {
        match self {
            Rule::Any | Rule::Finite => "must be finite".to_owned(),
            // The half-lines say "finite" because `> 0` alone reads as admitting ∞.
            Rule::Positive | Rule::NonNegative => format!("must be finite and {self}"),
            Rule::AtLeast(_) => format!("must be {self}"),
            Rule::OpenUnit | Rule::InRange(..) | Rule::AboveUpTo(..) => {
                format!("must be in {self}")
            }
        }
    }

    /// `Ok` when `v` lies in the range, else [`Rule::reason`].
    pub fn check(&self, v: f64) -> Result<(), String> {
        if self.holds(v) {
            Ok(())
        } else {
            Err(self.reason())
        }
    }

    /// The first entry outside the range, with [`Rule::reason`].
    pub fn check_each(&self, vs: &[f64]) -> Result<(), (f64, String)> {
        match vs.iter().find(|v| !self.holds(**v)) {
            Some(&v) => Err((v, self.reason())),
            None => Ok(()),
        }
    }

    /// Values just inside and just outside the range, for tests that hold an
    /// enforcing check to the rule: `(accepted, refused)`.
    pub fn probes(&self) -> (Vec<f64>, Vec<f64>) {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let (ok, mut no): (Vec<f64>, Vec<f64>) = match *self {
            Rule::Any => (vec![0.0, -1.0, 1.0], vec![]),
            Rule::Finite => (vec![-1e6, 0.0, 1e6], vec![]),
            Rule::Positive => (vec![1e-9, 1.0, 1e3], vec![0.0, -1.0]),
            Rule::NonNegative => (vec![0.0, 1.0, 1e3], vec![-1e-9, -1.0]),
            Rule::AtLeast(a) => (vec![a, a + 1.0], vec![a - 1.0]),
            Rule::OpenUnit => (vec![1e-6, 0.5, 1.0 - 1e-6], vec![0.0, 1.0, -0.5, 1.5]),
            // `a − 1` would round back to `a` for a bound like −1e100.
            Rule::InRange(a, b) => (
                vec![a, (a + b) / 2.0, b],
                vec![a - a.abs().max(1.0), b * 1.5 + 1.0],
            ),
            Rule::AboveUpTo(a, b) => (vec![(a + b) / 2.0, b], vec![a, b * 1.5 + 1.0]),
        };
        if !matches!(self, Rule::Any | Rule::AtLeast(_)) {
            no.extend(bad);
        }
        (ok, no)
    }
}

#[cfg(test)]
mod tests {
    use super::Rule;

    #[test]
    fn the_range_text_and_the_message_come_from_one_rule() {
        assert_eq!(Rule::Positive.to_string(), "> 0");
        assert_eq!(Rule::Positive.reason(), "must be finite and > 0");
        assert_eq!(Rule::InRange(0.0, 1e6).to_string(), "[0, 1e6]");
        assert_eq!(Rule::InRange(0.0, 1e3).reason(), "must be in [0, 1000]");
        assert_eq!(Rule::AboveUpTo(0.0, 1e3).to_string(), "(0, 1000]");
        assert_eq!(Rule::AtLeast(1.0).reason(), "must be ≥ 1");
        assert_eq!(
            Rule::OpenUnit.check(1.0),
            Err("must be in (0, 1)".to_owned())
        );
        assert_eq!(
            Rule::NonNegative.check_each(&[0.0, -2.0]).map_err(|e| e.0),
            Err(-2.0)
        );
    }

    #[test]
    fn each_rule_accepts_its_inside_probes_and_refuses_its_outside_ones() {
        for r in [
            Rule::Any,
            Rule::Finite,
            Rule::Positive,
            Rule::NonNegative,
            Rule::AtLeast(1.0),
            Rule::OpenUnit,
            Rule::InRange(0.0, 10.0),
            Rule::AboveUpTo(0.0, 1e3),
        ] {
            let (ok, no) = r.probes();
            assert!(
                ok.iter().all(|v| r.holds(*v)),
                "{r:?} refuses one of {ok:?}"
            );
            assert!(
                no.iter().all(|v| !r.holds(*v)),
                "{r:?} accepts one of {no:?}"
            );
        }
    }
}
