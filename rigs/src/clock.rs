//! Real or virtual time for the hardware loops: monotonic host time, or a clock advanced only by
//! sleeps, so that a simulated bench of thousands of trials runs in seconds through the real
//! serial path.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A shared clock in microseconds.
#[derive(Clone, Debug)]
pub enum Clock {
    /// Host monotonic time since the bench started.
    Real(Instant),
    /// Simulated time; `sleep` advances it at once.
    Virtual(Arc<AtomicU64>),
}

impl Clock {
    /// A real clock starting now.
    pub fn real() -> Self {
        Clock::Real(Instant::now())
    }

    /// A virtual clock at 0.
    pub fn virtual_clock() -> Self {
        Clock::Virtual(Arc::new(AtomicU64::new(0)))
    }

    /// Now, µs.
    pub fn now_us(&self) -> f64 {
        match self {
            Clock::Real(start) => start.elapsed().as_secs_f64() * 1e6,
            Clock::Virtual(t) => t.load(Ordering::SeqCst) as f64 / 1000.0,
        }
    }

    /// Waits `us` microseconds (virtual: advances the clock).
    pub fn sleep_us(&self, us: f64) {
        if us <= 0.0 {
            return;
        }
        match self {
            Clock::Real(_) => std::thread::sleep(Duration::from_secs_f64(us * 1e-6)),
            Clock::Virtual(t) => {
                t.fetch_add((us * 1000.0).round() as u64, Ordering::SeqCst);
            }
        }
    }

    /// Waits until `t_us` (no-op if it has passed).
    pub fn sleep_until_us(&self, t_us: f64) {
        let now = self.now_us();
        self.sleep_us(t_us - now);
    }

    /// Whether this is simulated time.
    pub fn is_virtual(&self) -> bool {
        matches!(self, Clock::Virtual(_))
    }
}
