//! Force evaluation over the pair list: the pair kernel (geometry → [`contact::evaluate`] →
//! bond, docs/physics.md §1–§4), the wall kernel (§1.5), their thread-parallel schedule, and the wall
//! reactions.
//!
//! Determinism: the sum of the contributions to one particle is formed in a
//! fixed order — its pairs in pair order, then its walls in wall-pair order — whatever the thread
//! count, so the results are bit-identical for every thread count, not just for a given one.
//! [`Schedule::plan`] splits the particles into slot ranges, one per thread (z-slabs after the cell
//! sort); a thread evaluates the pairs whose lower slot it owns and sums the ends it owns
//! directly. Particles touched by a pair of another thread ("boundary" particles) have all their
//! contributions buffered and summed afterwards, in the same order.

use rayon::prelude::*;

use super::Vec3;
use super::bond::{self, PairKinematics};
use super::combine;
use super::contact::{self, ContactHistory, Geometry, PairLaw};
use super::neighbour::{BONDED, DIRECT_I, DIRECT_J, LIVE, PairIdx, PairList, WallPair};
use super::pair_batch::{self, Bodies};
use super::simd;
use super::state::Particles;
use super::wall::WallSlot;

/// Pairs range-tested per block before the in-range ones are evaluated (`compute`).
const RANGE_BLOCK: usize = 128;

/// One pair's contribution: force on i (j gets −force) and the torques on i and j.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PairOut {
    force: Vec3,
    torque_i: Vec3,
    torque_j: Vec3,
}

/// One wall pair's contribution: force and torque on the particle, the pure couple (for the
/// wall's torque) and the contact point.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct WallOut {
    force: Vec3,
    torque: Vec3,
    couple: Vec3,
    point: Vec3,
}

/// The thread partition, fixed at each rebuild and physics-neutral: it depends only on the
/// pair list and the thread count.
#[derive(Debug)]
pub(crate) struct Schedule {
    /// Thread t owns slots `bounds[t]..bounds[t+1]` and evaluates pairs `pbounds[t]..pbounds[t+1]`.
    bounds: Vec<usize>,
    pbounds: Vec<usize>,
    /// Slot ranges of the boundary reduction fused with the final kick (`reduce_boundary`):
    /// split on their own cost, because every boundary particle lies in a range above the first
    /// (the first thread's pairs reach up, never down), so splitting them at `bounds` left the
    /// last thread all the reduction (~14 µs of a ~45 µs phase on the 10k bed).
    kbounds: Vec<usize>,
    /// Slots whose contributions are summed by the boundary reduction (`bnd`), with their
    /// incident pairs (pair index << 1 | side, in pair order) in `binc[binc_start[b]..]`.
    boundary: Vec<bool>,
    bnd: Vec<u32>,
    binc_start: Vec<u32>,
    binc: Vec<u32>,
    /// Buffered contributions (only the entries of pairs with a boundary end are read).
    out: Vec<PairOut>,
    wout: Vec<WallOut>,
    /// Whether some listed pair has a law of `pair_batch` (found at the first force evaluation
    /// after a rebuild).
    batched: Option<bool>,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule {
            bounds: vec![0, 0],
            pbounds: vec![0, 0],
            kbounds: vec![0, 0],
            boundary: vec![],
            bnd: vec![],
            binc_start: vec![0],
            binc: vec![],
            out: vec![],
            wout: vec![],
            batched: None,
        }
    }
}

/// One thread's share of a force evaluation: a slot range of the particles (`lo..lo+len`) and
/// the pair and wall-pair ranges it evaluates.
struct Task<'a> {
    lo: usize,
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    pairs: &'a [PairIdx],
    hist: &'a mut [ContactHistory],
    flags: &'a mut [u8],
    out: &'a mut [PairOut],
    wpairs: &'a [WallPair],
    whist: &'a mut [ContactHistory],
    wout: &'a mut [WallOut],
}

