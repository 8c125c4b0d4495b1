//! Shifts of the world's noise against the nominal law: one axis of the grid.

use super::*;

/// A shift of the true noise against the controller's nominal Gaussian `N(μ, σ²)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shift {
    /// The true noise is the nominal. A struct variant, not a unit one: serde's
    /// `deny_unknown_fields` ignores extra keys of a unit variant in an
    /// internally tagged enum, so `{ kind = "none", delta = 0.1 }` was accepted.
    None {},
    /// `N(μ + delta, σ²)`.
    Mean {
        /// Shift of the mean.
        delta: f64,
    },
    /// `N(μ, (factor σ)²)`.
    Scale {
        /// Inflation factor.
        factor: f64,
    },
    /// Laplace with the nominal's mean and standard deviation.
    Laplace {
        /// Extra mean shift.
        #[serde(default)]
        delta: f64,
    },
    /// Student-t with ν degrees of freedom, the nominal's mean and standard deviation.
    StudentT {
        /// Degrees of freedom ν > 2.
        dof: f64,
    },
    /// `(1 − weight) N(μ, σ²) + weight N(μ + offset, σ²)`.
    Mixture {
        /// Weight of the shifted component.
        weight: f64,
        /// Offset of its mean.
        offset: f64,
    },
    /// The CVaR-worst law at level `alpha` in the type-1 Wasserstein ball of
    /// radius `radius` around the nominal ([`Noise::CvarWorst`]): the upper
    /// `1 − alpha` tail moved up, by `radius / (1 − alpha)` without a cap, never
    /// above `hi` with one. Works for any (continuous) nominal law.
    CvarWorst {
        /// Ball radius r ≥ 0 (W1 to the nominal is exactly r).
        radius: f64,
        /// CVaR level α ∈ (0, 1).
        alpha: f64,
        /// Optional support upper bound nothing is moved above.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        hi: Option<f64>,
    },
    /// The chance-worst law at `threshold` in the ball of radius `radius` around
    /// the nominal ([`Noise::ChanceWorst`]): the mass just below the threshold
    /// moved just above it. Works for any (continuous) nominal law.
    ChanceWorst {
        /// Ball radius r ≥ 0 (W1 to the nominal is exactly r).
        radius: f64,
        /// Threshold t of the chance `P(w > t)`.
        threshold: f64,
    },
    /// The world plays, each step, the CVaR-worst law inside the W1 ball of radius
    /// `radius` around the controller's own samples of the step
    /// ([`SampleAdversary::SampleWorst`](crate::noise::SampleAdversary)): at
    /// `radius = ε` it attains the ball's R. The samples' source is the job's.
    SampleWorst {
        /// Ball radius r ≥ 0 around the samples.
        radius: f64,
    },
    /// The world plays, each step, the chance-worst law inside that ball
    /// ([`SampleAdversary::SampleChanceWorst`](crate::noise::SampleAdversary)).
    SampleChanceWorst {
        /// Ball radius r ≥ 0 around the samples.
        radius: f64,
    },
    /// The world's law given whole, in the scenario files' schema
    /// (`{ kind = "law", law = { kind = "mixture", mean1 = 0.0, … } }`): the same
    /// table as `true_noise`, for laws no relative shift reaches.
    Law {
        /// The world's law.
        law: Noise,
    },
}

