//! Verlet neighbour list with contact history (docs/physics.md §0 for the pair
//! orientation, §9 pitfall 4 for the JKR range, pitfall 10 for history across rebuilds).
//!
//! On a rebuild the particles are sorted by cell of a [`CellGrid`] (memory locality, and a
//! deterministic order), and every pair closer than `R_i + R_j + reach` is listed, where
//! `reach = skin + JKR range + bond-formation gap`. The list stays valid until some particle has
//! moved more than skin/2, or a particle and a wall together more than the skin (the test is in
//! [`super::World::step`]), so no contact within range is ever missed in between.
//!
//! Invariants:
//! - A pair (i, j) is oriented by id (`id_i < id_j`), so its history (tangential spring on i,
//!   rolling torque, bond state) keeps its sign across reorderings.
//! - Pairs `0..ngen` are in generation order: sorted by their lower slot (the thread partition
//!   of [`super::forces::Schedule`] relies on it). Bonded pairs that drifted out of reach are kept
//!   after them, ordered by id key.
//! - Wall pairs are grouped by particle slot: those of slot s are `wstart[s]..wstart[s+1]`.
//! - Histories of live contacts (and bonds) are carried over, keyed by ids; all others start new.

use std::collections::HashMap;

use super::contact::ContactHistory;
use super::grid::CellGrid;
use super::state::Particles;
use super::wall::WallSlot;

/// A listed particle pair: storage slots (i has the lower id) and its law index
/// (`mat_i · nmat + mat_j`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairIdx {
    pub i: u32,
    pub j: u32,
    pub law: u32,
}

/// A listed particle–wall pair: particle slot, wall id, law index (`mat_p · nmat + mat_wall`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct WallPair {
    pub p: u32,
    pub w: u32,
    pub law: u32,
}

/// Pair flags: `LIVE` when the pair contributed a force this step, `BONDED` when its history
/// holds a bond, `DIRECT_I`/`DIRECT_J` when that end is summed directly by the thread that
/// evaluates the pair (set by [`super::forces::Schedule::plan`]).
pub(crate) const LIVE: u8 = 1;
pub(crate) const BONDED: u8 = 2;
pub(crate) const DIRECT_I: u8 = 4;
pub(crate) const DIRECT_J: u8 = 8;

/// The pair and wall-pair lists with their histories, and the scratch space of a rebuild.
#[derive(Debug, Default)]
pub(crate) struct PairList {
    pub pairs: Vec<PairIdx>,
    pub hist: Vec<ContactHistory>,
    /// Per pair: the `LIVE`/`BONDED`/`DIRECT_*` bits. Kept apart from the history so that
    /// pairs out of range touch one byte.
    pub flags: Vec<u8>,
    /// Number of pairs found by the grid search (the rest are carried bonds).
    pub ngen: usize,
    pub wpairs: Vec<WallPair>,
    pub whist: Vec<ContactHistory>,
    pub wstart: Vec<u32>,
    grid: CellGrid,
    cell_of: Vec<u32>,
    perm: Vec<u32>,
    carry: HashMap<(u32, u32), ContactHistory>,
    wcarry: HashMap<(u32, u32), ContactHistory>,
}

impl PairList {
    pub fn new() -> PairList {
        PairList {
            wstart: vec![0],
            ..Default::default()
        }
    }

