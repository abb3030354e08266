//! Cell grid for the Verlet neighbour list (docs/physics.md §9 pitfall 4 for the JKR range).
//!
//! The grid spans the bounding box of the particles at build time; cells are at least the
//! interaction diameter wide, so a pair within range lies in the same or an adjacent cell. The
//! number of cells is capped at a few per particle (the cell is enlarged instead), so a lone
//! particle far away cannot make the grid huge. Particles are then sorted by cell (a stable
//! counting sort), which gives memory locality and a deterministic order.

use super::Vec3;

#[derive(Debug, Default)]
pub(crate) struct CellGrid {
    pub origin: Vec3,
    pub cell: f64,
    pub dims: [usize; 3],
    /// `start[c]..start[c+1]` are the (sorted) particles of cell c.
    pub start: Vec<u32>,
}

impl CellGrid {
    /// Lay out the grid over `pos` with cells at least `min_cell` wide; returns the cell of each
    /// particle in `cell_of`.
    pub fn layout(&mut self, pos: &[Vec3], min_cell: f64, cell_of: &mut Vec<u32>) {
        let n = pos.len();
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in pos {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if n == 0 {
            lo = Vec3::zeros();
            hi = Vec3::zeros();
        }
        let extent = hi - lo;
        let limit = (4 * n + 64) as f64;
        let mut cell = min_cell.max(1e-12);
        let count = |c: f64| -> [usize; 3] {
            let d = |e: f64| ((e / c).floor() as usize).saturating_add(1);
            [d(extent.x), d(extent.y), d(extent.z)]
        };
        let mut dims = count(cell);
        while (dims[0] as f64) * (dims[1] as f64) * (dims[2] as f64) > limit {
            cell *= 1.5;
            dims = count(cell);
        }
        self.origin = lo;
        self.cell = cell;
        self.dims = dims;
        cell_of.clear();
        cell_of.extend(pos.iter().map(|p| self.index(self.coords(*p))));
        let ncell = dims[0] * dims[1] * dims[2];
        self.start.clear();
        self.start.resize(ncell + 1, 0);
        for &c in cell_of.iter() {
            self.start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
    }

    /// A stable permutation sorting particles by cell: `perm[new] = old`.
    pub fn sort_permutation(&self, cell_of: &[u32], perm: &mut Vec<u32>) {
        let mut next: Vec<u32> = self.start[..self.start.len() - 1].to_vec();
        perm.clear();
        perm.resize(cell_of.len(), 0);
        for (old, &c) in cell_of.iter().enumerate() {
            let slot = &mut next[c as usize];
            perm[*slot as usize] = old as u32;
            *slot += 1;
        }
    }

    #[inline]
    pub fn coords(&self, p: Vec3) -> [usize; 3] {
        let r = (p - self.origin) / self.cell;
        [
            (r.x.max(0.0) as usize).min(self.dims[0] - 1),
            (r.y.max(0.0) as usize).min(self.dims[1] - 1),
            (r.z.max(0.0) as usize).min(self.dims[2] - 1),
        ]
    }

    #[inline]
    pub fn index(&self, c: [usize; 3]) -> u32 {
        ((c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]) as u32
    }

    /// Calls `f(cell index)` for the up to 27 cells around `c` (including c), in a fixed order.
    #[inline]
    pub fn for_neighbour_cells(&self, c: [usize; 3], mut f: impl FnMut(usize)) {
        let lo = |k: usize| k.saturating_sub(1);
        let hi = |k: usize, d: usize| (k + 1).min(d - 1);
        for z in lo(c[2])..=hi(c[2], self.dims[2]) {
            for y in lo(c[1])..=hi(c[1], self.dims[1]) {
                for x in lo(c[0])..=hi(c[0], self.dims[0]) {
                    f((z * self.dims[1] + y) * self.dims[0] + x);
                }
            }
        }
    }
}