impl Schedule {
    /// Thread t owns slots `bounds()[t]..bounds()[t+1]`.
    pub fn bounds(&self) -> &[usize] {
        &self.bounds
    }

    /// Thread t sums the boundary particles among slots `kick_bounds()[t]..kick_bounds()[t+1]`
    /// and kicks that range (any split gives the same bits: each particle's sum and kick are
    /// the same arithmetic whichever thread does them).
    pub fn kick_bounds(&self) -> &[usize] {
        &self.kbounds
    }

    /// Split the work among `threads` threads after a rebuild of `list` over `n` particles.
    /// Thread t owns the slots `bounds[t]..bounds[t+1]` (chosen to balance pairs + wall pairs +
    /// particles) and evaluates the pairs whose lower slot it owns (the carried bonded pairs after
    /// `ngen` go to the last thread). A particle touched by a pair evaluated by another thread is a
    /// boundary particle: all its contributions are buffered and summed afterwards in pair order,
    /// then its walls, which is exactly the order in which a serial pass sums every other
    /// particle. So the result is the same for every thread count.
    pub fn plan(&mut self, list: &mut PairList, n: usize, threads: usize) {
        let ngen = list.ngen;
        let nt = threads.max(1).min(n.max(1));
        let mut work = vec![1u64; n];
        for pr in &list.pairs[..ngen] {
            work[pr.i.min(pr.j) as usize] += 2;
        }
        for (s, w) in work.iter_mut().enumerate() {
            *w += 2 * (list.wstart[s + 1] - list.wstart[s]) as u64;
        }
        let total: u64 = work.iter().sum();
        self.bounds.clear();
        self.bounds.push(0);
        let mut acc = 0u64;
        let mut t = 1;
        for (s, &w) in work.iter().enumerate() {
            while t < nt && acc * nt as u64 >= t as u64 * total {
                self.bounds.push(s);
                t += 1;
            }
            acc += w;
        }
        while self.bounds.len() < nt {
            self.bounds.push(n);
        }
        self.bounds.push(n);
        let bounds = &self.bounds;
        let owner = |s: u32| -> usize { bounds.partition_point(|&b| b <= s as usize) - 1 };
        self.pbounds.clear();
        for t in 0..nt {
            let b = self.bounds[t];
            self.pbounds
                .push(list.pairs[..ngen].partition_point(|pr| (pr.i.min(pr.j) as usize) < b));
        }
        self.pbounds.push(list.pairs.len());
        // Which thread evaluates pair k; mark the ends it does not own.
        self.boundary.clear();
        self.boundary.resize(n, false);
        for t in 0..nt {
            for pr in &list.pairs[self.pbounds[t]..self.pbounds[t + 1]] {
                for s in [pr.i, pr.j] {
                    if owner(s) != t {
                        self.boundary[s as usize] = true;
                    }
                }
            }
        }
        for (k, pr) in list.pairs.iter().enumerate() {
            let mut f = list.flags[k] & !(DIRECT_I | DIRECT_J);
            if !self.boundary[pr.i as usize] {
                f |= DIRECT_I;
            }
            if !self.boundary[pr.j as usize] {
                f |= DIRECT_J;
            }
            list.flags[k] = f;
        }
        // Incidence lists of the boundary particles, in pair order.
        self.bnd.clear();
        let mut index = vec![u32::MAX; n];
        for (s, &b) in self.boundary.iter().enumerate() {
            if b {
                index[s] = self.bnd.len() as u32;
                self.bnd.push(s as u32);
            }
        }
        self.binc_start.clear();
        self.binc_start.resize(self.bnd.len() + 1, 0);
        for pr in &list.pairs {
            for s in [pr.i, pr.j] {
                if self.boundary[s as usize] {
                    self.binc_start[index[s as usize] as usize + 1] += 1;
                }
            }
        }
        self.plan_kick(n, nt, &index);
        for b in 0..self.bnd.len() {
            self.binc_start[b + 1] += self.binc_start[b];
        }
        self.binc.clear();
        self.binc
            .resize(self.binc_start[self.bnd.len()] as usize, 0);
        let mut next: Vec<u32> = self.binc_start[..self.bnd.len()].to_vec();
        for (k, pr) in list.pairs.iter().enumerate() {
            for (s, side) in [(pr.i, 0u32), (pr.j, 1u32)] {
                if self.boundary[s as usize] {
                    let slot = &mut next[index[s as usize] as usize];
                    self.binc[*slot as usize] = ((k as u32) << 1) | side;
                    *slot += 1;
                }
            }
        }
        self.out.clear();
        self.out.resize(list.pairs.len(), PairOut::default());
        self.wout.clear();
        self.wout.resize(list.wpairs.len(), WallOut::default());
        self.batched = None;
    }
}