    /// Rebuild: park live histories by id, sort `particles` by cell, list the pairs within
    /// `reach` beyond touching and the wall pairs within `reach` of an active wall, and hand the
    /// histories back. Resets the walls' travelled distance.
    pub fn rebuild(
        &mut self,
        particles: &mut Particles,
        walls: &mut [WallSlot],
        nmat: usize,
        reach: f64,
    ) {
        // 1. Park live histories under their id key.
        let id_of = &particles.id_of;
        self.carry.clear();
        for (pr, h) in self.pairs.iter().zip(self.hist.drain(..)) {
            if h.active || h.bond.is_some() {
                self.carry
                    .insert((id_of[pr.i as usize], id_of[pr.j as usize]), h);
            }
        }
        self.wcarry.clear();
        for (wp, h) in self.wpairs.iter().zip(self.whist.drain(..)) {
            if h.active {
                self.wcarry.insert((id_of[wp.p as usize], wp.w), h);
            }
        }
        // 2. Sort particles by cell.
        let r_max = particles.max_radius();
        self.grid
            .layout(&particles.pos, 2.0 * r_max + reach, &mut self.cell_of);
        self.grid.sort_permutation(&self.cell_of, &mut self.perm);
        particles.permute(&self.perm);
        // 3. Pairs within reach, oriented by id.
        self.pairs.clear();
        let n = particles.len();
        let (pos, radius, mat, id_of) = (
            &particles.pos,
            &particles.radius,
            &particles.mat,
            &particles.id_of,
        );
        let grid = &self.grid;
        let pairs = &mut self.pairs;
        for i in 0..n {
            let c = grid.coords(pos[i]);
            let (pi, ri) = (pos[i], radius[i]);
            grid.for_neighbour_cells(c, |cell| {
                let (a, b) = (grid.start[cell] as usize, grid.start[cell + 1] as usize);
                for j in a.max(i + 1)..b {
                    let cut = ri + radius[j] + reach;
                    if (pi - pos[j]).norm_squared() < cut * cut {
                        let (x, y) = if id_of[i] < id_of[j] { (i, j) } else { (j, i) };
                        pairs.push(PairIdx {
                            i: x as u32,
                            j: y as u32,
                            law: (mat[x] as usize * nmat + mat[y] as usize) as u32,
                        });
                    }
                }
            });
        }
        self.hist.clear();
        for pr in &self.pairs {
            let key = (id_of[pr.i as usize], id_of[pr.j as usize]);
            self.hist.push(self.carry.remove(&key).unwrap_or_default());
        }
        self.ngen = self.pairs.len();
        // 4. Bonded pairs out of reach are kept, in a fixed order.
        let mut left: Vec<((u32, u32), ContactHistory)> = self
            .carry
            .drain()
            .filter(|(_, h)| h.bond.is_some())
            .collect();
        left.sort_by_key(|(k, _)| *k);
        for ((a, b), mut h) in left {
            let (i, j) = (particles.slot_of[a as usize], particles.slot_of[b as usize]);
            h.end();
            self.pairs.push(PairIdx {
                i,
                j,
                law: (mat[i as usize] as usize * nmat + mat[j as usize] as usize) as u32,
            });
            self.hist.push(h);
        }
        self.flags.clear();
        self.flags.extend(self.hist.iter().map(|h| {
            (if h.bond.is_some() { BONDED } else { 0 }) | if h.active { LIVE } else { 0 }
        }));
        // 5. Wall pairs, grouped by particle.
        self.wpairs.clear();
        self.whist.clear();
        self.wstart.clear();
        self.wstart.push(0);
        for s in 0..n {
            for (w, slot) in walls.iter().enumerate() {
                if !slot.active {
                    continue;
                }
                let (_, dist) = slot.geom.nearest(pos[s]);
                if radius[s] - dist > -reach {
                    self.wpairs.push(WallPair {
                        p: s as u32,
                        w: w as u32,
                        law: (mat[s] as usize * nmat + slot.wall.material) as u32,
                    });
                    self.whist.push(
                        self.wcarry
                            .remove(&(id_of[s], w as u32))
                            .unwrap_or_default(),
                    );
                }
            }
            self.wstart.push(self.wpairs.len() as u32);
        }
        for w in walls.iter_mut() {
            w.moved_m = 0.0;
        }
    }

    /// Live particle–particle contacts (including JKR contacts in the attractive gap).
    pub fn pair_contacts(&self) -> usize {
        self.hist.iter().filter(|h| h.active).count()
    }

    pub fn wall_contacts(&self) -> usize {
        self.whist.iter().filter(|h| h.active).count()
    }
}

/// Largest particle displacement since the last rebuild is `max_disp`, the walls' largest travel
/// `max_wall`: rebuild when a particle may have closed half the skin towards another particle,
/// or a particle and a wall together the whole skin.
#[inline]
pub(crate) fn needs_rebuild(max_disp: f64, max_wall: f64, skin: f64) -> bool {
    max_disp > 0.5 * skin || max_disp + max_wall > skin
}
