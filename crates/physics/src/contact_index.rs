//! Contacts by body: which of the persistent contacts touch a given entity.
//!
//! Rebuilt whenever the contact list changes (each step's narrowphase, `detect_contacts`, a
//! snapshot restore) as a compressed table keyed by entity slot (`Entity::id`): per slot the
//! indices into the contact list of every contact that names it, in ascending order. Building
//! is one counting pass over the contacts; a lookup is a slice. A character with a handful of
//! bodies in a world of thousands thereby reads its own contacts without scanning everyone's
//! (the crowd's supervisors did: quadratic in the number of characters). The buffers keep
//! their capacity, so a settled world rebuilds without allocating.

use crate::context::Contact;

/// Contact indices grouped by entity slot.
#[derive(Clone, Debug, Default)]
pub(crate) struct ContactIndex {
    /// `start[id]..start[id + 1]` is slot `id`'s range in `entries`.
    start: Vec<u32>,
    /// Contact indices, slot after slot, ascending within a slot.
    entries: Vec<u32>,
}

impl ContactIndex {
    /// Rebuilds the table for `contacts`.
    pub(crate) fn rebuild(&mut self, contacts: &[Contact]) {
        let slots = contacts
            .iter()
            .map(|c| c.entity_a.id().max(c.entity_b.id()) as usize + 1)
            .max()
            .unwrap_or(0);
        self.start.clear();
        self.start.resize(slots + 1, 0);
        for c in contacts {
            self.start[c.entity_a.id() as usize + 1] += 1;
            if c.entity_b.id() != c.entity_a.id() {
                self.start[c.entity_b.id() as usize + 1] += 1;
            }
        }
        for k in 0..slots {
            self.start[k + 1] += self.start[k];
        }
        self.entries.clear();
        self.entries.resize(self.start[slots] as usize, 0);
        // `start[id]` serves as slot id's cursor while filling, then is shifted back.
        for (i, c) in contacts.iter().enumerate() {
            let (a, b) = (c.entity_a.id() as usize, c.entity_b.id() as usize);
            self.entries[self.start[a] as usize] = i as u32;
            self.start[a] += 1;
            if b != a {
                self.entries[self.start[b] as usize] = i as u32;
                self.start[b] += 1;
            }
        }
        for k in (1..=slots).rev() {
            self.start[k] = self.start[k - 1];
        }
        self.start[0] = 0;
    }

    /// Indices of the contacts naming slot `id` (ascending); a slot may be shared by a
    /// despawned entity and its successor, so callers compare entities.
    pub(crate) fn of_slot(&self, id: u32) -> &[u32] {
        let id = id as usize;
        if id + 1 >= self.start.len() {
            return &[];
        }
        &self.entries[self.start[id] as usize..self.start[id + 1] as usize]
    }

    /// Capacity of the buffers (bytes).
    pub(crate) fn buffer_bytes(&self) -> usize {
        crate::memory::capacity_bytes(&self.start) + crate::memory::capacity_bytes(&self.entries)
    }
}
