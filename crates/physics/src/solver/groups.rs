//! Solver groups: the step's constraints split into independent groups, one per awake island,
//! each solved on its own copy of the bodies it touches, in parallel with rayon.
//!
//! Two islands share no dynamic body, and static, kinematic and sleeping bodies have zero
//! inverse mass in the solver, so no constraint changes them. Solving each island's
//! constraints in their original relative order therefore performs, body by body, exactly the
//! floating-point operations of one solve over everything: the result is bit-identical to the
//! serial solve whatever the number of threads. The split depends on the scene alone (the
//! islands and their sizes), never on the thread count; threads only decide who runs which
//! group.
//!
//! Each group owns contiguous ranges of the (permuted) constraint arrays and of a local body
//! array. A body that is not dynamic may be copied into several groups (a floor, a kinematic
//! platform); each copy evolves identically and only one is written back. Moving bodies that
//! no constraint touches (free flight, kinematic bodies) form a last group that only
//! integrates. Nothing here allocates once the buffers have grown to the scene.

use super::body::{BodyIntegration, SolverBody};
use super::contact::{ContactConstraint, ContactParams};
use super::joint::{JointConstraint, JointParams};
use crate::components::BodyKind;
use crate::settings::Settings;

const NONE: u32 = u32::MAX;

/// Work below which a set of groups is solved on one thread (rayon's hand-off costs more than
/// it saves): about 50 joints' worth of rows.
const MIN_PARALLEL_COST: u64 = 150;

/// One group's ranges in the group arrays.
#[derive(Clone, Copy, Debug, Default)]
struct Group {
    bodies: (u32, u32),
    joints: (u32, u32),
    contacts: (u32, u32),
    /// Estimated work: rows to solve.
    cost: u64,
}

/// What a group solve needs besides its arrays.
#[derive(Clone, Copy)]
pub(crate) struct SolveParams<'a> {
    pub settings: &'a Settings,
    pub contact_params: &'a ContactParams,
    pub joint_params: &'a JointParams,
    pub substeps: u32,
    pub h: f32,
}

/// The grouping of one step, reused from step to step.
#[derive(Clone, Debug, Default)]
pub struct SolverGroups {
    groups: Vec<Group>,
    /// Global dense id of each local body, group after group.
    body_ids: Vec<u32>,
    /// Whether each local body is the copy written back.
    write_back: Vec<bool>,
    bodies: Vec<SolverBody>,
    integration: Vec<BodyIntegration>,
    /// Global body ids of each constraint (in group order), restored after the solve.
    joint_global: Vec<(u32, u32)>,
    contact_global: Vec<(u32, u32)>,
    /// Per island key (a root dense id, or `n` for constraints with no dynamic body): its
    /// group, `NONE` when it has none yet.
    group_of_key: Vec<u32>,
    joint_group: Vec<u32>,
    contact_group: Vec<u32>,
    /// Permutations: position in group order -> original index.
    joint_perm: Vec<u32>,
    contact_perm: Vec<u32>,
    fill: Vec<u32>,
    /// Per global body: the last group (+ 1) that took it, and its local index there.
    stamp: Vec<u32>,
    local: Vec<u32>,
}

/// The constraint arrays a grouping permutes, with the arrays kept parallel to them.
pub(crate) struct ConstraintArrays<'a, J, C> {
    pub joints: &'a mut Vec<JointConstraint>,
    /// Arrays parallel to `joints`, permuted with it.
    pub joint_side: J,
    pub contacts: &'a mut Vec<ContactConstraint>,
    /// Arrays parallel to `contacts`, permuted with it.
    pub contact_side: C,
}

/// Something parallel to a constraint array that a permutation must follow.
pub(crate) trait Permute {
    /// Reorders so that new position `k` holds what was at `perm[k]`.
    fn permute(&mut self, perm: &[u32]);
}

/// An array and a temporary of its type, kept for its capacity.
pub(crate) struct Buffered<'a, T> {
    pub data: &'a mut Vec<T>,
    pub tmp: &'a mut Vec<T>,
}

impl<T: Clone> Permute for Buffered<'_, T> {
    fn permute(&mut self, perm: &[u32]) {
        self.tmp.clear();
        self.tmp
            .extend(perm.iter().map(|&i| self.data[i as usize].clone()));
        std::mem::swap(self.data, self.tmp);
    }
}

