//! Broadphase: candidate collider pairs, box queries and ray candidates from an `obvhs` BVH.
//!
//! This module owns [`BroadPhase`], a binary BVH with one leaf per collider *proxy*. Proxies
//! are dense ids `0..n` chosen by the caller at every [`update`](BroadPhase::update) (the
//! index of the box in the slice it passes). The tree stores an *enlarged* box per proxy so
//! that a refit only touches the proxies whose tight box left their enlarged one; every
//! answer ([`find_pairs`](BroadPhase::find_pairs), [`query_aabb`](BroadPhase::query_aabb),
//! [`ray_cast`](BroadPhase::ray_cast)) is then filtered exactly against the *tight* boxes of
//! the last update. That filter is what makes the output a function of the input boxes
//! alone, not of the tree's history (rebuilt or refitted, restored from a snapshot or not),
//! so results are bit-identical however the tree got where it is.
//!
//! Unbounded colliders (planes) must not be given to the broadphase: their box would cover
//! the whole tree and pair with everything. The caller keeps them in a separate list and
//! tests them against every body itself.
//!
//! The module also holds the small tree traversals that [`TriMesh`](crate::TriMesh) reuses
//! for its own triangle BVH.

use std::fmt;

use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb as BvhAabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};

use crate::shape::Aabb;

/// How [`BroadPhase::update`] brings the tree up to date with the new boxes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum UpdateStrategy {
    /// Rebuild the tree from scratch (PLOC) over the tight boxes at every update. No
    /// enlargement is needed since nothing is kept between steps.
    Rebuild,
    /// Keep the tree and refit it: only proxies whose tight box left their enlarged box get a
    /// new enlarged box, then the inner boxes are recomputed bottom-up. The tree is rebuilt
    /// when the proxy count or the set of valid proxies changes, every
    /// [`rebuild_interval`](BroadPhaseSettings::rebuild_interval) updates, or when the
    /// tree's cost grew past [`max_cost_growth`](BroadPhaseSettings::max_cost_growth).
    #[default]
    Refit,
}

/// Tuning of a [`BroadPhase`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BroadPhaseSettings {
    /// Slack added on every side of a proxy's tight box when it is (re-)enlarged (m).
    /// Negative or non-finite values count as 0.
    pub margin: f32,
    /// How many updates of the proxy's last displacement are added on the side it moves
    /// towards when it is re-enlarged, so fast bodies leave their box less often (steps).
    /// Negative or non-finite values count as 0.
    pub velocity_lookahead: f32,
    /// With [`UpdateStrategy::Refit`], rebuild after this many updates (0: never for age).
    pub rebuild_interval: u32,
    /// With [`UpdateStrategy::Refit`], rebuild when the tree's cost (summed surface area of
    /// its inner boxes) exceeds this multiple of its cost right after the last rebuild.
    pub max_cost_growth: f32,
}

impl Default for BroadPhaseSettings {
    /// No enlargement, rebuild every 60 updates or at 30 % cost growth: the fastest
    /// configuration measured in `benches/broadphase.rs` (a refit sweeps every inner node
    /// anyway, so enlarged leaves save little work and their looser boxes slow the pair
    /// search more than that).
    fn default() -> Self {
        Self {
            margin: 0.0,
            velocity_lookahead: 0.0,
            rebuild_interval: 60,
            max_cost_growth: 1.3,
        }
    }
}

/// Counters since the broadphase was created (for tests, benches and diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BroadPhaseStats {
    /// Updates seen.
    pub updates: u64,
    /// Full rebuilds of the tree.
    pub rebuilds: u64,
    /// Updates answered by a refit.
    pub refits: u64,
    /// Proxies whose enlarged box had to be recomputed during refits.
    pub reenlarged: u64,
}

/// Marks a proxy that is not in the tree (its box was not finite or inverted).
const NOT_IN_TREE: u32 = u32::MAX;

/// A BVH of enlarged collider boxes, one leaf per proxy.
///
/// ```
/// use marionette_physics::broadphase::{BroadPhase, BroadPhaseSettings, UpdateStrategy};
/// use marionette_physics::{Aabb, glam::Vec3};
/// let boxes = [
///     Aabb::new(Vec3::ZERO, Vec3::ONE),
///     Aabb::new(Vec3::splat(0.5), Vec3::splat(1.5)),
///     Aabb::new(Vec3::splat(5.0), Vec3::splat(6.0)),
/// ];
/// let mut bp = BroadPhase::new(BroadPhaseSettings::default());
/// bp.update(&boxes, UpdateStrategy::Refit);
/// let mut pairs = Vec::new();
/// bp.find_pairs(&mut pairs);
/// assert_eq!(pairs, vec![(0, 1)]);
/// ```
#[derive(Clone)]
pub struct BroadPhase {
    settings: BroadPhaseSettings,
    bvh: Bvh2,
    builder: PlocBuilder,
    /// Tight box of each proxy from the last update; an empty box when it is not in the tree.
    tight: Vec<BvhAabb>,
    /// Enlarged box of each proxy (what the leaves hold under `Refit`).
    fat: Vec<BvhAabb>,
    /// Proxy -> slot of the last build (`NOT_IN_TREE` if left out).
    slot_of_proxy: Vec<u32>,
    /// Slot of the last build -> proxy.
    proxy_of_slot: Vec<u32>,
    /// Scratch: the boxes handed to the builder, in slot order.
    build_boxes: Vec<BvhAabb>,
    /// Strategy the current tree was built for; `None` forces a rebuild.
    built_for: Option<UpdateStrategy>,
    /// True when every leaf holds exactly its proxy's tight box (rebuilt every step, or
    /// refitted without enlargement), so leaf pairs need no second test.
    exact_leaves: bool,
    updates_since_rebuild: u32,
    build_cost: f32,
    stats: BroadPhaseStats,
    /// Scratch of the parallel pair search: its tasks (two rounds) and one output per task.
    pair_tasks: Vec<(u32, u32)>,
    pair_tasks_next: Vec<(u32, u32)>,
    pair_buffers: Vec<Vec<(u32, u32)>>,
    /// The most pairs one task has found: what every task's buffer keeps room for.
    pair_buffer_capacity: usize,
}

