//! The world's health checks: finite state, speeds, grains between the
//! walls, overlaps (`World::check_health`, which the step loop runs every
//! `health_interval` steps and at a too-deep contact).

use std::ops::Range;

use super::error::SimError;
use super::walls::Walls;
use super::world::World;

/// The fastest a disk of diameter `d` may move: half its diameter a step.
/// Faster, it could pass through another between two steps unseen.
pub(super) fn speed_limit(d: f64, dt: f64) -> f64 {
    0.5 * d / dt
}

pub(super) fn escaped(step: u64, grain: usize, y: f64, walls: Option<&Walls>) -> SimError {
    let (y_bottom, y_top) = walls.map_or((f64::NAN, f64::NAN), |w| (w.y[0], w.y[1]));
    SimError::Escaped {
        step,
        grain,
        y,
        y_bottom,
        y_top,
    }
}

impl World {
    /// Full blow-up check: finite state, grains between the walls, overlaps
    /// below `numerics.max_overlap_fraction` of d_ij.
    pub fn check_health(&self) -> Result<(), SimError> {
        match self.fault_in(0..self.grains.n_grains, 0..self.neighbors.pairs.len()) {
            Some(fault) => Err(fault),
            None => Ok(()),
        }
    }

    /// The first fault among `grains` and `pairs`, in the order of
    /// [`World::check_health`].
    fn fault_in(&self, grains: Range<usize>, pairs: Range<usize>) -> Option<SimError> {
        let g = &self.grains;
        let step = self.step;
        for i in grains.clone() {
            if !g.pos[i].is_finite() {
                return Some(SimError::NonFinite {
                    step,
                    grain: i,
                    quantity: "position",
                });
            }
            if !g.vel[i].is_finite() {
                return Some(SimError::NonFinite {
                    step,
                    grain: i,
                    quantity: "velocity",
                });
            }
            if !g.omega[i].is_finite() {
                return Some(SimError::NonFinite {
                    step,
                    grain: i,
                    quantity: "angular velocity",
                });
            }
            let limit = speed_limit(g.diameter[i], self.params.numerics.dt);
            let speed = g.vel[i].length();
            if g.is_mobile(i) && speed > limit {
                return Some(SimError::TooFast {
                    step,
                    grain: i,
                    speed,
                    limit,
                });
            }
        }
        if let Some(w) = &self.walls {
            if !(w.y[0].is_finite()
                && w.y[1].is_finite()
                && w.vy[0].is_finite()
                && w.vy[1].is_finite())
            {
                return Some(SimError::NonFinite {
                    step,
                    grain: g.n_grains,
                    quantity: "wall",
                });
            }
            for i in grains {
                let y = g.pos[i].y;
                if g.is_mobile(i) && !(y > w.y[0] && y < w.y[1]) {
                    return Some(escaped(step, i, y, Some(w)));
                }
            }
        }
        let limit = self.params.numerics.max_overlap_fraction;
        for p in &self.neighbors.pairs[pairs] {
            let (i, j) = (p.i as usize, p.j as usize);
            let dij = 0.5 * (g.diameter[i] + g.diameter[j]);
            let r = (g.pos[i] - g.pos[j] + p.image).length();
            let fraction = (dij - r) / dij;
            if fraction > limit {
                return Some(SimError::Overlap {
                    step,
                    i,
                    j,
                    fraction,
                    limit,
                    n_grains: g.n_grains,
                });
            }
        }
        None
    }
}