impl<A: Permute, B: Permute> Permute for (A, B) {
    fn permute(&mut self, perm: &[u32]) {
        self.0.permute(perm);
        self.1.permute(perm);
    }
}

/// Temporaries of the permutations, kept for their capacity.
#[derive(Clone, Debug, Default)]
pub struct PermuteBuffers {
    pub(crate) joints: Vec<JointConstraint>,
    pub(crate) contacts: Vec<ContactConstraint>,
}

impl SolverGroups {
    /// Number of groups of the last step (islands with constraints, plus one for bodies that
    /// only integrate when there are any).
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Total capacity of the buffers (bytes).
    pub(crate) fn buffer_bytes(&self) -> usize {
        use crate::memory::capacity_bytes as c;
        c(&self.groups)
            + c(&self.body_ids)
            + c(&self.write_back)
            + c(&self.bodies)
            + c(&self.integration)
            + c(&self.joint_global)
            + c(&self.contact_global)
            + c(&self.group_of_key)
            + c(&self.joint_group)
            + c(&self.contact_group)
            + c(&self.joint_perm)
            + c(&self.contact_perm)
            + c(&self.fill)
            + c(&self.stamp)
            + c(&self.local)
    }

    /// True when the last step had no group.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Splits the prepared constraints into groups by the island `root` of their dynamic
    /// body, permutes the constraint arrays (and those parallel to them) into group order,
    /// and copies the bodies each group touches into local arrays with local ids.
    pub(crate) fn build<J: Permute, C: Permute>(
        &mut self,
        arrays: ConstraintArrays<'_, J, C>,
        buffers: &mut PermuteBuffers,
        bodies: &[SolverBody],
        integration: &[BodyIntegration],
        kinds: &[BodyKind],
        root: &[u32],
    ) {
        let ConstraintArrays {
            joints,
            mut joint_side,
            contacts,
            mut contact_side,
        } = arrays;
        let n = bodies.len();
        self.group_of_key.clear();
        self.group_of_key.resize(n + 1, NONE);
        let mut count = 0u32;
        let group_of = |a: u32, b: u32, map: &mut Vec<u32>, count: &mut u32| {
            let key = if kinds[a as usize] == BodyKind::Dynamic {
                root[a as usize] as usize
            } else if kinds[b as usize] == BodyKind::Dynamic {
                root[b as usize] as usize
            } else {
                n
            };
            if map[key] == NONE {
                map[key] = *count;
                *count += 1;
            }
            map[key]
        };
        self.joint_group.clear();
        for j in joints.iter() {
            let g = group_of(j.body_a, j.body_b, &mut self.group_of_key, &mut count);
            self.joint_group.push(g);
        }
        self.contact_group.clear();
        for c in contacts.iter() {
            let g = group_of(c.body_a, c.body_b, &mut self.group_of_key, &mut count);
            self.contact_group.push(g);
        }
        let groups = count as usize;

        // Stable counting sort of both constraint lists by group.
        let mut starts = std::mem::take(&mut self.fill);
        starts.clear();
        counting_sort(&self.joint_group, groups, &mut starts, &mut self.joint_perm);
        let joint_starts_end = starts.len();
        counting_sort(
            &self.contact_group,
            groups,
            &mut starts,
            &mut self.contact_perm,
        );
        // `starts` now holds the joint ranges' starts (groups + 1), then the contacts'.
        if !is_identity(&self.joint_perm) {
            Buffered {
                data: &mut *joints,
                tmp: &mut buffers.joints,
            }
            .permute(&self.joint_perm);
            joint_side.permute(&self.joint_perm);
        }
        if !is_identity(&self.contact_perm) {
            Buffered {
                data: &mut *contacts,
                tmp: &mut buffers.contacts,
            }
            .permute(&self.contact_perm);
            contact_side.permute(&self.contact_perm);
        }

        // Bodies per group, in order of first use; constraints get local ids.
        self.stamp.clear();
        self.stamp.resize(n, 0);
        self.local.clear();
        self.local.resize(n, 0);
        self.body_ids.clear();
        self.write_back.clear();
        self.groups.clear();
        self.joint_global.clear();
        self.contact_global.clear();
        let (js, cs) = starts.split_at(joint_starts_end);
        for g in 0..groups {
            let start = self.body_ids.len() as u32;
            let stamp = g as u32 + 1;
            let mut take = |i: u32, ids: &mut Vec<u32>, wb: &mut Vec<bool>| -> u32 {
                let iu = i as usize;
                if self.stamp[iu] != stamp {
                    self.stamp[iu] = stamp;
                    self.local[iu] = ids.len() as u32 - start;
                    ids.push(i);
                    // Dynamic bodies belong to one group only: theirs is the copy kept.
                    wb.push(kinds[iu] == BodyKind::Dynamic);
                }
                self.local[iu]
            };
            let (j0, j1) = (js[g], js[g + 1]);
            for j in &mut joints[j0 as usize..j1 as usize] {
                self.joint_global.push((j.body_a, j.body_b));
                j.body_a = take(j.body_a, &mut self.body_ids, &mut self.write_back);
                j.body_b = take(j.body_b, &mut self.body_ids, &mut self.write_back);
            }
            let (c0, c1) = (cs[g], cs[g + 1]);
            for c in &mut contacts[c0 as usize..c1 as usize] {
                self.contact_global.push((c.body_a, c.body_b));
                c.body_a = take(c.body_a, &mut self.body_ids, &mut self.write_back);
                c.body_b = take(c.body_b, &mut self.body_ids, &mut self.write_back);
            }
            let end = self.body_ids.len() as u32;
            self.groups.push(Group {
                bodies: (start, end),
                joints: (j0, j1),
                contacts: (c0, c1),
                cost: 3 * (j1 - j0) as u64 + (c1 - c0) as u64 + (end - start) as u64 / 4,
            });
        }
        // Moving bodies no dynamic-body group keeps: free dynamic bodies, and every kinematic
        // body (its group copies are not written back).
        let start = self.body_ids.len() as u32;
        for i in 0..n {
            let free = kinds[i] == BodyKind::Dynamic && self.stamp[i] == 0;
            if integration[i].moves && (free || kinds[i] == BodyKind::Kinematic) {
                self.body_ids.push(i as u32);
                self.write_back.push(true);
            }
        }
        let end = self.body_ids.len() as u32;
        if end > start {
            let (nj, nc) = (joints.len() as u32, contacts.len() as u32);
            self.groups.push(Group {
                bodies: (start, end),
                joints: (nj, nj),
                contacts: (nc, nc),
                cost: (end - start) as u64 / 4,
            });
        }
        self.bodies.clear();
        self.bodies
            .extend(self.body_ids.iter().map(|&i| bodies[i as usize]));
        self.integration.clear();
        self.integration
            .extend(self.body_ids.iter().map(|&i| integration[i as usize]));
        self.fill = starts;
    }