impl Shift {
    /// The kind as batch files spell it (`mean`, `cvar-worst`, …): shifts of one
    /// kind lie on one curve in a figure, different kinds never do.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Shift::None {} => "none",
            Shift::Mean { .. } => "mean",
            Shift::Scale { .. } => "scale",
            Shift::Laplace { .. } => "laplace",
            Shift::StudentT { .. } => "student-t",
            Shift::Mixture { .. } => "mixture",
            Shift::CvarWorst { .. } => "cvar-worst",
            Shift::ChanceWorst { .. } => "chance-worst",
            Shift::SampleWorst { .. } => "sample-worst",
            Shift::SampleChanceWorst { .. } => "sample-chance-worst",
            Shift::Law { .. } => "law",
        }
    }

    /// What the world plays, as a label: [`label`](Self::label), except that the
    /// shifts that leave the nominal as it is (`mean` by 0, `scale` by 1, a `mixture`
    /// of weight 0 or offset 0, a worst law in a ball of radius 0) are all `none` — two such
    /// entries in a batch would run the same episodes under two keys.
    pub fn played_label(&self) -> String {
        let identity = match self {
            Shift::None {} => true,
            Shift::Mean { delta } => *delta == 0.0,
            Shift::Scale { factor } => *factor == 1.0,
            Shift::Mixture { weight, offset } => *weight == 0.0 || *offset == 0.0,
            Shift::CvarWorst { radius, .. } | Shift::ChanceWorst { radius, .. } => *radius == 0.0,
            _ => false,
        };
        if identity {
            "none".into()
        } else {
            self.label()
        }
    }

    /// Short label used in keys and tables.
    pub fn label(&self) -> String {
        match self {
            Shift::None {} => "none".into(),
            Shift::Mean { delta } => format!("mean{delta:+}"),
            Shift::Scale { factor } => format!("scale×{factor}"),
            Shift::Laplace { delta } => format!("laplace{delta:+}"),
            Shift::StudentT { dof } => format!("t{dof}"),
            Shift::Mixture { weight, offset } => format!("mix{weight}@{offset:+}"),
            Shift::CvarWorst { radius, alpha, hi } => match hi {
                Some(h) => format!("cvar-worst r={radius} α={alpha} hi={h}"),
                None => format!("cvar-worst r={radius} α={alpha}"),
            },
            Shift::ChanceWorst { radius, threshold } => {
                format!("chance-worst r={radius} @{threshold}")
            }
            Shift::SampleWorst { radius } => format!("sample-worst r={radius}"),
            Shift::SampleChanceWorst { radius } => format!("sample-chance-worst r={radius}"),
            Shift::Law { law } => format!("law {}", law.label()),
        }
    }

    /// The same shift with every −0.0 written 0.0 (one label, one cell).
    pub fn normalised(&self) -> Shift {
        let z = |x: f64| x + 0.0;
        match *self {
            Shift::None {} => Shift::None {},
            Shift::Mean { delta } => Shift::Mean { delta: z(delta) },
            Shift::Scale { factor } => Shift::Scale { factor: z(factor) },
            Shift::Laplace { delta } => Shift::Laplace { delta: z(delta) },
            Shift::StudentT { dof } => Shift::StudentT { dof: z(dof) },
            Shift::Mixture { weight, offset } => Shift::Mixture {
                weight: z(weight),
                offset: z(offset),
            },
            Shift::CvarWorst { radius, alpha, hi } => Shift::CvarWorst {
                radius: z(radius),
                alpha: z(alpha),
                hi: hi.map(z),
            },
            Shift::ChanceWorst { radius, threshold } => Shift::ChanceWorst {
                radius: z(radius),
                threshold: z(threshold),
            },
            Shift::SampleWorst { radius } => Shift::SampleWorst { radius: z(radius) },
            Shift::SampleChanceWorst { radius } => Shift::SampleChanceWorst { radius: z(radius) },
            Shift::Law { ref law } => Shift::Law { law: law.clone() },
        }
    }

    /// The shift's own numbers by name.
    fn fields(&self) -> Vec<(&'static str, f64)> {
        match *self {
            Shift::None {} => vec![],
            Shift::Mean { delta } | Shift::Laplace { delta } => vec![("delta", delta)],
            Shift::Scale { factor } => vec![("factor", factor)],
            Shift::StudentT { dof } => vec![("dof", dof)],
            Shift::Mixture { weight, offset } => vec![("weight", weight), ("offset", offset)],
            Shift::CvarWorst { radius, alpha, hi } => {
                let mut v = vec![("radius", radius), ("alpha", alpha)];
                v.extend(hi.map(|h| ("hi", h)));
                v
            }
            Shift::ChanceWorst { radius, threshold } => {
                vec![("radius", radius), ("threshold", threshold)]
            }
            Shift::SampleWorst { radius } | Shift::SampleChanceWorst { radius } => {
                vec![("radius", radius)]
            }
            // Checked by the law's own validation.
            Shift::Law { .. } => vec![],
        }
    }

    /// The adversary of a `sample-worst` / `sample-chance-worst` shift (`None` for
    /// every shift that is a fixed law).
    pub fn adversary(&self) -> Option<crate::noise::SampleAdversary> {
        use crate::noise::SampleAdversary as A;
        match *self {
            Shift::SampleWorst { radius } => Some(A::SampleWorst { radius }),
            Shift::SampleChanceWorst { radius } => Some(A::SampleChanceWorst { radius }),
            _ => None,
        }
    }

    /// The true noise for a nominal law (the nominal itself for an adversary that
    /// answers the samples: [`Shift::adversary`]).
    pub fn apply(&self, nominal: &Noise) -> Result<Noise, String> {
        // The shift's own key is named, not the law field it would corrupt (a NaN
        // `dof` used to be reported as `noise.scale`).
        if let Some((name, v)) = self.fields().into_iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!("`{name}` = {v} must be finite"));
        }
        // The adversarial laws are push-forwards of any continuous nominal.
        let adversarial = match *self {
            Shift::CvarWorst { radius, alpha, hi } => Some(Noise::CvarWorst {
                base: Box::new(nominal.clone()),
                alpha,
                radius,
                hi,
            }),
            Shift::ChanceWorst { radius, threshold } => Some(Noise::ChanceWorst {
                base: Box::new(nominal.clone()),
                threshold,
                radius,
            }),
            _ => None,
        };
        if let Some(n) = adversarial {
            n.validate().map_err(|e| e.to_string())?;
            return Ok(n);
        }
        if let Some(a) = self.adversary() {
            a.validate().map_err(|e| format!("`radius` {}", e.reason))?;
            return Ok(nominal.clone());
        }
        if let Shift::Law { law } = self {
            law.validate().map_err(|e| e.to_string())?;
            return Ok(law.clone());
        }
        let Noise::Gaussian { mean, std } = *nominal else {
            return match self {
                Shift::None {} => Ok(nominal.clone()),
                _ => Err("shifts are defined against a Gaussian controller_noise".into()),
            };
        };
        let n = match *self {
            Shift::None {} => nominal.clone(),
            Shift::Mean { delta } => Noise::Gaussian {
                mean: mean + delta,
                std,
            },
            Shift::Scale { factor } => Noise::Gaussian {
                mean,
                std: factor * std,
            },
            Shift::Laplace { delta } => Noise::Laplace {
                mean: mean + delta,
                scale: std / std::f64::consts::SQRT_2,
            },
            Shift::StudentT { dof } => {
                if dof <= 2.0 {
                    return Err(format!(
                        "student-t dof = {dof} must exceed 2 (finite variance)"
                    ));
                }
                Noise::StudentT {
                    mean,
                    scale: std * ((dof - 2.0) / dof).sqrt(),
                    dof,
                }
            }
            Shift::Mixture { weight, offset } => Noise::Mixture {
                mean1: mean,
                std1: std,
                mean2: mean + offset,
                std2: std,
                weight,
            },
            Shift::CvarWorst { .. }
            | Shift::ChanceWorst { .. }
            | Shift::SampleWorst { .. }
            | Shift::SampleChanceWorst { .. }
            | Shift::Law { .. } => {
                unreachable!("handled above")
            }
        };
        n.validate().map_err(|e| e.to_string())?;
        Ok(n)
    }
}
