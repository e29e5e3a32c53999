//! A value the tests of one binary share (a GPU device and what is built
//! on it), left settled by each test that used it.
//!
//! Such a value lives in a `static` and is never dropped: the harness ends
//! with `exit`. A device must then be idle at exit, because the driver's
//! exit handlers tear down state its worker threads use. `render`'s
//! backward tests left work in flight (lavapipe's queue thread was inside
//! LLVM when `exit` was called in four of five runs under gdb) and aborted
//! in one of 38 runs on a 2-core machine and segfaulted in CI, each time
//! after every test had passed. Dropping the device from an `atexit`
//! handler is no cure: it waits on that same work, which then spins in an
//! LLVM already torn down. So each test hands the value back through
//! `settle` (for a device: wait until its queue is idle; then no thread was
//! busy at `exit` in four runs of four).

use std::ops::{Deref, DerefMut};
use std::sync::{Mutex, MutexGuard};

/// One value per test binary, made on first use; tests take turns with it.
pub struct PerBinary<T> {
    slot: Mutex<Option<T>>,
    settle: fn(&T),
}

/// The shared value, held by one test at a time; settled when let go.
pub struct Shared<T: 'static> {
    guard: MutexGuard<'static, Option<T>>,
    settle: fn(&T),
}

impl<T> PerBinary<T> {
    /// `settle` runs each time a test lets the value go, also when the
    /// test panicked (so it must not panic itself).
    pub const fn new(settle: fn(&T)) -> Self {
        Self { slot: Mutex::new(None), settle }
    }

    /// The value, made by `make` on first use; a test that panicked while
    /// holding it does not poison it for the others.
    pub fn get(&'static self, make: impl FnOnce() -> T) -> Shared<T> {
        let mut guard = self.slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        if guard.is_none() {
            *guard = Some(make());
        }
        Shared { guard, settle: self.settle }
    }
}

impl<T> Deref for Shared<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.guard.as_ref().expect("the shared value is made before it is handed out")
    }
}

impl<T> DerefMut for Shared<T> {
    fn deref_mut(&mut self) -> &mut T {
        self.guard.as_mut().expect("the shared value is made before it is handed out")
    }
}

impl<T> Drop for Shared<T> {
    fn drop(&mut self) {
        if let Some(value) = self.guard.as_ref() {
            (self.settle)(value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    static MADE: AtomicUsize = AtomicUsize::new(0);
    static SETTLED: AtomicUsize = AtomicUsize::new(0);
    static VALUE: PerBinary<Vec<u32>> = PerBinary::new(|_| {
        SETTLED.fetch_add(1, Ordering::SeqCst);
    });

    #[test]
    fn the_value_is_made_once_kept_between_uses_and_settled_after_each() {
        let make = || {
            MADE.fetch_add(1, Ordering::SeqCst);
            vec![1]
        };
        VALUE.get(make).push(2);
        assert_eq!(SETTLED.load(Ordering::SeqCst), 1);
        let held = VALUE.get(make);
        assert_eq!(*held, vec![1, 2]);
        assert_eq!(SETTLED.load(Ordering::SeqCst), 1, "not settled while held");
        drop(held);
        assert_eq!(SETTLED.load(Ordering::SeqCst), 2);
        assert_eq!(MADE.load(Ordering::SeqCst), 1);
        let panicked = std::panic::catch_unwind(|| {
            let _held = VALUE.get(make);
            panic!("a failing test");
        });
        assert!(panicked.is_err());
        assert_eq!(SETTLED.load(Ordering::SeqCst), 3, "settled after a panic too");
        assert_eq!(*VALUE.get(make), vec![1, 2], "not poisoned");
    }
}
