//! Cell grid plus Verlet pair list with a skin. Pairs are kept sorted by
//! (i, j) with i < j, each with its periodic image and its tangential
//! history; a rebuild merges the old list into the new one so that no
//! history is lost. Because the list is sorted by i, each disk's pairs
//! (k, ·) are one contiguous run (`pair_start`); the pairs (·, k) are listed
//! in pair order in `j_pairs`. These are the two sums the kernels form for
//! each disk (see `forces`).

use glam::DVec2;

use super::grains::Grains;
use super::walls::Walls;

/// One listed pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// Lower index.
    pub i: u32,
    /// Higher index.
    pub j: u32,
    /// Added to r_i − r_j to get the minimum-image separation.
    pub image: DVec2,
    /// Tangential elastic displacement s (0 while not in contact).
    pub history: f64,
}

/// The geometry a rebuild needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// x period.
    pub lx: f64,
    /// y period of a fully periodic box, `None` with walls.
    pub ly_period: Option<f64>,
}

/// Why a rebuild could not be done.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RebuildError {
    /// Disk `usize` has a non-finite position.
    NonFinite(usize),
    /// Grain `usize` (at the given y) lies outside the walls.
    Escaped(usize, f64),
}

/// The Verlet list and the scratch it reuses between rebuilds.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// Pairs sorted by (i, j).
    pub pairs: Vec<Pair>,
    /// Positions of all disks at the last rebuild.
    pub ref_pos: Vec<DVec2>,
    /// Wall [x_offset, y] per wall at the last rebuild.
    pub ref_walls: [DVec2; 2],
    /// Rebuild at the start of the next step.
    pub needs_rebuild: bool,
    /// Rebuilds done (statistics only).
    pub rebuilds: u64,
    /// `pair_start[i]..pair_start[i+1]` are the pairs (i, ·): the list is
    /// sorted by i, so each disk's i-side is one contiguous run.
    pub pair_start: Vec<u32>,
    /// `j_start[k]..j_start[k+1]` index `j_pairs`.
    pub j_start: Vec<u32>,
    /// Indices of the pairs (·, k) for each disk k, in pair order.
    pub j_pairs: Vec<u32>,
    old_pairs: Vec<Pair>,
    candidates: Vec<(u32, DVec2)>,
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cursor: Vec<u32>,
    j_fill: Vec<u32>,
}

/// Minimum-image correction along one periodic axis.
#[inline]
fn image_along(d: f64, period: f64) -> f64 {
    -period * (d / period).round()
}

/// The same pair equality the list keeps: equal when both the pair set and
/// the histories agree (used by tests and checkpoints).
impl PartialEq for NeighborList {
    fn eq(&self, other: &Self) -> bool {
        self.pairs == other.pairs
            && self.ref_pos == other.ref_pos
            && self.ref_walls == other.ref_walls
            && self.needs_rebuild == other.needs_rebuild
    }
}

/// The cell grid of one rebuild: `ncx × ncy` cells of `cell_w × cell_h`,
/// rows counted up from `y0`, x from 0.
#[derive(Clone, Copy, Debug)]
struct CellGrid {
    ncx: usize,
    ncy: usize,
    y0: f64,
    cell_w: f64,
    cell_h: f64,
    /// Rows wrap around in a periodic box; with walls the grid ends.
    periodic_y: bool,
}

impl CellGrid {
    /// Cells at least as large as the largest cutoff (largest diameter plus
    /// skin), across the x period and the y period or the disks' y extent.
    fn fit(grains: &Grains, geo: Geometry, skin: f64) -> Self {
        let cutoff_max = grains.max_diameter() + skin;
        let ncx = ((geo.lx / cutoff_max).floor() as usize).max(1);
        let (y0, ny_span) = match geo.ly_period {
            Some(ly) => (-0.5 * ly, ly),
            None => {
                let (lo, hi) = grains
                    .pos
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        (lo.min(p.y), hi.max(p.y))
                    });
                (lo, (hi - lo).max(cutoff_max))
            }
        };
        let ncy = ((ny_span / cutoff_max).floor() as usize).clamp(1, 1 << 20);
        // A sparse box (a few grains in a large one) needs no cell per
        // cutoff²: larger cells are as correct, and many more cells than
        // disks only cost memory (10⁵ × 10⁵ would be 24 GB of them).
        let most = (64 * grains.len()).max(1 << 16);
        let (ncx, ncy) = if ncx * ncy > most {
            let shrink = ((ncx * ncy) as f64 / most as f64).sqrt();
            let fewer = |c: usize| ((c as f64 / shrink).floor() as usize).max(1);
            (fewer(ncx), fewer(ncy))
        } else {
            (ncx, ncy)
        };
        Self {
            ncx,
            ncy,
            y0,
            cell_w: geo.lx / ncx as f64,
            cell_h: ny_span / ncy as f64,
            periodic_y: geo.ly_period.is_some(),
        }
    }

    /// Number of cells.
    fn len(&self) -> usize {
        self.ncx * self.ncy
    }

    /// The cell holding position `p` (clamped to the grid at its edges).
    fn cell_at(&self, p: DVec2) -> u32 {
        let cx = ((p.x / self.cell_w) as usize).min(self.ncx - 1);
        let cy = (((p.y - self.y0) / self.cell_h).max(0.0) as usize).min(self.ncy - 1);
        (cy * self.ncx + cx) as u32
    }

    /// The distinct cells of the 3 × 3 block around `cell` (row by row from
    /// below, each row from the left), wrapped where the box is periodic,
    /// and how many of the array's entries they fill. A narrow grid wraps
    /// onto itself, so a cell is listed once however often the block meets
    /// it (its pairs would otherwise be listed twice).
    fn block_around(&self, cell: usize) -> ([usize; 9], usize) {
        let (cx, cy) = (cell % self.ncx, cell / self.ncx);
        let mut seen = [usize::MAX; 9];
        let mut n_seen = 0;
        for dy in -1i64..=1 {
            let ny = cy as i64 + dy;
            let ny = if self.periodic_y {
                ny.rem_euclid(self.ncy as i64)
            } else if ny < 0 || ny >= self.ncy as i64 {
                continue;
            } else {
                ny
            };
            for dx in -1i64..=1 {
                let nx = (cx as i64 + dx).rem_euclid(self.ncx as i64);
                let c = ny as usize * self.ncx + nx as usize;
                if seen[..n_seen].contains(&c) {
                    continue;
                }
                seen[n_seen] = c;
                n_seen += 1;
            }
        }
        (seen, n_seen)
    }
}