    /// Solves every group (in parallel when `parallel` is set and the work is worth it), then
    /// writes the bodies back and gives the constraints their global body ids again. Returns
    /// the global id of the first body (in group order) whose velocity the solver found
    /// non-finite and zeroed, if any.
    pub(crate) fn solve(
        &mut self,
        bodies: &mut [SolverBody],
        joints: &mut [JointConstraint],
        contacts: &mut [ContactConstraint],
        params: &SolveParams<'_>,
        parallel: bool,
    ) -> Option<u32> {
        let first_bad = solve_range(
            &self.groups,
            &mut self.bodies,
            &self.integration,
            joints,
            contacts,
            (0, 0, 0),
            params,
            parallel,
        );
        for ((&id, &keep), body) in self.body_ids.iter().zip(&self.write_back).zip(&self.bodies) {
            if keep {
                bodies[id as usize] = *body;
            }
        }
        for (j, &(a, b)) in joints.iter_mut().zip(&self.joint_global) {
            j.body_a = a;
            j.body_b = b;
        }
        for (c, &(a, b)) in contacts.iter_mut().zip(&self.contact_global) {
            c.body_a = a;
            c.body_b = b;
        }
        first_bad.map(|local| self.body_ids[local])
    }
}

/// Solves `groups`, whose arrays start at `offset` (bodies, joints, contacts) in the
/// whole-step arrays; splits the work in two halves by cost and hands one to rayon. Returns
/// the first body (index into `bodies`, in group order) found non-finite, whatever the split.
#[allow(clippy::too_many_arguments)]
fn solve_range(
    groups: &[Group],
    bodies: &mut [SolverBody],
    integration: &[BodyIntegration],
    joints: &mut [JointConstraint],
    contacts: &mut [ContactConstraint],
    offset: (u32, u32, u32),
    params: &SolveParams<'_>,
    parallel: bool,
) -> Option<usize> {
    let total: u64 = groups.iter().map(|g| g.cost).sum();
    if groups.len() > 1 && parallel && total >= MIN_PARALLEL_COST {
        // The first group at which the running cost reaches half the total starts the right
        // half (never the first group, so both halves are non-empty).
        let mut acc = 0;
        let mut mid = groups.len() - 1;
        for k in 1..groups.len() {
            acc += groups[k - 1].cost;
            if 2 * acc >= total {
                mid = k;
                break;
            }
        }
        let split = groups[mid];
        let (b, j, c) = (
            (split.bodies.0 - offset.0) as usize,
            (split.joints.0 - offset.1) as usize,
            (split.contacts.0 - offset.2) as usize,
        );
        let (bodies_l, bodies_r) = bodies.split_at_mut(b);
        let (integration_l, integration_r) = integration.split_at(b);
        let (joints_l, joints_r) = joints.split_at_mut(j);
        let (contacts_l, contacts_r) = contacts.split_at_mut(c);
        let right_offset = (split.bodies.0, split.joints.0, split.contacts.0);
        let (left, right) = rayon::join(
            || {
                solve_range(
                    &groups[..mid],
                    bodies_l,
                    integration_l,
                    joints_l,
                    contacts_l,
                    offset,
                    params,
                    parallel,
                )
            },
            || {
                solve_range(
                    &groups[mid..],
                    bodies_r,
                    integration_r,
                    joints_r,
                    contacts_r,
                    right_offset,
                    params,
                    parallel,
                )
            },
        );
        return left.or(right.map(|i| i + b));
    }
    let mut first_bad = None;
    for g in groups {
        let (b0, b1) = (
            (g.bodies.0 - offset.0) as usize,
            (g.bodies.1 - offset.0) as usize,
        );
        let (j0, j1) = (
            (g.joints.0 - offset.1) as usize,
            (g.joints.1 - offset.1) as usize,
        );
        let (c0, c1) = (
            (g.contacts.0 - offset.2) as usize,
            (g.contacts.1 - offset.2) as usize,
        );
        let bad = super::solve(
            &mut bodies[b0..b1],
            &integration[b0..b1],
            &mut joints[j0..j1],
            &mut contacts[c0..c1],
            params.settings,
            params.contact_params,
            params.joint_params,
            params.substeps,
            params.h,
        );
        first_bad = first_bad.or(bad.map(|i| i + b0));
    }
    first_bad
}

