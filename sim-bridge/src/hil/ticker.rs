//! A wake-up thread for the real-time pacing.
//!
//! tokio's timer has a 1 ms tick and rounds every deadline up to the next tick, and its park
//! rounds up again: on these machines a `sleep_until` wakes 0.6–2.4 ms late (p50 ≈ 1.2 ms). A
//! plain thread waiting with a timeout (a futex with an hrtimer behind it) wakes ~0.1 ms late.
//! So a small thread waits for each frame's wake-up instant on the same absolute schedule as
//! the endpoint and pokes it through a [`Notify`]; the endpoint then spins the last few hundred
//! microseconds to the deadline. The runtime stays free for other tasks in between.
//!
//! The thread owns no state of the endpoint: a lost or early poke costs nothing, because the
//! endpoint always checks the clock itself.

use std::sync::mpsc::{self, RecvTimeoutError, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::Notify;

/// The wake-up thread; dropping it stops and joins the thread (at once: the stop is a message).
#[derive(Debug)]
pub(crate) struct Ticker {
    stop: Option<mpsc::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Ticker {
    /// Pokes `notify` at `start + k·period − lead` for k = 0, 1, 2, … (skipping wake-ups that
    /// are more than a period overdue, so a stalled host does not cause a storm of pokes).
    pub(crate) fn spawn(
        start: Instant,
        period: Duration,
        lead: Duration,
        notify: Arc<Notify>,
    ) -> std::io::Result<Self> {
        let (stop, rx) = mpsc::channel::<()>();
        let thread = std::thread::Builder::new().name("hil-ticker".into()).spawn(move || {
            let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
            let at = |k: u64| {
                let d = start + Duration::from_nanos(period_ns.saturating_mul(k));
                d.checked_sub(lead).unwrap_or(d)
            };
            let mut k = 0u64;
            loop {
                let now = Instant::now();
                let wake = at(k);
                if wake > now {
                    match rx.recv_timeout(wake - now) {
                        Err(RecvTimeoutError::Timeout) => {}
                        Ok(()) | Err(RecvTimeoutError::Disconnected) => return,
                    }
                } else if !matches!(rx.try_recv(), Err(TryRecvError::Empty)) {
                    return;
                }
                notify.notify_one();
                k += 1;
                let now = Instant::now();
                while at(k) + period < now {
                    k += 1;
                }
            }
        })?;
        Ok(Ticker { stop: Some(stop), thread: Some(thread) })
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
