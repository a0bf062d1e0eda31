//! Background work: batches of short CPU tasks (a study's runs) that the workers take
//! only when no flight is waiting, round-robin between their sources.
//!
//! A flight submitted while a study of a hundred thousand runs is being flown waits
//! for at most one worker's current task: every worker looks at the flight queue
//! before it takes another task, and a task is one run, milliseconds long.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use tokio::sync::Notify;

/// One unit of background work, run on a simulation thread.
pub type Task = Box<dyn FnOnce() + Send>;

/// A source of tasks (one study).
pub trait TaskSource: Send + Sync {
    /// The next task, or `None` when the source has nothing to hand out now (it may
    /// have more later: it then calls [`Background::wake`]).
    fn next_task(&self) -> Option<Task>;
    /// True once the source will never hand out a task again; it is then dropped.
    fn exhausted(&self) -> bool;
}

/// The sources, taken from in turn.
#[derive(Default)]
pub struct Background {
    sources: Mutex<VecDeque<Arc<dyn TaskSource>>>,
    notify: Notify,
}

impl Background {
    /// Add a source; idle workers wake to take from it.
    pub fn add(&self, source: Arc<dyn TaskSource>) {
        self.lock().push_back(source);
        self.wake();
    }

    /// Tell idle workers that a source may have tasks again.
    pub fn wake(&self) {
        self.notify.notify_waiters();
    }

    /// Sources now.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether there is no source.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<Arc<dyn TaskSource>>> {
        self.sources.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The next task of the next source in turn; exhausted sources are dropped.
    pub(super) fn take(&self) -> Option<Task> {
        let mut sources = self.lock();
        for _ in 0..sources.len() {
            let source = sources.pop_front()?;
            if source.exhausted() {
                continue;
            }
            let task = source.next_task();
            sources.push_back(source);
            if task.is_some() {
                return task;
            }
        }
        None
    }

    pub(super) fn notified(&self) -> tokio::sync::futures::Notified<'_> {
        self.notify.notified()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    struct Counter {
        left: AtomicUsize,
        tag: usize,
        log: Arc<Mutex<Vec<usize>>>,
    }

    impl TaskSource for Counter {
        fn next_task(&self) -> Option<Task> {
            let left = self.left.load(Ordering::SeqCst);
            if left == 0 {
                return None;
            }
            self.left.store(left - 1, Ordering::SeqCst);
            let (tag, log) = (self.tag, self.log.clone());
            Some(Box::new(move || log.lock().expect("log").push(tag)))
        }
        fn exhausted(&self) -> bool {
            self.left.load(Ordering::SeqCst) == 0
        }
    }

    #[test]
    fn sources_take_turns_and_leave_when_exhausted() {
        let bg = Background::default();
        let log = Arc::new(Mutex::new(Vec::new()));
        for (tag, n) in [(1, 3), (2, 1), (3, 2)] {
            bg.add(Arc::new(Counter {
                left: AtomicUsize::new(n),
                tag,
                log: log.clone(),
            }));
        }
        while let Some(t) = bg.take() {
            t();
        }
        assert_eq!(*log.lock().expect("log"), vec![1, 2, 3, 1, 3, 1]);
        assert!(bg.take().is_none());
        assert!(bg.is_empty(), "exhausted sources are dropped");
    }
}
