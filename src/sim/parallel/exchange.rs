//! What the chunks of a pass read of each other: the pre-step state of the
//! other ends of their cross pairs (the halo grains for i's chunk, the
//! cross ends for k's chunk) and the cross pairs' histories. The stepping
//! thread copies them before the pass starts; during the pass every chunk
//! reads them and none writes them.

use glam::DVec2;

use super::partition::{Partition, fit_len};
use crate::sim::neighbors::Pair;

/// A disk's pre-step kinematics as another chunk reads it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Kinematics {
    pub pos: DVec2,
    pub vel: DVec2,
    pub omega: f64,
}

/// The boundary between the chunks for one pass. Nothing in it outlives a
/// pass, so a copy of a world starts with none (sized at its first
/// parallel step, which partitions afresh).
#[derive(Debug, Default)]
pub struct Exports {
    /// Per grain, the pre-step state of those of `Partition::halo_grains`
    /// (for i's chunks; the other entries are not used). By grain, so that
    /// the pair loop reads it with one index, as it reads the chunk's own.
    pub shadow: Vec<Kinematics>,
    /// The pre-step state of `Partition::cross_ends`, for k's chunks.
    pub end_state: Vec<Kinematics>,
    /// The pre-step histories of `Partition::cross_by_pair`, for k's
    /// chunks.
    pub cross_history: Vec<f64>,
}

impl Exports {
    /// Sized for a new partition, with room for every grain and pair.
    pub(super) fn fit(&mut self, part: &Partition, n_grains: usize, n_pairs: usize) {
        fit_len(&mut self.shadow, n_grains, n_grains);
        fit_len(&mut self.end_state, part.cross_ends.len(), n_grains);
        fit_len(&mut self.cross_history, part.cross_pairs.len(), n_pairs);
    }

    /// Copies the boundary of `part` from the pre-step state.
    pub(super) fn copy(
        &mut self,
        part: &Partition,
        (pos, vel, omega): (&[DVec2], &[DVec2], &[f64]),
        pairs: &[Pair],
    ) {
        let at = |k: usize| Kinematics {
            pos: pos[k],
            vel: vel[k],
            omega: omega[k],
        };
        for (e, &i) in self.end_state.iter_mut().zip(&part.cross_ends) {
            *e = at(i as usize);
        }
        for (h, &p) in self.cross_history.iter_mut().zip(&part.cross_by_pair) {
            *h = pairs[p as usize].history;
        }
        for &k in &part.halo_grains {
            self.shadow[k as usize] = at(k as usize);
        }
    }
}