impl Schedule {
    /// `kbounds` for `nt` threads over `n` slots, balancing the cost of the final kick per
    /// particle against that of the boundary reduction per incident pair (weights 5 : 3, from
    /// the measured ~6.5 ns per kicked particle and ~3.9 ns per summed pair contribution).
    /// `index` maps a slot to its boundary number; `binc_start[b + 1]` still holds the count
    /// of boundary particle b's pairs (called before the prefix sum).
    fn plan_kick(&mut self, n: usize, nt: usize, index: &[u32]) {
        const KICK: u64 = 5;
        const PAIR: u64 = 3;
        let cost = |s: usize| -> u64 {
            KICK + match index[s] {
                u32::MAX => 0,
                b => PAIR * u64::from(self.binc_start[b as usize + 1]),
            }
        };
        let total: u64 = (0..n).map(cost).sum();
        let mut kb = vec![0];
        let mut acc = 0u64;
        let mut t = 1;
        for s in 0..n {
            while t < nt && acc * nt as u64 >= t as u64 * total {
                kb.push(s);
                t += 1;
            }
            acc += cost(s);
        }
        while kb.len() < nt {
            kb.push(n);
        }
        kb.push(n);
        self.kbounds = kb;
    }
}

/// What one force evaluation needs besides the state it writes.
pub(crate) struct ForceContext<'a> {
    pub laws: &'a [PairLaw],
    pub dt: f64,
    /// Extra range beyond touching of the cohesive laws (JKR, §3.1).
    pub range_extra: f64,
    pub pool: Option<&'a rayon::ThreadPool>,
}

/// Whether [`compute`] sums the boundary particles itself (`Now`), or leaves that to the caller
/// (`Later`: [`reduce_boundary`] per thread range, fused with the integrator's final kick so that
/// the 2-thread path has no serial reduction).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reduce {
    Now,
    Later,
}

