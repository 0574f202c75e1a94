//! Islands and sleeping.
//!
//! Each step the dynamic bodies are joined into islands by joints and by contact manifolds
//! with points (a union-find over dense ids; static and kinematic bodies do not join islands,
//! so a floor does not make one island of everything on it). An island with any awake body
//! is awake as a whole, which is how touching, joining or pushing wakes sleepers. After the
//! step an island whose bodies have all been slow for `time_to_sleep` falls asleep.

use glam::Vec3A;

use crate::components::{BodyKind, RigidBody, Velocity};
use crate::context::{Contact, Scratch};
use crate::joint::Joint;
use crate::settings::Settings;
use crate::solver::SolverBody;

/// Island bookkeeping, reused from step to step.
#[derive(Clone, Debug, Default)]
pub struct Islands {
    parent: Vec<u32>,
    /// Per dense id: its island's root.
    root: Vec<u32>,
    /// Per root: whether the island is awake.
    awake: Vec<bool>,
    /// Per root: the smallest idle time of its bodies (s).
    min_idle: Vec<f32>,
    /// Per root: whether every body may sleep.
    can_sleep: Vec<bool>,
    edges: Vec<(u32, u32)>,
}

impl Islands {
    /// Total capacity of the buffers (bytes).
    pub(crate) fn buffer_bytes(&self) -> usize {
        use crate::memory::capacity_bytes as c;
        c(&self.parent)
            + c(&self.root)
            + c(&self.awake)
            + c(&self.min_idle)
            + c(&self.can_sleep)
            + c(&self.edges)
    }

    /// Per dense id: the root (smallest dense id) of its island, as of the last `build`.
    pub(crate) fn roots(&self) -> &[u32] {
        &self.root
    }

    fn find(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let p = self.parent[i as usize];
            self.parent[i as usize] = self.parent[p as usize];
            i = p;
        }
        i
    }

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // Smaller root wins: deterministic whatever the edge order.
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }

    /// Builds the islands, wakes islands that hold an awake body, and turns the bodies that
    /// stay asleep into static solver bodies. Returns the number of awake islands.
    pub(crate) fn build(
        &mut self,
        s: &mut Scratch,
        contacts: &[Contact],
        sleeping_enabled: bool,
        world: &hecs::World,
    ) -> usize {
        let n = s.entities.len();
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.edges.clear();
        let dynamic = |i: usize| s.kinds[i] == BodyKind::Dynamic;
        for c in contacts {
            if c.manifold.count == 0 {
                continue;
            }
            let (a, b) = (
                s.dense_of[c.entity_a.id() as usize],
                s.dense_of[c.entity_b.id() as usize],
            );
            if dynamic(a as usize) && dynamic(b as usize) {
                self.edges.push((a, b));
            } else if !sleeping_enabled {
                continue;
            } else {
                // A moving kinematic body keeps what it touches awake.
                let (k, d) = if dynamic(a as usize) { (b, a) } else { (a, b) };
                let kb = &s.solver_bodies[k as usize];
                if s.kinds[k as usize] == BodyKind::Kinematic
                    && (kb.linear_velocity != Vec3A::ZERO || kb.angular_velocity != Vec3A::ZERO)
                {
                    s.sleeping[d as usize] = false;
                }
            }
        }
        for joint in world.query::<&Joint>().iter() {
            let (Some(&a), Some(&b)) = (
                s.dense_of.get(joint.body_a.id() as usize),
                s.dense_of.get(joint.body_b.id() as usize),
            ) else {
                continue;
            };
            if dynamic(a as usize) && dynamic(b as usize) {
                self.edges.push((a, b));
            }
        }
        for k in 0..self.edges.len() {
            let (a, b) = self.edges[k];
            self.union(a, b);
        }
        self.root.clear();
        for i in 0..n as u32 {
            let r = self.find(i);
            self.root.push(r);
        }
        self.awake.clear();
        self.awake.resize(n, false);
        for i in 0..n {
            if dynamic(i) && !s.sleeping[i] {
                self.awake[self.root[i] as usize] = true;
            }
        }
        let mut islands = 0;
        for i in 0..n {
            if !dynamic(i) {
                continue;
            }
            let r = self.root[i] as usize;
            if r == i && self.awake[r] {
                islands += 1;
            }
            if self.awake[r] {
                s.sleeping[i] = false;
            } else {
                // Asleep: solved as a static body this step.
                s.solver_bodies[i] = SolverBody {
                    rotation: s.solver_bodies[i].rotation,
                    ..SolverBody::STATIC
                };
                s.integration[i].moves = false;
                s.integration[i].dynamic = false;
            }
        }
        islands
    }

    /// After the step: idle timers, and islands idle long enough fall asleep.
    pub(crate) fn update_sleep(
        &mut self,
        s: &mut Scratch,
        world: &mut hecs::World,
        dt: f32,
        settings: &Settings,
    ) {
        let n = s.entities.len();
        self.min_idle.clear();
        self.min_idle.resize(n, f32::INFINITY);
        self.can_sleep.clear();
        self.can_sleep.resize(n, true);
        for i in 0..n {
            if s.kinds[i] != BodyKind::Dynamic || s.sleeping[i] {
                continue;
            }
            let Ok(mut body) = world.get::<&mut RigidBody>(s.entities[i]) else {
                continue;
            };
            let b = &s.solver_bodies[i];
            let slow = b.linear_velocity.length() < settings.sleep_linear_threshold
                && b.angular_velocity.length() < settings.sleep_angular_threshold;
            body.sleep.idle_time = if slow && body.can_sleep {
                body.sleep.idle_time + dt
            } else {
                0.0
            };
            let r = self.root[i] as usize;
            self.min_idle[r] = self.min_idle[r].min(body.sleep.idle_time);
            self.can_sleep[r] &= body.can_sleep;
        }
        for i in 0..n {
            if s.kinds[i] != BodyKind::Dynamic || s.sleeping[i] {
                continue;
            }
            let r = self.root[i] as usize;
            if self.can_sleep[r] && self.min_idle[r] >= settings.time_to_sleep {
                if let Ok((body, vel)) =
                    world.query_one_mut::<(&mut RigidBody, &mut Velocity)>(s.entities[i])
                {
                    body.sleep.sleeping = true;
                    *vel = Velocity::default();
                }
                s.sleeping[i] = true;
            }
        }
    }
}