/// Refuses a disk with a non-finite position (it could not be binned).
fn check_finite(grains: &Grains) -> Result<(), RebuildError> {
    match grains
        .pos
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        Some(i) => Err(RebuildError::NonFinite(i)),
        None => Ok(()),
    }
}

/// Wraps the grains into the primary box: x ∈ [0, L_x), and y ∈ [−L_y/2,
/// L_y/2) in a periodic box.
fn wrap_grains(grains: &mut Grains, geo: Geometry) {
    let ng = grains.n_grains;
    for p in &mut grains.pos[..ng] {
        p.x -= geo.lx * (p.x / geo.lx).floor();
        if let Some(ly) = geo.ly_period {
            p.y -= ly * (p.y / ly + 0.5).floor();
        }
    }
}

impl NeighborList {
    /// Rebuilds the list around the current positions. Grains and wall disks
    /// are first wrapped into the primary box (x ∈ [0, L_x), and y for a
    /// periodic box), which is the only place positions are wrapped.
    pub fn rebuild(
        &mut self,
        grains: &mut Grains,
        walls: Option<&mut Walls>,
        geo: Geometry,
        skin: f64,
    ) -> Result<(), RebuildError> {
        check_finite(grains)?;
        wrap_grains(grains, geo);
        if let Some(w) = walls {
            self.wrap_walls(grains, w, geo)?;
        }
        let grid = CellGrid::fit(grains, geo, skin);
        self.bin_disks(&grains.pos, &grid);
        self.list_pairs(grains, &grid, geo, skin);
        self.build_gather(grains.len());
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(&grains.pos);
        self.needs_rebuild = false;
        self.rebuilds += 1;
        Ok(())
    }

    /// Wraps the wall rows' disks into x ∈ [0, L_x), writes them into the
    /// disk arrays, records the rows as the list's reference, and refuses a
    /// mobile grain that has left the space between the walls.
    fn wrap_walls(
        &mut self,
        grains: &mut Grains,
        w: &mut Walls,
        geo: Geometry,
    ) -> Result<(), RebuildError> {
        let ng = grains.n_grains;
        let (y_lo, y_hi) = (w.y[0], w.y[1]);
        for k in 0..w.base_x.len() {
            let side = k / w.n_disks;
            let x = w.base_x[k] + w.x_offset[side];
            w.base_x[k] -= geo.lx * (x / geo.lx).floor();
        }
        w.write_disks(&mut grains.pos[ng..], &mut grains.vel[ng..]);
        self.ref_walls = [
            DVec2::new(w.x_offset[0], w.y[0]),
            DVec2::new(w.x_offset[1], w.y[1]),
        ];
        for i in 0..ng {
            let y = grains.pos[i].y;
            if grains.is_mobile(i) && !(y > y_lo && y < y_hi) {
                return Err(RebuildError::Escaped(i, y));
            }
        }
        Ok(())
    }

