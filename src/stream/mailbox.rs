//! A one-slot, newest-wins frame mailbox. Publishing swaps the producer's
//! frame with the slot, taking swaps the slot with the consumer's: nobody
//! waits longer than a pointer swap, nothing is allocated once the three
//! frames have grown, and the consumer always gets the newest frame.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use super::message::Frame;

/// The slot shared by the simulation thread and one consumer.
#[derive(Debug, Default)]
pub struct Mailbox {
    slot: Mutex<Frame>,
    fresh: AtomicBool,
    published: AtomicU64,
    overwritten: AtomicU64,
}

impl Mailbox {
    /// Puts `frame` in the slot; `frame` comes back holding an old frame
    /// whose buffers the producer refills.
    pub fn publish(&self, frame: &mut Frame) {
        let mut slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        std::mem::swap(&mut *slot, frame);
        if self.fresh.swap(true, Ordering::AcqRel) {
            self.overwritten.fetch_add(1, Ordering::Relaxed);
        }
        self.published.fetch_add(1, Ordering::Relaxed);
    }

    /// Swaps the newest frame into `frame` if one arrived since the last
    /// take; returns whether it did.
    pub fn take(&self, frame: &mut Frame) -> bool {
        if !self.fresh.load(Ordering::Acquire) {
            return false;
        }
        // Flag and swap under the lock, so a frame published in between
        // is never mistaken for a fresh one after the swap.
        let mut slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if !self.fresh.swap(false, Ordering::AcqRel) {
            return false;
        }
        std::mem::swap(&mut *slot, frame);
        true
    }

    /// Frames published so far.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// Frames replaced before anyone took them.
    pub fn overwritten(&self) -> u64 {
        self.overwritten.load(Ordering::Relaxed)
    }
}