/// The parallel pair search splits the tree's self-collision into at least this many tasks
/// (when the tree has that many): a few per thread of a large machine, so uneven subtrees
/// even out, and few enough that joining them costs nothing next to the search.
pub const PAIR_TASKS: usize = 64;

impl fmt::Debug for BroadPhase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BroadPhase")
            .field("settings", &self.settings)
            .field("proxies", &self.tight.len())
            .field("in_tree", &self.proxy_of_slot.len())
            .field("built_for", &self.built_for)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Default for BroadPhase {
    fn default() -> Self {
        Self::new(BroadPhaseSettings::default())
    }
}

impl BroadPhase {
    /// An empty broadphase.
    pub fn new(settings: BroadPhaseSettings) -> Self {
        Self {
            settings,
            bvh: Bvh2::default(),
            builder: PlocBuilder::new(),
            tight: Vec::new(),
            fat: Vec::new(),
            slot_of_proxy: Vec::new(),
            proxy_of_slot: Vec::new(),
            build_boxes: Vec::new(),
            built_for: None,
            exact_leaves: false,
            updates_since_rebuild: 0,
            build_cost: 0.0,
            stats: BroadPhaseStats::default(),
            pair_tasks: Vec::new(),
            pair_tasks_next: Vec::new(),
            pair_buffers: Vec::new(),
            pair_buffer_capacity: 0,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &BroadPhaseSettings {
        &self.settings
    }

    /// Changes the settings; they apply from the next update (the tree is rebuilt then).
    pub fn set_settings(&mut self, settings: BroadPhaseSettings) {
        self.settings = settings;
        self.built_for = None;
    }

    /// Counters since creation.
    pub fn stats(&self) -> BroadPhaseStats {
        self.stats
    }

    /// Number of proxies of the last update (including those left out for invalid boxes).
    pub fn len(&self) -> usize {
        self.tight.len()
    }

    /// True when the last update had no proxies.
    pub fn is_empty(&self) -> bool {
        self.tight.is_empty()
    }

    /// Forces a rebuild at the next update. Call it when proxy ids were reassigned to other
    /// colliders while their count stayed the same (the enlarged boxes would belong to the
    /// wrong colliders: still correct, but a poor tree).
    pub fn invalidate(&mut self) {
        self.built_for = None;
    }

    /// The tight box of `proxy` from the last update; `None` if out of range or left out of
    /// the tree because its box was not finite or had `min > max`.
    pub fn tight_aabb(&self, proxy: u32) -> Option<Aabb> {
        let b = self.tight.get(proxy as usize)?;
        b.valid().then(|| from_bvh(b))
    }

    /// The enlarged box the tree holds for `proxy` (under [`UpdateStrategy::Rebuild`] the
    /// tree holds the tight box); `None` if the proxy is not in the tree.
    pub fn enlarged_aabb(&self, proxy: u32) -> Option<Aabb> {
        let slot = *self.slot_of_proxy.get(proxy as usize)?;
        if slot == NOT_IN_TREE {
            return None;
        }
        match self.built_for {
            Some(UpdateStrategy::Rebuild) => self.tight_aabb(proxy),
            _ => Some(from_bvh(&self.fat[proxy as usize])),
        }
    }

    /// Brings the tree up to date with this step's boxes: `aabbs[i]` is the current world
    /// box of proxy `i` (tight, without margin). Boxes that are not finite or have
    /// `min > max` are left out of the tree until they become valid again. Planes and other
    /// unbounded colliders must not be passed (see the module docs).
    ///
    /// After the first update, an update with the same proxy count allocates nothing.
    pub fn update(&mut self, aabbs: &[Aabb], strategy: UpdateStrategy) {
        self.stats.updates += 1;
        let n = aabbs.len();
        let same_count = n == self.tight.len();
        let margin = sanitize(self.settings.margin);
        let lookahead = sanitize(self.settings.velocity_lookahead);
        // Without enlargement a leaf is rewritten whenever its box changes at all, so the
        // leaves stay exact.
        let exact = strategy == UpdateStrategy::Rebuild || (margin == 0.0 && lookahead == 0.0);
        let tree_reusable =
            same_count && self.built_for == Some(strategy) && strategy == UpdateStrategy::Refit;
        let mut must_rebuild = !tree_reusable;
        let mut any_leaf_moved = false;
        let mut reenlarged = 0u64;

        self.tight.resize(n, BvhAabb::empty());
        self.fat.resize(n, BvhAabb::empty());
        self.slot_of_proxy.resize(n, NOT_IN_TREE);

        for (p, input) in aabbs.iter().enumerate() {
            let new_tight = to_bvh_checked(input);
            let old_tight = self.tight[p];
            self.tight[p] = new_tight;
            let valid = new_tight.valid();
            let was_in_tree = self.slot_of_proxy[p] != NOT_IN_TREE;
            if valid != was_in_tree {
                // The set of leaves changes: only a rebuild can add or drop one.
                must_rebuild = true;
            }
            if !valid || strategy == UpdateStrategy::Rebuild {
                continue;
            }
            let fat = self.fat[p];
            let keep = if exact {
                fat == new_tight
            } else {
                fat.min.cmple(new_tight.min).all() && fat.max.cmpge(new_tight.max).all()
            };
            if keep && !must_rebuild {
                continue;
            }
            let displacement = if same_count && old_tight.valid() {
                new_tight.center() - old_tight.center()
            } else {
                Vec3A::ZERO
            };
            let new_fat = enlarge(&new_tight, margin, lookahead * displacement);
            self.fat[p] = new_fat;
            if tree_reusable && was_in_tree && !must_rebuild {
                let node = self.bvh.primitives_to_nodes[self.slot_of_proxy[p] as usize];
                self.bvh.nodes[node as usize].set_aabb(new_fat);
                any_leaf_moved = true;
                reenlarged += 1;
            }
        }

        if strategy == UpdateStrategy::Refit && !must_rebuild {
            self.updates_since_rebuild += 1;
            let interval = self.settings.rebuild_interval;
            if interval > 0 && self.updates_since_rebuild >= interval {
                must_rebuild = true;
            } else if any_leaf_moved {
                let cost = self.refit();
                let growth = self.settings.max_cost_growth;
                if growth.is_finite() && cost > self.build_cost * growth.max(1.0) {
                    must_rebuild = true;
                }
            }
            if !must_rebuild {
                self.stats.refits += 1;
                self.stats.reenlarged += reenlarged;
            }
        }
        if must_rebuild || strategy == UpdateStrategy::Rebuild {
            self.rebuild(strategy, exact);
        }
        self.exact_leaves = exact;
    }

    /// Rebuilds the tree from the stored boxes (tight for `Rebuild`, enlarged for `Refit`).
    fn rebuild(&mut self, strategy: UpdateStrategy, exact: bool) {
        self.stats.rebuilds += 1;
        let use_fat = strategy == UpdateStrategy::Refit;
        if use_fat && exact {
            self.fat.copy_from_slice(&self.tight);
        } else if use_fat {
            // Boxes carried over from before a rebuild may be far too large (proxy ids
            // reassigned, long-lived enlargement): a rebuild starts them afresh.
            let margin = sanitize(self.settings.margin);
            for (fat, tight) in self.fat.iter_mut().zip(&self.tight) {
                if tight.valid() {
                    let stale = fat.min.cmpgt(tight.min).any()
                        || fat.max.cmplt(tight.max).any()
                        || fat.half_area() > enlarge(tight, margin, Vec3A::ZERO).half_area() * 4.0;
                    if stale {
                        *fat = enlarge(tight, margin, Vec3A::ZERO);
                    }
                }
            }
        }
        self.proxy_of_slot.clear();
        self.build_boxes.clear();
        for (p, tight) in self.tight.iter().enumerate() {
            if tight.valid() {
                self.slot_of_proxy[p] = self.proxy_of_slot.len() as u32;
                self.proxy_of_slot.push(p as u32);
                self.build_boxes
                    .push(if use_fat { self.fat[p] } else { *tight });
            } else {
                self.slot_of_proxy[p] = NOT_IN_TREE;
            }
        }
        // Recycle the tree's own index buffer: `build_with_bvh` takes it by value.
        let mut indices = std::mem::take(&mut self.bvh.primitive_indices);
        indices.clear();
        indices.extend(0..self.build_boxes.len() as u32);
        // A tree rebuilt every step is best built fast; one refitted for many steps repays a
        // wider PLOC search (measured in the bench).
        let search = if use_fat {
            PlocSearchDistance::Low
        } else {
            PlocSearchDistance::Minimum
        };
        self.builder.build_with_bvh(
            &mut self.bvh,
            search,
            &self.build_boxes,
            indices,
            SortPrecision::U64,
            0,
        );
        if use_fat && !self.build_boxes.is_empty() {
            self.bvh.update_primitives_to_nodes();
        }
        self.build_cost = tree_cost(&self.bvh);
        self.updates_since_rebuild = 0;
        self.built_for = Some(strategy);
    }

    /// Recomputes every inner box from its children; returns the tree's cost.
    fn refit(&mut self) -> f32 {
        if !self.bvh.children_are_ordered_after_parents {
            // Never the case for trees built here; kept for safety.
            self.bvh.refit_all();
            return tree_cost(&self.bvh);
        }
        let nodes = &mut self.bvh.nodes;
        let mut cost = 0.0;
        for i in (0..nodes.len()).rev() {
            let node = nodes[i];
            if !node.is_leaf() {
                let c = node.first_index as usize;
                let b = nodes[c].aabb().union(nodes[c + 1].aabb());
                cost += b.half_area();
                nodes[i].set_aabb(b);
            }
        }
        cost
    }

    /// Pushes every pair of proxies whose tight boxes overlap (touching counts) onto `out`,
    /// each once as `(a, b)` with `a < b`, the pushed run sorted ascending. `out` is not
    /// cleared. The result depends only on the boxes of the last update.
    pub fn find_pairs(&self, out: &mut Vec<(u32, u32)>) {
        let start = out.len();
        if self.bvh.nodes.is_empty() {
            return;
        }
        // Self-collision of the tree: a task `(n, n)` collides a subtree with itself, a task
        // `(a, b)` two overlapping disjoint subtrees. Every leaf pair is reached once.
        let mut stack = SpillStack::<(u32, u32), 128>::new();
        stack.push((0, 0));
        while let Some(task) = stack.pop() {
            self.visit(task, out, |t| stack.push(t));
        }
        sort_pairs(out, start, self.tight.len());
    }

    /// [`find_pairs`](Self::find_pairs) on the rayon pool: the same pairs in the same
    /// (sorted) order, whatever the number of threads. The traversal's first levels are
    /// split into at least [`PAIR_TASKS`] subtree tasks (chosen by the tree alone), each
    /// searched into its own buffer; the buffers are joined and sorted as the serial search's
    /// output is. Buffers are kept, so steady steps do not allocate.
    pub fn find_pairs_parallel(&mut self, out: &mut Vec<(u32, u32)>) {
        use rayon::prelude::*;
        let start = out.len();
        if self.bvh.nodes.is_empty() {
            return;
        }
        let mut tasks = std::mem::take(&mut self.pair_tasks);
        let mut next = std::mem::take(&mut self.pair_tasks_next);
        tasks.clear();
        tasks.push((0, 0));
        // Breadth-first rounds: a task at the leaves emits its pairs now, the others split.
        while tasks.len() < PAIR_TASKS && !tasks.is_empty() {
            next.clear();
            let mut split = false;
            for &task in &tasks {
                let before = next.len();
                self.visit(task, out, |t| next.push(t));
                split |= next.len() > before;
            }
            std::mem::swap(&mut tasks, &mut next);
            if !split {
                break;
            }
        }
        let mut buffers = std::mem::take(&mut self.pair_buffers);
        if buffers.len() < tasks.len() {
            buffers.resize_with(tasks.len(), Vec::new);
        }
        // Which task finds how many pairs moves with the tree (rebuilt now and then): every
        // buffer holds the most any task has found, so a settled world stops allocating.
        for buffer in &mut buffers[..tasks.len()] {
            buffer.clear();
            buffer.reserve(self.pair_buffer_capacity);
        }
        let this = &*self;
        tasks
            .par_iter()
            .zip(buffers[..tasks.len()].par_iter_mut())
            .for_each(|(&task, buffer)| {
                let mut stack = SpillStack::<(u32, u32), 128>::new();
                stack.push(task);
                while let Some(task) = stack.pop() {
                    this.visit(task, buffer, |t| stack.push(t));
                }
            });
        for buffer in &buffers[..tasks.len()] {
            out.extend_from_slice(buffer);
            self.pair_buffer_capacity = self.pair_buffer_capacity.max(buffer.len());
        }
        sort_pairs(out, start, self.tight.len());
        self.pair_tasks = tasks;
        self.pair_tasks_next = next;
        self.pair_buffers = buffers;
    }

    /// One task of the tree's self-collision: leaf pairs go to `out`, subtasks to `push`.
    #[inline(always)]
    fn visit(
        &self,
        (a, b): (u32, u32),
        out: &mut Vec<(u32, u32)>,
        mut push: impl FnMut((u32, u32)),
    ) {
        let nodes = &self.bvh.nodes;
        let na = &nodes[a as usize];
        if a == b {
            if na.is_leaf() {
                self.leaf_self_pairs(na, out);
            } else {
                let l = na.first_index;
                push((l, l));
                push((l + 1, l + 1));
                if nodes[l as usize]
                    .aabb()
                    .intersect_aabb(nodes[l as usize + 1].aabb())
                {
                    push((l, l + 1));
                }
            }
            return;
        }
        let nb = &nodes[b as usize];
        match (na.is_leaf(), nb.is_leaf()) {
            (true, true) => self.leaf_cross_pairs(na, nb, out),
            (a_leaf, b_leaf) => {
                // Descend the larger subtree so both sides shrink at a similar pace.
                let split_b = a_leaf || (!b_leaf && nb.aabb().half_area() > na.aabb().half_area());
                let (keep, keep_node, split_node) = if split_b { (a, na, nb) } else { (b, nb, na) };
                for child in [split_node.first_index, split_node.first_index + 1] {
                    if nodes[child as usize]
                        .aabb()
                        .intersect_aabb(keep_node.aabb())
                    {
                        push((keep, child));
                    }
                }
            }
        }
    }

    #[inline]
    fn proxy(&self, bvh_prim: u32) -> u32 {
        self.proxy_of_slot[self.bvh.primitive_indices[bvh_prim as usize] as usize]
    }

    fn leaf_self_pairs(&self, leaf: &Bvh2Node, out: &mut Vec<(u32, u32)>) {
        let range = leaf.first_index..leaf.first_index + leaf.prim_count;
        for i in range.clone() {
            let pi = self.proxy(i);
            for j in i + 1..range.end {
                let pj = self.proxy(j);
                if self.exact_leaves
                    || self.tight[pi as usize].intersect_aabb(&self.tight[pj as usize])
                {
                    out.push((pi.min(pj), pi.max(pj)));
                }
            }
        }
    }

    fn leaf_cross_pairs(&self, la: &Bvh2Node, lb: &Bvh2Node, out: &mut Vec<(u32, u32)>) {
        if self.exact_leaves && la.prim_count == 1 && lb.prim_count == 1 {
            // The caller found the two leaf boxes overlapping, and they are the tight boxes.
            let (pi, pj) = (self.proxy(la.first_index), self.proxy(lb.first_index));
            out.push((pi.min(pj), pi.max(pj)));
            return;
        }
        for i in la.first_index..la.first_index + la.prim_count {
            let pi = self.proxy(i);
            let bi = &self.tight[pi as usize];
            for j in lb.first_index..lb.first_index + lb.prim_count {
                let pj = self.proxy(j);
                if self.exact_leaves || bi.intersect_aabb(&self.tight[pj as usize]) {
                    out.push((pi.min(pj), pi.max(pj)));
                }
            }
        }
    }

    /// Pushes every proxy whose tight box overlaps `aabb` (touching counts) onto `out`, the
    /// pushed run sorted ascending; `out` is not cleared. A non-finite box finds nothing.
    pub fn query_aabb(&self, aabb: &Aabb, out: &mut Vec<u32>) {
        let start = out.len();
        let query = to_bvh_checked(aabb);
        if !query.valid() {
            return;
        }
        bvh_query_aabb(&self.bvh, &query, |prim| {
            let p = self.proxy(prim);
            if self.tight[p as usize].intersect_aabb(&query) {
                out.push(p);
            }
        });
        out[start..].sort_unstable();
    }

    /// Closest-hit ray cast over the proxies. Walks the tree near-to-far and calls
    /// `hit(proxy, max_toi_now)` for each proxy whose tight box the ray enters at or before
    /// the best hit so far (`max_toi_now`, which starts at `max_toi`); the callback returns
    /// the exact hit distance on that proxy's shape, or `None`. Returns the closest
    /// `(proxy, toi)`, ties going to the smaller proxy id, so the answer does not depend on
    /// the tree's shape.
    ///
    /// `dir` need not be unit: distances are in units of its length. Returns `None` for a
    /// non-finite origin or direction, or a negative or NaN `max_toi`; hits returned by the
    /// callback outside `[0, max_toi_now]` (or NaN) are ignored.
    pub fn ray_cast(
        &self,
        origin: Vec3,
        dir: Vec3,
        max_toi: f32,
        mut hit: impl FnMut(u32, f32) -> Option<f32>,
    ) -> Option<(u32, f32)> {
        if !(origin.is_finite() && dir.is_finite() && max_toi >= 0.0) {
            return None;
        }
        let ray = SlabRay::new(origin, dir);
        let mut best: Option<(u32, f32)> = None;
        bvh_ray_traverse(&self.bvh, &ray, max_toi, |prim, best_toi| {
            let p = self.proxy(prim);
            if ray.enter(&self.tight[p as usize], *best_toi).is_none() {
                return;
            }
            let Some(toi) = hit(p, *best_toi) else {
                return;
            };
            if !(toi >= 0.0 && toi <= *best_toi) {
                return;
            }
            let better = match best {
                None => true,
                Some((bp, bt)) => toi < bt || (toi == bt && p < bp),
            };
            if better {
                best = Some((p, toi));
                *best_toi = toi;
            }
        });
        best
    }
}

/// Sorts `out[start..]`, pairs of ids below `n`, ascending. Large runs use an LSD radix sort
/// on the key `a * 2^bits(n) + b` (a few linear passes instead of `P log P` comparisons); its
/// scratch is the spare capacity of `out` itself, so a caller that keeps its vector sees no
/// allocation after the first steps.
fn sort_pairs(out: &mut Vec<(u32, u32)>, start: usize, n: usize) {
    const MAX_DIGIT_BITS: u32 = 11;
    const BUCKETS: usize = 1 << MAX_DIGIT_BITS;
    let len = out.len() - start;
    if len < 512 {
        out[start..].sort_unstable();
        return;
    }
    let id_bits = usize::BITS - n.leading_zeros();
    let key_bits = 2 * id_bits;
    let passes = key_bits.div_ceil(MAX_DIGIT_BITS);
    let digit_bits = key_bits.div_ceil(passes);
    let mask = (1usize << digit_bits) - 1;
    let key = |&(a, b): &(u32, u32)| ((a as u64) << id_bits) | b as u64;
    out.extend_from_within(start..);
    let (src, dst) = out[start..].split_at_mut(len);
    let (mut src, mut dst) = (src, dst);
    let mut counts = [0u32; BUCKETS];
    for pass in 0..passes {
        let shift = pass * digit_bits;
        counts.fill(0);
        for p in src.iter() {
            counts[((key(p) >> shift) as usize) & mask] += 1;
        }
        let mut sum = 0u32;
        for c in counts.iter_mut() {
            let here = *c;
            *c = sum;
            sum += here;
        }
        for p in src.iter() {
            let d = ((key(p) >> shift) as usize) & mask;
            dst[counts[d] as usize] = *p;
            counts[d] += 1;
        }
        std::mem::swap(&mut src, &mut dst);
    }
    // After the last swap `src` holds the sorted run; it is the first half when the number
    // of passes is even.
    if passes % 2 == 1 {
        let (first, second) = out[start..].split_at_mut(len);
        first.copy_from_slice(second);
    }
    out.truncate(start + len);
}

/// Treats negative or non-finite tuning values as 0.
fn sanitize(x: f32) -> f32 {
    if x.is_finite() { x.max(0.0) } else { 0.0 }
}

/// The enlarged box: `margin` on every side plus `ahead` on the side of motion. Falls back to
/// the tight box if the result would not be finite.
fn enlarge(tight: &BvhAabb, margin: f32, ahead: Vec3A) -> BvhAabb {
    let m = Vec3A::splat(margin);
    let b = BvhAabb::new(
        tight.min - m + ahead.min(Vec3A::ZERO),
        tight.max + m + ahead.max(Vec3A::ZERO),
    );
    if b.min.is_finite() && b.max.is_finite() {
        b
    } else {
        *tight
    }
}

/// Summed half-area of the inner boxes: the surface-area-heuristic cost without the leaves.
fn tree_cost(bvh: &Bvh2) -> f32 {
    bvh.nodes
        .iter()
        .filter(|n| !n.is_leaf())
        .map(|n| n.aabb().half_area())
        .sum()
}

/// Our box as an `obvhs` box; an empty (never overlapping) box if it is not finite or is
/// inverted.
pub(crate) fn to_bvh_checked(b: &Aabb) -> BvhAabb {
    if b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all() {
        BvhAabb::new(b.min.into(), b.max.into())
    } else {
        BvhAabb::empty()
    }
}

fn from_bvh(b: &BvhAabb) -> Aabb {
    Aabb::new(b.min.into(), b.max.into())
}

// ---------------------------------------------------------------------------------------
// Tree traversals shared with the triangle mesh BVH.
// ---------------------------------------------------------------------------------------

/// A LIFO stack that lives on the call stack and spills to the heap only past `N` entries, so
/// `&self` traversals need neither scratch state nor allocation in the common case.
pub(crate) struct SpillStack<T: Copy + Default, const N: usize> {
    buf: [T; N],
    len: usize,
    spill: Vec<T>,
}

impl<T: Copy + Default, const N: usize> SpillStack<T, N> {
    pub(crate) fn new() -> Self {
        Self {
            buf: [T::default(); N],
            len: 0,
            spill: Vec::new(),
        }
    }

    #[inline]
    pub(crate) fn push(&mut self, x: T) {
        if self.len < N {
            self.buf[self.len] = x;
            self.len += 1;
        } else {
            self.spill.push(x);
        }
    }

    #[inline]
    pub(crate) fn pop(&mut self) -> Option<T> {
        // The spill only fills while the array is full, so popping it first keeps LIFO order.
        if let Some(x) = self.spill.pop() {
            return Some(x);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.buf[self.len])
    }
}

/// Calls `visit(bvh_prim)` for every primitive slot (index into `bvh.primitive_indices`)
/// of every leaf whose box overlaps `query`.
pub(crate) fn bvh_query_aabb(bvh: &Bvh2, query: &BvhAabb, mut visit: impl FnMut(u32)) {
    let nodes = &bvh.nodes;
    if nodes.is_empty() {
        return;
    }
    let mut stack = SpillStack::<u32, 64>::new();
    stack.push(0);
    while let Some(i) = stack.pop() {
        let node = &nodes[i as usize];
        if !node.aabb().intersect_aabb(query) {
            continue;
        }
        if node.is_leaf() {
            for prim in node.first_index..node.first_index + node.prim_count {
                visit(prim);
            }
        } else {
            stack.push(node.first_index + 1);
            stack.push(node.first_index);
        }
    }
}

/// A ray prepared for slab tests against boxes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SlabRay {
    origin: [f32; 3],
    dir: [f32; 3],
    inv_dir: [f32; 3],
}

impl SlabRay {
    pub(crate) fn new(origin: Vec3, dir: Vec3) -> Self {
        Self {
            origin: origin.to_array(),
            dir: dir.to_array(),
            inv_dir: dir.recip().to_array(),
        }
    }

