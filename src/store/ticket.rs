//! A write's point of no return, claimed once: either the engine takes it
//! (the write will go ahead: the SQLite writer before it plans the
//! operation, PostgreSQL before it sends COMMIT) or the request gives it up
//! at its deadline (then the engine must not go ahead, and the answer can
//! truthfully say that nothing was stored). One compare-and-swap decides,
//! so the two cannot both win.
//!
//! The ticket of a request lives in its task ([`WriteTicket::scope`], set
//! by the HTTP deadline layer), so every write the request makes, whatever
//! path it takes to the engine, claims the same one; outside a scope (the
//! simulator, tests) a write gets a fresh ticket nobody gives up.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Instant;

const OPEN: u8 = 0;
const STARTED: u8 = 1;
const ABANDONED: u8 = 2;

tokio::task_local! {
    static TICKET: WriteTicket;
}

/// See the module comment; cheap to clone (clones share the claim).
#[derive(Debug, Clone)]
pub struct WriteTicket(Arc<Inner>);

#[derive(Debug)]
struct Inner {
    state: AtomicU8,
    deadline: Option<Instant>,
}

impl WriteTicket {
    /// An open ticket; `deadline` is when the request will give up.
    pub fn new(deadline: Option<Instant>) -> WriteTicket {
        WriteTicket(Arc::new(Inner {
            state: AtomicU8::new(OPEN),
            deadline,
        }))
    }

    /// The ticket of the running task, or a fresh one without a deadline.
    pub fn current() -> WriteTicket {
        TICKET
            .try_with(WriteTicket::clone)
            .unwrap_or_else(|_| WriteTicket::new(None))
    }

    /// Runs `f` with this ticket as the task's.
    pub async fn scope<F: Future>(self, f: F) -> F::Output {
        TICKET.scope(self, f).await
    }

    /// Taken by the engine at the point of no return: whether it may go
    /// ahead (false once the request gave up). A request that already
    /// started one write may start more.
    pub fn start(&self) -> bool {
        match self
            .0
            .state
            .compare_exchange(OPEN, STARTED, Ordering::AcqRel, Ordering::Acquire)
        {
            Ok(_) => true,
            Err(state) => state == STARTED,
        }
    }

    /// Taken by the request when it gives up: whether nothing started (so
    /// nothing will). False once a write went past its point of no return.
    pub fn abandon(&self) -> bool {
        match self
            .0
            .state
            .compare_exchange(OPEN, ABANDONED, Ordering::AcqRel, Ordering::Acquire)
        {
            Ok(_) => true,
            Err(state) => state == ABANDONED,
        }
    }

    /// When the request gives up, if it ever does.
    pub fn deadline(&self) -> Option<Instant> {
        self.0.deadline
    }
}

/// Gives the ticket up when dropped, unless a write started: held by a
/// caller waiting for an engine on another thread, so that a caller that
/// goes away (its client disconnected) leaves nothing behind it either.
#[derive(Debug)]
pub(crate) struct AbandonOnDrop(pub(crate) WriteTicket);

impl Drop for AbandonOnDrop {
    fn drop(&mut self) {
        self.0.abandon();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_claim_wins() {
        let t = WriteTicket::new(None);
        assert!(t.start());
        assert!(t.start(), "a started request may start more writes");
        assert!(!t.abandon(), "too late to give up");

        let t = WriteTicket::new(None);
        assert!(t.abandon());
        assert!(t.abandon());
        assert!(!t.start(), "nothing may start once given up");
    }

    #[tokio::test]
    async fn the_task_has_its_ticket() {
        let t = WriteTicket::new(None);
        let inner = t.clone();
        t.scope(async move {
            assert!(WriteTicket::current().abandon());
            assert!(!inner.start(), "the same claim");
        })
        .await;
        assert!(
            WriteTicket::current().start(),
            "outside a scope: a fresh one"
        );
    }
}