/// Evaluate every listed pair and wall pair: writes `particles.force`/`torque` (of the boundary
/// particles only with [`Reduce::Now`]), the walls' reactions, and advances the contact
/// histories by `dt`. A bond that broke leaves `bond_broken` set in its history for the caller
/// to collect.
pub(crate) fn compute(
    ctx: &ForceContext<'_>,
    particles: &mut Particles,
    list: &mut PairList,
    walls: &mut [WallSlot],
    sched: &mut Schedule,
    reduce: Reduce,
) {
    let dt = ctx.dt;
    // The same quotient every contact would compute (so no bit changes), taken once.
    let inv_dt = 1.0 / dt;
    let laws = ctx.laws;
    // Re-sliced to one length so that the optimiser can drop the bounds checks.
    let np = particles.len();
    let (pos, vel, omega, radius, mass, inertia, roll) = (
        &particles.pos[..np],
        &particles.vel[..np],
        &particles.omega[..np],
        &particles.radius[..np],
        &particles.mass[..np],
        &particles.inertia[..np],
        &particles.roll[..np],
    );
    let id_of = &particles.id_of;
    let reach = ctx.range_extra;
    let bodies = Bodies {
        pos,
        vel,
        omega,
        radius,
        mass,
        inertia,
        roll,
    };
    let batch: Vec<bool> = laws.iter().map(pair_batch::batchable).collect();
    let any_batch = *sched
        .batched
        .get_or_insert_with(|| list.pairs.iter().any(|p| batch[p.law as usize]));
    // One pair: its force and torques, or `None` when it contributes nothing this step. With
    // `test`, the range test (out of range and not bonded: the history ends, once) is made here
    // (in the plain loop: the split test was measured slower on the JKR bed); without, the pair
    // is known to be in range.
    let pair_kernel =
        |pr: &PairIdx, h: &mut ContactHistory, flag: &mut u8, test: bool| -> Option<PairOut> {
            let (i, j) = (pr.i as usize, pr.j as usize);
            if test && (i >= np || j >= np) {
                return None;
            }
            let d = pos[i] - pos[j];
            let dist2 = d.norm_squared();
            let (ri, rj) = (radius[i], radius[j]);
            let rsum = ri + rj;
            let cut = rsum + reach;
            if test && dist2 >= cut * cut && *flag & BONDED == 0 {
                if *flag & LIVE != 0 {
                    h.end();
                    *flag &= !LIVE;
                }
                return None;
            }
            let law = &laws[pr.law as usize];
            let dist = dist2.sqrt();
            let n = d * (1.0 / dist);
            let delta = rsum - dist;
            let (mi, mj) = (mass[i], mass[j]);
            let g = Geometry {
                n,
                delta,
                r_star: combine::effective(ri, rj),
                m_star: combine::effective(mi, mj),
                l_i: ri - 0.5 * delta,
                l_j: rj - 0.5 * delta,
                v_rel: vel[i] - vel[j],
                omega_i: omega[i],
                omega_j: omega[j],
                inertia_i: inertia[i],
                inertia_j: inertia[j],
                roll_i: roll[i],
                roll_j: roll[j],
            };
            let cf = contact::evaluate(law, &g, h, dt, inv_dt);
            let mut live = cf.is_some();
            let cf = cf.unwrap_or_default();
            let mut o = PairOut {
                force: cf.force,
                torque_i: cf.torque_i,
                torque_j: cf.torque_j,
            };
            if let (Some(state), Some(params)) = (h.bond.as_mut(), law.bond.as_ref()) {
                let kin = PairKinematics {
                    normal: n,
                    distance_m: dist,
                    radius_i_m: ri,
                    radius_j_m: rj,
                    velocity_i_m_s: vel[i],
                    velocity_j_m_s: vel[j],
                    angular_velocity_i_rad_s: omega[i],
                    angular_velocity_j_rad_s: omega[j],
                    mass_i_kg: mi,
                    mass_j_kg: mj,
                    id_i: id_of[i] as usize,
                    id_j: id_of[j] as usize,
                };
                let b = bond::apply(params, state, &kin, dt);
                o.force += b.force_i;
                o.torque_i += b.torque_i;
                o.torque_j += b.torque_j;
                live = true;
                if b.broken {
                    h.bond = None;
                    h.bond_broken = true;
                }
            }
            *flag = (*flag & (DIRECT_I | DIRECT_J))
                | if live { LIVE } else { 0 }
                | if h.bond.is_some() { BONDED } else { 0 };
            live.then_some(o)
        };
    let walls_ro: &[WallSlot] = walls;
    let wall_kernel = |wp: &WallPair, h: &mut ContactHistory| -> WallOut {
        let s = wp.p as usize;
        let slot = &walls_ro[wp.w as usize];
        let law = &laws[wp.law as usize];
        let (n, dist) = slot.geom.nearest(pos[s]);
        let r = radius[s];
        let delta = r - dist;
        let l_i = r - 0.5 * delta;
        let g = Geometry {
            n,
            delta,
            r_star: r,
            m_star: mass[s],
            l_i,
            l_j: 0.0,
            v_rel: vel[s] - slot.wall.velocity_m_s,
            omega_i: omega[s],
            omega_j: Vec3::zeros(),
            inertia_i: inertia[s],
            inertia_j: f64::INFINITY,
            roll_i: roll[s],
            roll_j: f64::INFINITY,
        };
        match contact::evaluate(law, &g, h, dt, inv_dt) {
            Some(cf) => WallOut {
                force: cf.force,
                torque: cf.torque_i,
                couple: cf.couple_i,
                point: pos[s] - l_i * n,
            },
            None => WallOut::default(),
        }
    };
    let boundary = &sched.boundary;
    // Shared by both task loops below: clear a task's particle loads, and add its wall contacts
    // (boundary particles get theirs in the reduction).
    let zero_loads = |t: &mut Task<'_>| {
        for (f, q) in t.force.iter_mut().zip(t.torque.iter_mut()) {
            *f = Vec3::zeros();
            *q = Vec3::zeros();
        }
    };
    let wall_loads = |t: &mut Task<'_>| {
        let lo = t.lo;
        for ((wp, h), o) in t
            .wpairs
            .iter()
            .zip(t.whist.iter_mut())
            .zip(t.wout.iter_mut())
        {
            *o = wall_kernel(wp, h);
            let s = wp.p as usize;
            if h.active && !boundary[s] {
                t.force[s - lo] += o.force;
                t.torque[s - lo] += o.torque;
            }
        }
    };
    // One thread's share: the pairs whose lower slot it owns, then the wall pairs of its
    // particles. Ends it owns that are not boundary particles are summed directly, in pair
    // order then wall order, exactly the order a serial pass uses; everything else goes
    // through the buffers and the boundary reduction below.
    let run_task = |mut t: Task<'_>| {
        let lo = t.lo;
        zero_loads(&mut t);
        let (force, torque) = (&mut *t.force, &mut *t.torque);
        // Macros rather than closures: each expands in place, so a result is summed from
        // registers (a call made it round-trip through the stack, a store-forwarding stall).
        macro_rules! add {
            ($pr:expr, $fl:expr, $o:expr, $po:expr) => {{
                let (pr, po): (&PairIdx, PairOut) = ($pr, $po);
                let direct = $fl & (DIRECT_I | DIRECT_J);
                if direct & DIRECT_I != 0 {
                    let k = pr.i as usize - lo;
                    force[k] += po.force;
                    torque[k] += po.torque_i;
                }
                if direct & DIRECT_J != 0 {
                    let k = pr.j as usize - lo;
                    force[k] -= po.force;
                    torque[k] += po.torque_j;
                }
                if direct != DIRECT_I | DIRECT_J {
                    *$o = po;
                }
            }};
        }
        let (pairs, hist, flags, out) = (t.pairs, &mut *t.hist, &mut *t.flags, &mut *t.out);
        macro_rules! scalar {
            ($k:expr) => {{
                let k: usize = $k;
                if let Some(po) = pair_kernel(&pairs[k], &mut hist[k], &mut flags[k], false) {
                    add!(&pairs[k], flags[k], &mut out[k], po);
                }
            }};
        }
        // The range test runs first over a block of pairs, without a branch on its outcome:
        // in the cell order whether a listed pair is in range is close to random, so a branch
        // on it was mispredicted for a large share of the pairs (a profile put ~14 % of the
        // step on that test). The block's in-range pairs, in pair order, are evaluated next.
        // Batchable ones go two at a time; a lone one waits in `pending` for a partner of the
        // same law. Results are summed in pair order all the same (the evaluation of a pair
        // reads no force), so nothing changes but the speed.
        let mut keep = [0u32; RANGE_BLOCK];
        let mut pending: Option<usize> = None;
        for base in (0..pairs.len()).step_by(RANGE_BLOCK) {
            let end = (base + RANGE_BLOCK).min(pairs.len());
            let mut m = 0;
            for k in base..end {
                let pr = &pairs[k];
                let (i, j) = (pr.i as usize, pr.j as usize);
                if i >= np || j >= np {
                    continue;
                }
                // The range test of `pair_kernel`, the same operations.
                let d = pos[i] - pos[j];
                let dist2 = d.norm_squared();
                let cut = radius[i] + radius[j] + reach;
                let fl = flags[k];
                let gone = (dist2 >= cut * cut) & (fl & BONDED == 0);
                keep[m] = k as u32;
                m += usize::from(!gone);
                if gone & (fl & LIVE != 0) {
                    hist[k].end();
                    flags[k] = fl & !LIVE;
                }
            }
            for &k in &keep[..m] {
                simd::prefetch(&hist[k as usize]);
            }
            for &k in &keep[..m] {
                let k = k as usize;
                let pr = &pairs[k];
                if !batch[pr.law as usize] || flags[k] & BONDED != 0 || hist[k].bond.is_some() {
                    if let Some(p) = pending.take() {
                        scalar!(p);
                    }
                    scalar!(k);
                    continue;
                }
                match pending.take() {
                    Some(p) if pairs[p].law == pr.law => {
                        let pp = &pairs[p];
                        let ij = [
                            (pp.i as usize, pp.j as usize),
                            (pr.i as usize, pr.j as usize),
                        ];
                        let law = &laws[pr.law as usize];
                        let (below, from) = hist.split_at_mut(k);
                        let hs = [&mut below[p], &mut from[0]];
                        let [ra, rb] = pair_batch::eval2(law, &bodies, ij, hs, dt, inv_dt);
                        macro_rules! lane {
                            ($k:expr, $r:expr) => {{
                                let k: usize = $k;
                                let f = (flags[k] & (DIRECT_I | DIRECT_J))
                                    | if $r.is_some() { LIVE } else { 0 };
                                flags[k] = f;
                                if let Some((force, torque_i, torque_j)) = $r {
                                    let po = PairOut {
                                        force,
                                        torque_i,
                                        torque_j,
                                    };
                                    add!(&pairs[k], f, &mut out[k], po);
                                }
                            }};
                        }
                        lane!(p, ra);
                        lane!(k, rb);
                    }
                    other => {
                        if let Some(p) = other {
                            scalar!(p);
                        }
                        pending = Some(k);
                    }
                }
            }
        }
        if let Some(p) = pending.take() {
            scalar!(p);
        }
        wall_loads(&mut t);
    };
    // No batchable pair (a JKR bed, say): the plain loop, in a function of its own; sharing one
    // with the batched loop made the JKR bed's pair loop slower.
    let run_plain = |mut t: Task<'_>| {
        let lo = t.lo;
        zero_loads(&mut t);
        for (((pr, h), fl), o) in t
            .pairs
            .iter()
            .zip(t.hist.iter_mut())
            .zip(t.flags.iter_mut())
            .zip(t.out.iter_mut())
        {
            let Some(po) = pair_kernel(pr, h, fl, true) else {
                continue;
            };
            let direct = *fl & (DIRECT_I | DIRECT_J);
            if direct & DIRECT_I != 0 {
                let k = pr.i as usize - lo;
                t.force[k] += po.force;
                t.torque[k] += po.torque_i;
            }
            if direct & DIRECT_J != 0 {
                let k = pr.j as usize - lo;
                t.force[k] -= po.force;
                t.torque[k] += po.torque_j;
            }
            if direct != DIRECT_I | DIRECT_J {
                *o = po;
            }
        }
        wall_loads(&mut t);
    };
    {
        let nt = sched.bounds.len() - 1;
        let mut tasks: Vec<Task<'_>> = Vec::with_capacity(nt);
        let (mut force, mut torque) = (&mut particles.force[..], &mut particles.torque[..]);
        let (mut pairs, mut hist, mut flags, mut out) = (
            &list.pairs[..],
            &mut list.hist[..],
            &mut list.flags[..],
            &mut sched.out[..],
        );
        let (mut wpairs, mut whist, mut wout) =
            (&list.wpairs[..], &mut list.whist[..], &mut sched.wout[..]);
        for t in 0..nt {
            let ns = sched.bounds[t + 1] - sched.bounds[t];
            let npr = sched.pbounds[t + 1] - sched.pbounds[t];
            let nw = (list.wstart[sched.bounds[t + 1]] - list.wstart[sched.bounds[t]]) as usize;
            let (f, fr) = std::mem::take(&mut force).split_at_mut(ns);
            let (q, qr) = std::mem::take(&mut torque).split_at_mut(ns);
            let (p, pr) = pairs.split_at(npr);
            let (h, hr) = std::mem::take(&mut hist).split_at_mut(npr);
            let (fl, flr) = std::mem::take(&mut flags).split_at_mut(npr);
            let (o, or) = std::mem::take(&mut out).split_at_mut(npr);
            let (wp, wpr) = wpairs.split_at(nw);
            let (wh, whr) = std::mem::take(&mut whist).split_at_mut(nw);
            let (wo, wor) = std::mem::take(&mut wout).split_at_mut(nw);
            (force, torque, pairs, hist, flags, out, wpairs, whist, wout) =
                (fr, qr, pr, hr, flr, or, wpr, whr, wor);
            tasks.push(Task {
                lo: sched.bounds[t],
                force: f,
                torque: q,
                pairs: p,
                hist: h,
                flags: fl,
                out: o,
                wpairs: wp,
                whist: wh,
                wout: wo,
            });
        }
        match (ctx.pool, any_batch) {
            (Some(pool), true) if nt > 1 => {
                pool.install(|| tasks.into_par_iter().for_each(run_task))
            }
            (Some(pool), false) if nt > 1 => {
                pool.install(|| tasks.into_par_iter().for_each(run_plain))
            }
            (_, true) => tasks.into_iter().for_each(run_task),
            (_, false) => tasks.into_iter().for_each(run_plain),
        }
    }
    if reduce == Reduce::Now {
        let n = particles.len();
        reduce_boundary(
            sched,
            list,
            0,
            &mut particles.force[..n],
            &mut particles.torque[..n],
        );
    }
    // Wall reactions (§1.5): minus the force on the particles, torque about the wall's reference.
    for w in walls.iter_mut() {
        w.force = Vec3::zeros();
        w.torque = Vec3::zeros();
    }
    for (wp, o) in list.wpairs.iter().zip(&sched.wout) {
        let w = &mut walls[wp.w as usize];
        let r = o.point - w.geom.reference();
        w.force -= o.force;
        w.torque += r.cross(&(-o.force)) - o.couple;
    }
}