    /// Where the ray enters `b` (0 if it starts inside), if it does at or before `max_t`.
    /// Axes the ray is parallel to are handled apart so no `0 * inf` NaN appears.
    #[inline]
    pub(crate) fn enter(&self, b: &BvhAabb, max_t: f32) -> Option<f32> {
        let (bmin, bmax) = (b.min.to_array(), b.max.to_array());
        let mut t0 = 0.0f32;
        let mut t1 = max_t;
        for k in 0..3 {
            let o = self.origin[k];
            if self.dir[k].abs() <= f32::MIN_POSITIVE {
                if o < bmin[k] || o > bmax[k] {
                    return None;
                }
                continue;
            }
            let ta = (bmin[k] - o) * self.inv_dir[k];
            let tb = (bmax[k] - o) * self.inv_dir[k];
            let (lo, hi) = if ta <= tb { (ta, tb) } else { (tb, ta) };
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if !(t0 <= t1) {
                return None;
            }
        }
        Some(t0)
    }
}

/// Near-to-far traversal for closest hits: calls `visit(bvh_prim, &mut best_t)` for every
/// primitive slot of every leaf the ray enters at or before `best_t`; the visitor shrinks
/// `best_t` when it finds a closer hit, which prunes the rest of the walk.
pub(crate) fn bvh_ray_traverse(
    bvh: &Bvh2,
    ray: &SlabRay,
    max_t: f32,
    mut visit: impl FnMut(u32, &mut f32),
) {
    let nodes = &bvh.nodes;
    if nodes.is_empty() {
        return;
    }
    let mut best_t = max_t;
    let Some(t_root) = ray.enter(nodes[0].aabb(), best_t) else {
        return;
    };
    let mut stack = SpillStack::<(u32, f32), 64>::new();
    stack.push((0, t_root));
    while let Some((i, t_enter)) = stack.pop() {
        if t_enter > best_t {
            continue;
        }
        let node = &nodes[i as usize];
        if node.is_leaf() {
            for prim in node.first_index..node.first_index + node.prim_count {
                visit(prim, &mut best_t);
            }
            continue;
        }
        let (l, r) = (node.first_index, node.first_index + 1);
        let tl = ray.enter(nodes[l as usize].aabb(), best_t);
        let tr = ray.enter(nodes[r as usize].aabb(), best_t);
        match (tl, tr) {
            (Some(a), Some(b)) => {
                // Far child first on the stack so the near one is walked first.
                if a <= b {
                    stack.push((r, b));
                    stack.push((l, a));
                } else {
                    stack.push((l, a));
                    stack.push((r, b));
                }
            }
            (Some(a), None) => stack.push((l, a)),
            (None, Some(b)) => stack.push((r, b)),
            (None, None) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic xorshift generator for test scenes.
    struct Rng(u64);
    impl Rng {
        fn next_f32(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.next_f32()
        }
    }

    fn random_boxes(rng: &mut Rng, n: usize, extent: f32, size: f32) -> Vec<Aabb> {
        (0..n)
            .map(|_| {
                let c = Vec3::new(
                    rng.range(-extent, extent),
                    rng.range(-extent, extent),
                    rng.range(-extent, extent),
                );
                let h = Vec3::new(
                    rng.range(0.1, 1.0) * size,
                    rng.range(0.1, 1.0) * size,
                    rng.range(0.1, 1.0) * size,
                );
                Aabb::new(c - h, c + h)
            })
            .collect()
    }

    fn brute_pairs(boxes: &[Aabb]) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                if boxes[i].overlaps(&boxes[j]) {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }

    fn pairs_of(bp: &BroadPhase) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        bp.find_pairs(&mut out);
        out
    }

    #[test]
    fn pairs_match_brute_force_for_both_strategies() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let boxes = random_boxes(&mut rng, 600, 10.0, 0.8);
        let expect = brute_pairs(&boxes);
        assert!(
            expect.len() > 50,
            "scene should have overlaps: {}",
            expect.len()
        );
        for strategy in [UpdateStrategy::Rebuild, UpdateStrategy::Refit] {
            let mut bp = BroadPhase::default();
            bp.update(&boxes, strategy);
            assert_eq!(pairs_of(&bp), expect, "{strategy:?}");
        }
    }

    /// The parallel pair search gives the serial one's pairs, in its order, on pools of 1, 2
    /// and 3 threads, for tiny and large trees, exact and enlarged leaves.
    #[test]
    fn parallel_pairs_equal_the_serial_pairs_on_any_pool() {
        for settings in settings_variants() {
            for (n, extent) in [(1usize, 1.0f32), (3, 1.0), (40, 2.0), (3000, 12.0)] {
                let mut rng = Rng(0x5eed ^ n as u64);
                let boxes = random_boxes(&mut rng, n, extent, 0.8);
                let mut bp = BroadPhase::new(settings);
                bp.update(&boxes, UpdateStrategy::Refit);
                let serial = pairs_of(&bp);
                assert_eq!(serial, brute_pairs(&boxes), "{n} boxes");
                if n == 3000 {
                    assert!(
                        serial.len() > 1000,
                        "the large scene overlaps: {}",
                        serial.len()
                    );
                }
                for threads in [1, 2, 3] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let mut parallel = Vec::new();
                    pool.install(|| bp.find_pairs_parallel(&mut parallel));
                    assert_eq!(parallel, serial, "{n} boxes, {threads} threads");
                }
            }
        }
    }