/// Stable counting sort of items by `group` (< `groups`): appends the `groups + 1` range
/// starts to `starts` and writes the permutation (new position -> item) to `perm`.
fn counting_sort(group: &[u32], groups: usize, starts: &mut Vec<u32>, perm: &mut Vec<u32>) {
    let base = starts.len();
    starts.resize(base + groups + 1, 0);
    for &g in group {
        starts[base + g as usize + 1] += 1;
    }
    for k in 0..groups {
        starts[base + k + 1] += starts[base + k];
    }
    perm.clear();
    perm.resize(group.len(), 0);
    // Each group's start serves as its running cursor while the items are placed.
    for (i, &g) in group.iter().enumerate() {
        let cursor = &mut starts[base + g as usize];
        perm[*cursor as usize] = i as u32;
        *cursor += 1;
    }
    // The cursors now hold each group's end = the next group's start: shift back.
    for k in (1..=groups).rev() {
        starts[base + k] = starts[base + k - 1];
    }
    starts[base] = 0;
}

fn is_identity(perm: &[u32]) -> bool {
    perm.iter().enumerate().all(|(k, &i)| k as u32 == i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counting_sort_is_stable_and_gives_ranges() {
        let mut starts = vec![7];
        let mut perm = Vec::new();
        counting_sort(&[2, 0, 2, 1, 0], 3, &mut starts, &mut perm);
        assert_eq!(starts, [7, 0, 2, 3, 5]);
        assert_eq!(perm, [1, 4, 3, 0, 2]);
    }
}
