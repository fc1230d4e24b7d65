//! Errors of the engine: a bad parameter (named field, allowed range) and a
//! run that blew up (named step, grain and quantity).

use std::borrow::Cow;

/// A parameter outside its allowed range. The message names the field as it
/// is spelled in scene files and on the command line's error output.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid {field}: {message}")]
pub struct ParamError {
    /// Dotted field name, e.g. `material.friction_coeff`.
    pub field: Cow<'static, str>,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// "grains 3 and 7", or "grain 3 and wall disk 4012".
fn pair_name(i: &usize, j: &usize, n_grains: &usize) -> String {
    if j < n_grains {
        format!("grains {i} and {j}")
    } else {
        format!("grain {i} and wall disk {j}")
    }
}

/// `x` for a message: up to four decimals between 0.01 and 10⁶, four
/// significant digits in scientific notation beyond (a bound of 3e-6 is
/// not "0.0000", nor is 1e308 written out in 309 digits).
pub fn fmt_value(x: f64) -> String {
    if x == 0.0 || !x.is_finite() || (1e-2..1e6).contains(&x.abs()) {
        let s = format!("{x:.4}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s
        };
        if s.is_empty() || s == "-" {
            "0".to_owned()
        } else {
            s
        }
    } else {
        format!("{x:.3e}")
    }
}

impl ParamError {
    /// A new error for `field`.
    pub fn new(field: impl Into<Cow<'static, str>>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// A failure detected while stepping: the integration is no longer
/// trustworthy. The state is left as it was when the problem was seen, so
/// callers can still flush what they measured before.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A position, velocity or angular velocity is NaN or infinite.
    #[error("blow-up at step {step}: grain {grain} has a non-finite {quantity}")]
    NonFinite {
        /// Step counter when detected.
        step: u64,
        /// Index of the first offending grain.
        grain: usize,
        /// `position`, `velocity`, `angular velocity` or `wall`.
        quantity: &'static str,
    },
    /// Two disks overlap by more than the allowed fraction of d_ij.
    #[error(
        "blow-up at step {step}: {} overlap by {fraction:.3} of their contact diameter (limit \
         {limit}); reduce numerics.dt or check the parameters",
        pair_name(.i, .j, .n_grains)
    )]
    Overlap {
        /// Step counter when detected.
        step: u64,
        /// First disk of the pair.
        i: usize,
        /// Second disk of the pair (may be a wall disk).
        j: usize,
        /// overlap / d_ij.
        fraction: f64,
        /// The configured limit.
        limit: f64,
        /// Disks from this index on are wall disks.
        n_grains: usize,
    },
    /// A grain moves more than half its diameter in one step: it may pass
    /// through another without the contact being seen.
    #[error(
        "blow-up at step {step}: grain {grain} moves at speed {speed:.4e}, more than half its \
         diameter per step (limit {limit:.4e}); reduce numerics.dt or check the velocities"
    )]
    TooFast {
        /// Step counter when detected.
        step: u64,
        /// Grain index.
        grain: usize,
        /// Its speed |v|.
        speed: f64,
        /// d / (2 Δt).
        limit: f64,
    },
    /// A grain left the region between the walls.
    #[error(
        "blow-up at step {step}: grain {grain} escaped through a wall (y = {y:.4}, walls at {y_bottom:.4} and {y_top:.4})"
    )]
    Escaped {
        /// Step counter when detected.
        step: u64,
        /// Grain index.
        grain: usize,
        /// Its y coordinate.
        y: f64,
        /// Bottom wall line.
        y_bottom: f64,
        /// Top wall line.
        y_top: f64,
    },
    /// The walls and the wall disks of the arrays disagree (the public
    /// `World::walls` or `World::grains` was changed from outside).
    #[error(
        "step {step}: the walls have {walls} disks but the arrays hold {disks} wall disks; \
         change walls and grains together (World::new, World::restore)"
    )]
    WallsMismatch {
        /// Step counter when detected.
        step: u64,
        /// Disks the walls have (both rows).
        walls: usize,
        /// Wall disks in the arrays.
        disks: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::fmt_value;

    #[test]
    fn values_in_messages_keep_their_digits_at_any_scale() {
        assert_eq!(fmt_value(0.0863), "0.0863");
        assert_eq!(fmt_value(10.0), "10");
        assert_eq!(fmt_value(0.0), "0");
        assert_eq!(fmt_value(3.2e-6), "3.200e-6");
        assert_eq!(fmt_value(0.00123), "1.230e-3");
        assert_eq!(fmt_value(1e308), "1.000e308");
        assert_eq!(fmt_value(-0.5), "-0.5");
    }
}