    /// Default (exact leaves) and enlarged settings.
    fn settings_variants() -> [BroadPhaseSettings; 2] {
        [
            BroadPhaseSettings::default(),
            BroadPhaseSettings {
                margin: 0.05,
                velocity_lookahead: 2.0,
                rebuild_interval: 17,
                max_cost_growth: 1.2,
            },
        ]
    }

    #[test]
    fn refit_history_gives_the_same_pairs_as_a_fresh_rebuild() {
        for settings in settings_variants() {
            let mut rng = Rng(42);
            let mut boxes = random_boxes(&mut rng, 400, 6.0, 0.6);
            let velocities: Vec<Vec3> = (0..boxes.len())
                .map(|_| {
                    Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    )
                })
                .collect();
            let mut refit = BroadPhase::new(settings);
            let mut rebuild = BroadPhase::new(settings);
            for step in 0..50 {
                for (i, (b, v)) in boxes.iter_mut().zip(&velocities).enumerate() {
                    let d = *v * 0.05;
                    // Every third box also breathes, so boxes shrink inside their leaves.
                    let g = if i % 3 == 0 {
                        0.02 * ((step + i) as f32).sin()
                    } else {
                        0.0
                    };
                    let (min, max) = (b.min + d - Vec3::splat(g), b.max + d + Vec3::splat(g));
                    *b = Aabb::new(min.min(max), min.max(max));
                }
                refit.update(&boxes, UpdateStrategy::Refit);
                rebuild.update(&boxes, UpdateStrategy::Rebuild);
                let fresh = {
                    let mut bp = BroadPhase::new(settings);
                    bp.update(&boxes, UpdateStrategy::Refit);
                    pairs_of(&bp)
                };
                let expect = brute_pairs(&boxes);
                assert_eq!(pairs_of(&refit), expect, "refit, step {step}, {settings:?}");
                assert_eq!(pairs_of(&rebuild), expect, "rebuild, step {step}");
                assert_eq!(fresh, expect, "fresh, step {step}");
                // The same boxes through query_aabb and ray_cast agree as well.
                let q = Aabb::new(Vec3::splat(-2.0), Vec3::splat(1.0));
                let (mut qa, mut qb) = (Vec::new(), Vec::new());
                refit.query_aabb(&q, &mut qa);
                rebuild.query_aabb(&q, &mut qb);
                assert_eq!(qa, qb);
            }
            let s = refit.stats();
            assert!(s.refits > 0 && s.reenlarged > 0, "{s:?}");
            // Every stored enlarged box contains the tight box.
            for p in 0..boxes.len() as u32 {
                let (t, f) = (
                    refit.tight_aabb(p).unwrap(),
                    refit.enlarged_aabb(p).unwrap(),
                );
                assert!(f.min.cmple(t.min).all() && f.max.cmpge(t.max).all());
            }
        }
    }

    #[test]
    fn radix_sort_matches_comparison_sort() {
        let mut rng = Rng(99);
        for n in [600usize, 3040, 70_000] {
            let mut pairs: Vec<(u32, u32)> = (0..5000)
                .map(|_| {
                    let a = (rng.next_f32() * n as f32) as u32 % n as u32;
                    let b = (rng.next_f32() * n as f32) as u32 % n as u32;
                    (a.min(b), a.max(b))
                })
                .collect();
            pairs.insert(0, (7, 7)); // an entry before `start` stays put
            let mut expect = pairs[1..].to_vec();
            expect.sort_unstable();
            sort_pairs(&mut pairs, 1, n);
            assert_eq!(pairs[0], (7, 7));
            assert_eq!(&pairs[1..], &expect[..], "n = {n}");
        }
    }

    #[test]
    fn enlargement_follows_motion() {
        let settings = BroadPhaseSettings {
            margin: 0.1,
            velocity_lookahead: 2.0,
            ..Default::default()
        };
        let mut bp = BroadPhase::new(settings);
        let a = Aabb::new(Vec3::ZERO, Vec3::ONE);
        bp.update(&[a], UpdateStrategy::Refit);
        let f0 = bp.enlarged_aabb(0).unwrap();
        assert!((f0.min - Vec3::splat(-0.1)).abs().max_element() < 1e-6);
        // Move +x by 0.5: leaves the box, so it is re-enlarged with 2 * 0.5 ahead in +x.
        let b = Aabb::new(Vec3::new(0.5, 0.0, 0.0), Vec3::new(1.5, 1.0, 1.0));
        bp.update(&[b], UpdateStrategy::Refit);
        let f1 = bp.enlarged_aabb(0).unwrap();
        assert!((f1.max.x - (1.5 + 0.1 + 1.0)).abs() < 1e-5, "{f1:?}");
        assert!((f1.min.x - (0.5 - 0.1)).abs() < 1e-5, "{f1:?}");
        assert!((f1.max.y - 1.1).abs() < 1e-5, "{f1:?}");
    }

    #[test]
    fn invalid_boxes_are_left_out_and_come_back() {
        let good = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let nan = Aabb::new(Vec3::splat(f32::NAN), Vec3::ONE);
        let inverted = Aabb::new(Vec3::ONE, Vec3::ZERO);
        for strategy in [UpdateStrategy::Rebuild, UpdateStrategy::Refit] {
            let mut bp = BroadPhase::default();
            bp.update(&[good, nan, good, inverted], strategy);
            assert_eq!(pairs_of(&bp), vec![(0, 2)]);
            assert_eq!(bp.tight_aabb(1), None);
            let mut q = Vec::new();
            bp.query_aabb(&Aabb::new(Vec3::splat(-10.0), Vec3::splat(10.0)), &mut q);
            assert_eq!(q, vec![0, 2]);
            bp.update(&[good, good, good, good], strategy);
            assert_eq!(
                pairs_of(&bp),
                vec![(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
            );
        }
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let mut bp = BroadPhase::default();
        bp.update(&[], UpdateStrategy::Refit);
        assert!(pairs_of(&bp).is_empty());
        let p = Aabb::new(Vec3::ONE, Vec3::ONE);
        bp.update(&[p], UpdateStrategy::Refit);
        assert!(pairs_of(&bp).is_empty());
        // Identical point boxes: a zero-size scene bound for the Morton codes.
        bp.update(&[p, p, p], UpdateStrategy::Rebuild);
        assert_eq!(pairs_of(&bp), vec![(0, 1), (0, 2), (1, 2)]);
        bp.update(&[p, p, p], UpdateStrategy::Refit);
        assert_eq!(pairs_of(&bp), vec![(0, 1), (0, 2), (1, 2)]);
        assert_eq!(
            bp.ray_cast(Vec3::ZERO, Vec3::X, f32::NAN, |_, _| Some(0.0)),
            None
        );
    }

    #[test]
    fn query_aabb_matches_brute_force() {
        let mut rng = Rng(7);
        let boxes = random_boxes(&mut rng, 300, 5.0, 0.5);
        let mut bp = BroadPhase::default();
        bp.update(&boxes, UpdateStrategy::Refit);
        let q = Aabb::new(Vec3::new(-1.0, -2.0, -1.5), Vec3::new(2.0, 1.0, 0.5));
        let expect: Vec<u32> = (0..boxes.len() as u32)
            .filter(|&i| boxes[i as usize].overlaps(&q))
            .collect();
        let mut out = vec![999];
        bp.query_aabb(&q, &mut out);
        assert_eq!(out[0], 999, "existing entries are kept");
        assert_eq!(&out[1..], &expect[..]);
        assert!(!expect.is_empty());
    }

    #[test]
    fn ray_cast_returns_closest_with_box_entry_callbacks() {
        // Unit boxes along +x at x = 2, 4, 6, 8 and one off the ray.
        let boxes: Vec<Aabb> = [2.0, 4.0, 6.0, 8.0]
            .iter()
            .map(|&x| Aabb::new(Vec3::new(x, -0.5, -0.5), Vec3::new(x + 1.0, 0.5, 0.5)))
            .chain([Aabb::new(
                Vec3::new(3.0, 5.0, 0.0),
                Vec3::new(4.0, 6.0, 1.0),
            )])
            .collect();
        for strategy in [UpdateStrategy::Rebuild, UpdateStrategy::Refit] {
            let mut bp = BroadPhase::default();
            bp.update(&boxes, strategy);
            let mut visited = Vec::new();
            // Exact hit = box entry distance: the first box wins.
            let hit = bp.ray_cast(Vec3::ZERO, Vec3::X, 100.0, |p, _| {
                visited.push(p);
                Some(boxes[p as usize].min.x)
            });
            assert_eq!(hit, Some((0, 2.0)));
            assert!(!visited.contains(&4), "off-ray box visited");
            assert!(
                !visited.contains(&3),
                "box behind the best hit visited: {visited:?}"
            );
            // Callback refusing box 0: box 1 at 4.
            let hit = bp.ray_cast(Vec3::ZERO, Vec3::X, 100.0, |p, _| {
                (p != 0).then(|| boxes[p as usize].min.x)
            });
            assert_eq!(hit, Some((1, 4.0)));
            // Max distance shorter than the first box: nothing.
            assert_eq!(bp.ray_cast(Vec3::ZERO, Vec3::X, 1.5, |_, t| Some(t)), None);
            // Ties go to the smaller proxy id.
            assert_eq!(
                bp.ray_cast(Vec3::ZERO, Vec3::X, 100.0, |_, _| Some(3.0)),
                Some((0, 3.0))
            );
        }
    }

    #[test]
    fn ray_parallel_to_slab_through_box_face() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let mut bp = BroadPhase::default();
        bp.update(&[b], UpdateStrategy::Refit);
        // Origin on the box's y = 0 face plane, moving along x: touching counts.
        let hit = bp.ray_cast(Vec3::new(-1.0, 0.0, 0.5), Vec3::X, 10.0, |_, _| Some(1.0));
        assert_eq!(hit, Some((0, 1.0)));
        let miss = bp.ray_cast(Vec3::new(-1.0, -0.01, 0.5), Vec3::X, 10.0, |_, _| Some(1.0));
        assert_eq!(miss, None);
    }

    #[test]
    fn count_change_and_interval_trigger_rebuilds() {
        let settings = BroadPhaseSettings {
            rebuild_interval: 5,
            ..Default::default()
        };
        let mut bp = BroadPhase::new(settings);
        let mut rng = Rng(3);
        let boxes = random_boxes(&mut rng, 50, 3.0, 0.3);
        bp.update(&boxes, UpdateStrategy::Refit);
        assert_eq!(bp.stats().rebuilds, 1);
        for _ in 0..4 {
            bp.update(&boxes, UpdateStrategy::Refit);
        }
        assert_eq!(bp.stats().rebuilds, 1);
        bp.update(&boxes, UpdateStrategy::Refit);
        assert_eq!(bp.stats().rebuilds, 2, "interval reached");
        bp.update(&boxes[..40], UpdateStrategy::Refit);
        assert_eq!(bp.stats().rebuilds, 3, "count changed");
        assert_eq!(pairs_of(&bp), brute_pairs(&boxes[..40]));
    }

    #[test]
    fn spill_stack_keeps_lifo_order_past_capacity() {
        let mut s = SpillStack::<u32, 4>::new();
        for i in 0..10 {
            s.push(i);
        }
        let popped: Vec<u32> = std::iter::from_fn(|| s.pop()).collect();
        assert_eq!(popped, (0..10).rev().collect::<Vec<_>>());
    }
}