/// Sum the buffered contributions of the boundary particles among slots `lo..lo + force.len()`
/// (`force`, `torque` are that range): their pairs in pair order, then their walls — the order a
/// serial pass sums every other particle in, so the result does not depend on the threads.
pub(crate) fn reduce_boundary(
    sched: &Schedule,
    list: &PairList,
    lo: usize,
    force: &mut [Vec3],
    torque: &mut [Vec3],
) {
    let hi = lo + force.len();
    let first = sched.bnd.partition_point(|&s| (s as usize) < lo);
    let last = sched.bnd.partition_point(|&s| (s as usize) < hi);
    for b in first..last {
        let s = sched.bnd[b] as usize;
        let mut fs = Vec3::zeros();
        let mut ts = Vec3::zeros();
        for &e in &sched.binc[sched.binc_start[b] as usize..sched.binc_start[b + 1] as usize] {
            let k = (e >> 1) as usize;
            if list.flags[k] & LIVE == 0 {
                continue;
            }
            let o = &sched.out[k];
            if e & 1 == 0 {
                fs += o.force;
                ts += o.torque_i;
            } else {
                fs -= o.force;
                ts += o.torque_j;
            }
        }
        for m in list.wstart[s] as usize..list.wstart[s + 1] as usize {
            if list.whist[m].active {
                fs += sched.wout[m].force;
                ts += sched.wout[m].torque;
            }
        }
        force[s - lo] = fs;
        torque[s - lo] = ts;
    }
}