    /// Bins every disk into its cell: `cell_of` per disk, and the disks of
    /// cell c as `cell_items[cell_start[c]..cell_start[c + 1]]`, ascending
    /// (a counting sort into the buffers kept from the last rebuild).
    fn bin_disks(&mut self, pos: &[DVec2], grid: &CellGrid) {
        let ncell = grid.len();
        self.cell_of.clear();
        self.cell_of.extend(pos.iter().map(|&p| grid.cell_at(p)));
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..ncell]);
        self.cell_items.clear();
        self.cell_items.resize(pos.len(), 0);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.cursor[c as usize];
            self.cell_items[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// Lists the pairs (i, j), i < j, within cutoff plus skin, in (i, j)
    /// order, carrying over the tangential history of each pair the old
    /// list held.
    fn list_pairs(&mut self, grains: &Grains, grid: &CellGrid, geo: Geometry, skin: f64) {
        std::mem::swap(&mut self.pairs, &mut self.old_pairs);
        self.pairs.clear();
        let mut old = 0usize;
        for i in 0..grains.len() {
            self.find_candidates(i, grains, grid, geo, skin);
            self.append_candidates(i, &mut old);
        }
    }

    /// Fills `candidates` with the disks j > i of the cells around i's that
    /// lie within cutoff plus skin of i, each with its periodic image;
    /// pairs of two immobile disks are left out, as a force between them
    /// would move neither.
    fn find_candidates(
        &mut self,
        i: usize,
        grains: &Grains,
        grid: &CellGrid,
        geo: Geometry,
        skin: f64,
    ) {
        let pi = grains.pos[i];
        let di = grains.diameter[i];
        let mobile_i = grains.is_mobile(i);
        self.candidates.clear();
        let (cells, n_cells) = grid.block_around(self.cell_of[i] as usize);
        for &cell in &cells[..n_cells] {
            let items = &self.cell_items
                [self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
            for &j in items {
                let j = j as usize;
                if j <= i || !(mobile_i || grains.is_mobile(j)) {
                    continue;
                }
                let d = pi - grains.pos[j];
                let mut image = DVec2::new(image_along(d.x, geo.lx), 0.0);
                if let Some(ly) = geo.ly_period {
                    image.y = image_along(d.y, ly);
                }
                let rc = 0.5 * (di + grains.diameter[j]) + skin;
                if (d + image).length_squared() < rc * rc {
                    self.candidates.push((j as u32, image));
                }
            }
        }
    }

    /// Appends i's candidates to `pairs` in j order, each with the history
    /// its pair had in `old_pairs` (0 for a new pair). `old` walks
    /// `old_pairs` forward across all i, as both lists are sorted by (i, j).
    fn append_candidates(&mut self, i: usize, old: &mut usize) {
        self.candidates.sort_unstable_by_key(|c| c.0);
        for &(j, image) in &self.candidates {
            let key = (i as u32, j);
            while *old < self.old_pairs.len()
                && (self.old_pairs[*old].i, self.old_pairs[*old].j) < key
            {
                *old += 1;
            }
            let history = match self.old_pairs.get(*old) {
                Some(p) if (p.i, p.j) == key => p.history,
                _ => 0.0,
            };
            self.pairs.push(Pair {
                i: i as u32,
                j,
                image,
                history,
            });
        }
    }

    /// Fills `pair_start`, `j_start` and `j_pairs` from `pairs`.
    pub(crate) fn build_gather(&mut self, n: usize) {
        self.pair_start.clear();
        self.pair_start.resize(n + 1, 0);
        self.j_start.clear();
        self.j_start.resize(n + 1, 0);
        for p in &self.pairs {
            self.pair_start[p.i as usize + 1] += 1;
            self.j_start[p.j as usize + 1] += 1;
        }
        for k in 0..n {
            self.pair_start[k + 1] += self.pair_start[k];
            self.j_start[k + 1] += self.j_start[k];
        }
        self.j_fill.clear();
        self.j_fill.extend_from_slice(&self.j_start[..n]);
        self.j_pairs.clear();
        self.j_pairs.resize(self.pairs.len(), 0);
        for (idx, p) in self.pairs.iter().enumerate() {
            let slot = &mut self.j_fill[p.j as usize];
            self.j_pairs[*slot as usize] = idx as u32;
            *slot += 1;
        }
    }

    /// Largest squared displacement of any disk since the last rebuild
    /// check is done by the integrator; this is the wall part of it.
    pub fn wall_displacement2(&self, walls: &Walls) -> f64 {
        walls.displacement2_from(&self.ref_walls)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::grains::GrainSpec;

    #[test]
    fn gather_tables_list_each_side_in_pair_order() {
        let specs: Vec<GrainSpec> = (0..6)
            .map(|k| GrainSpec::at_rest(DVec2::new(0.8 * k as f64, 0.3 * (k % 2) as f64), 1.0))
            .collect();
        let mut g = Grains::new(&specs, 0, 1.0);
        let mut nl = NeighborList::default();
        nl.rebuild(
            &mut g,
            None,
            Geometry {
                lx: 20.0,
                ly_period: Some(20.0),
            },
            0.3,
        )
        .unwrap();
        assert!(nl.pairs.len() >= 5);
        for k in 0..g.len() {
            let side = |want_j: bool| -> Vec<u32> {
                nl.pairs
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| {
                        if want_j {
                            p.j as usize == k
                        } else {
                            p.i as usize == k
                        }
                    })
                    .map(|(i, _)| i as u32)
                    .collect()
            };
            let js = &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize];
            assert_eq!(js, side(true).as_slice(), "disk {k} j-side");
            let run: Vec<u32> = (nl.pair_start[k]..nl.pair_start[k + 1]).collect();
            assert_eq!(run, side(false), "disk {k} i-side");
        }
    }
}
